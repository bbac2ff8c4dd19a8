# The checks .ci/run makes, before each commit: `python -m pip install '.[lint]'`
# then `pre-commit install`. Local hooks run the tools installed with the lint
# extra, so pre-commit downloads nothing and uses the versions CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
      - id: mypy
        name: mypy --strict (the whole semkg package)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
