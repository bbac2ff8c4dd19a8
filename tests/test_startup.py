"""Start-up: the command line's help and small queries import no heavy library."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import semkg
from semkg.cli import COMMANDS, build_parser, main

from .cli_tree import command_help

#: Libraries that cost tenths of a second each to import.
HEAVY = (
    "numpy",
    "scipy",
    "matplotlib",
    "rdflib",
    "starlette",
    "uvicorn",
    "rosbags",
    "pyshacl",
    "dask",
    "owlready2",
    "problog",
    "pandas",
    "networkx",
    "pyarrow",
)


def _imported(*args: str) -> set[str]:
    """Every module ``python -X importtime -m semkg ARGS`` imports."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "semkg", *args],
        capture_output=True,
        text=True,
        check=True,
    )
    names = set()
    for line in done.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            name = line.rsplit("|", 1)[1].strip()
            if name != "package":  # the header line
                names.add(name)
    assert "semkg.cli" in names, done.stderr[-2000:]
    return names


def _loaded(*args: str) -> set[str]:
    """``sys.modules`` after ``semkg ARGS`` ran (importtime does not log
    modules loaded by ``importlib.import_module``, as the command modules are)."""
    code = (
        "import json, sys\n"
        "from semkg.cli import main\n"
        "try:\n"
        f"    main({list(args)!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "sys.stderr.write(json.dumps(sorted(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(done.stderr.strip().splitlines()[-1]))


def _heavy(names: set[str], heavy: tuple[str, ...] = HEAVY) -> set[str]:
    return {n for n in names if n.split(".")[0] in heavy or n in heavy}


def test_help_imports_no_heavy_library() -> None:
    names = _imported("--help")
    assert not _heavy(names), sorted(_heavy(names))
    # nor any command module: the top-level help is built from COMMANDS alone
    loaded = _loaded("--help")
    assert not _heavy(loaded), sorted(_heavy(loaded))
    assert not {n for n in loaded if n.startswith("semkg.cli.")}


def test_objects_for_imports_only_what_it_needs(tmp_path: Path) -> None:
    kb = tmp_path / "thesis.ttl"
    assert main(["build", str(Path(__file__).parent / "data" / "fig4_6_counts.csv"),
                 "-o", str(kb), "--rule", "thesis"]) == 0  # fmt: skip
    names = _imported("query", "objects-for", "cut the apple", "--kb", str(kb))
    # scipy.special computes the posteriors; its optimisers, statistics and the
    # rest of the stack are for fitting, plotting and serving.
    unwanted = tuple(h for h in HEAVY if h not in ("numpy", "scipy", "rdflib"))
    assert not _heavy(names, unwanted), sorted(_heavy(names, unwanted))
    assert not {n for n in names if n.startswith(("scipy.optimize", "scipy.stats"))}
    loaded = _loaded("query", "objects-for", "cut the apple", "--kb", str(kb))
    assert not _heavy(loaded, unwanted), sorted(_heavy(loaded, unwanted))
    assert "semkg.cli.query" in loaded and "semkg.cli.serve" not in loaded


def test_package_attributes_are_imported_on_first_use() -> None:
    code = (
        "import sys, semkg\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in {'numpy', 'scipy', 'rdflib'}]\n"
        "assert not heavy, heavy\n"
        "kb = semkg.KnowledgeBase(prior='uniform').fit(semkg.thesis_episodes())\n"
        "assert kb.label('cut the apple', 'knife') is semkg.Label.REQUIRED\n"
        "assert 'scipy' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_public_name_resolves() -> None:
    for name in semkg.__all__:
        assert getattr(semkg, name) is not None, name
    assert set(semkg.__all__) <= set(dir(semkg))
    with pytest.raises(AttributeError, match="no attribute 'kinfe'"):
        semkg.kinfe  # noqa: B018


def test_command_table_matches_the_modules() -> None:
    full = command_help(build_parser())
    assert list(full) == list(COMMANDS)
    assert full == {name: summary for name, (_, summary) in COMMANDS.items()}
    # one command registered in full, the others by name and help only
    partial = build_parser(only="analyze")
    assert command_help(partial) == full
    parse = partial.parse_args(["analyze", "episodes.csv", "--by", "scene"])
    assert parse.by == ["scene"] and callable(parse.func)


def test_unknown_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["-v", "analyse"])
    assert exit_.value.code == 2
    assert "invalid choice: 'analyse'" in capsys.readouterr().err
