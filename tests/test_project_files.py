"""The files a contributor expects: licence, citation, changelog, contributing
guide, project URLs, and the version written in one place."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

import semkg

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, released as tomli
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT.parent / "shared" / "seed" / "thesis-semantic-inter-object-relations.txt"

pytestmark = pytest.mark.skipif(
    not (ROOT / "pyproject.toml").is_file(), reason="needs the source checkout"
)


def _pyproject() -> dict[str, object]:
    with (ROOT / "pyproject.toml").open("rb") as file:
        loaded: dict[str, object] = tomllib.load(file)
    return loaded


def test_version_is_written_once_and_the_metadata_reads_it() -> None:
    project = _pyproject()["project"]
    assert isinstance(project, dict)
    assert "version" not in project and "version" in project["dynamic"]
    hatchling = pytest.importorskip("hatchling.metadata.core")
    from hatchling.plugin.manager import PluginManager

    metadata = hatchling.ProjectMetadata(str(ROOT), PluginManager())
    assert metadata.version == semkg.__version__
    written = [
        p.relative_to(ROOT)
        for p in (ROOT / "semkg").rglob("*.py")
        if re.search(r"^__version__\s*=", p.read_text(encoding="utf-8"), re.MULTILINE)
    ]
    assert written == [Path("semkg/__init__.py")]


def test_changelog_has_the_current_version_and_unreleased() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    headings = re.findall(r"^## (.+)$", text, re.MULTILINE)
    assert headings[0] == "Unreleased"
    assert semkg.__version__ in headings


def test_licence_is_the_one_the_metadata_declares() -> None:
    project = _pyproject()["project"]
    assert isinstance(project, dict)
    assert project["license"] == "MIT"
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Permission is hereby granted, free of charge" in text


def test_project_urls_are_absolute() -> None:
    project = _pyproject()["project"]
    assert isinstance(project, dict)
    urls = project["urls"]
    assert urls and all(re.fullmatch(r"https://[^\s/]+/\S*", url) for url in urls.values())


def test_citation_names_the_thesis() -> None:
    yaml = pytest.importorskip("yaml")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["cff-version"] == "1.2.0"
    assert citation["license"] == "MIT"
    assert citation["authors"] and citation["title"] and citation["message"]
    (thesis,) = [r for r in citation["references"] if r["type"] == "thesis"]
    assert thesis["thesis-type"] == "Master's thesis" and thesis["authors"]
    if THESIS.is_file():
        first_heading = next(
            line.lstrip("# ").strip()
            for line in THESIS.read_text(encoding="utf-8").splitlines()
            if line.startswith("#")
        )
        assert thesis["title"].casefold() == first_heading.casefold()


def test_contributing_places_every_module() -> None:
    text = (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    house = text.split("## Where a change goes", 1)[1].split("\n## ", 1)[0]
    package = ROOT / "semkg"
    modules = {p.name for p in package.glob("*.py") if p.stem not in ("__init__", "__main__")}
    packages = {f"semkg/{p.name}/" for p in package.iterdir() if (p / "__init__.py").is_file()}
    missing = {m for m in modules if f"`{m}`" not in house and f"semkg/{m}`" not in house}
    missing |= {p for p in packages if f"`{p}" not in house}
    assert not missing, f"CONTRIBUTING.md does not say where these belong: {sorted(missing)}"


def _ci_steps() -> list[str]:
    lines = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    return [line.strip() for line in lines if line.strip() and not line.lstrip().startswith("#")]


def test_ci_runs_tests_lint_types_slow_tests_and_docs() -> None:
    steps = _ci_steps()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    tests = "python -m pip install '.[test]' && python -m pytest"
    assert tests in readme and tests in steps, "CI's first step is the README's test command"
    for step in (
        "python -m pip install '.[lint,docs]'",
        "ruff check .",
        "ruff format --check .",
        "mypy",
        "python -m pytest -m slow",
    ):
        assert step in steps, step
    assert steps.index(tests) < steps.index("ruff check .")
    assert any(s.startswith("python -m mkdocs build --strict -d ") for s in steps)
    assert steps[:2] == ["set -euo pipefail", 'cd "$(dirname "$0")/.."']


def test_pre_commit_runs_what_ci_runs_without_downloading() -> None:
    config = (ROOT / ".pre-commit-config.yaml").read_text(encoding="utf-8")
    assert re.findall(r"^  - repo: (\S+)", config, re.M) == ["local"]
    entries = re.findall(r"^\s+entry: (.+)$", config, re.M)
    assert [e.split(" --force-exclude")[0] for e in entries] == [
        "ruff check",
        "ruff format --check",
        "mypy",
    ]
    assert config.count("language: system") == len(entries)


def test_lint_types_and_slow_marker_are_configured() -> None:
    tool = _pyproject()["tool"]
    assert isinstance(tool, dict)
    rules = set(tool["ruff"]["lint"]["select"])
    assert {"F", "E", "W", "I", "B", "UP", "SIM", "NPY"} <= rules
    mypy = tool["mypy"]
    assert mypy["strict"] is True and mypy["files"] == ["semkg"]
    for override in mypy.get("overrides", []):
        # only third-party libraries may be left untyped, never semkg itself
        assert not any(m.split(".")[0] == "semkg" for m in override["module"])
    pytest_options = tool["pytest"]["ini_options"]
    assert "-m 'not slow'" in pytest_options["addopts"]
    assert any(m.startswith("slow:") for m in pytest_options["markers"])
