"""A missing optional dependency ("extra") gives one line naming the extra to install.

Absence is simulated in a fresh interpreter with ``sys.modules[name] = None``,
which makes every import of *name* (and of its sub-modules) fail as if it
were not installed.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from semkg._extras import EXTRAS, raise_missing, require
from semkg.errors import MissingExtraError, SemkgError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, released as tomli
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]

ROOT = Path(__file__).resolve().parents[1]
COUNTS = Path(__file__).parent / "data" / "fig4_6_counts.csv"


def _without(missing: tuple[str, ...], code: str) -> subprocess.CompletedProcess[str]:
    """Run *code* in a fresh interpreter in which *missing* cannot be imported."""
    hide = "".join(f"sys.modules[{name!r}] = None\n" for name in missing)
    return subprocess.run(
        [sys.executable, "-c", f"import sys\n{hide}{code}"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )


def _cli_without(missing: tuple[str, ...], argv: list[str]) -> subprocess.CompletedProcess[str]:
    return _without(missing, f"from semkg.cli import main\nsys.exit(main({argv!r}))\n")


def test_error_is_a_semkg_error_and_an_import_error() -> None:
    err = MissingExtraError("semkg.serve", "serve", "starlette")
    assert isinstance(err, SemkgError) and isinstance(err, ImportError)
    assert str(err) == "semkg.serve needs the 'serve' extra: python -m pip install 'semkg[serve]'"
    assert (err.extra, err.feature, err.name) == ("serve", "semkg.serve", "starlette")


def test_require_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyshacl", None)
    with pytest.raises(MissingExtraError, match=r"needs the 'shacl' extra") as caught:
        require("pyshacl", "semkg.validate", "shacl")
    assert caught.value.name == "pyshacl"


def test_a_broken_install_is_not_reported_as_a_missing_extra() -> None:
    # an ImportError for a module the extra does not provide passes through
    broken = ImportError("libfoo.so: cannot open shared object file", name="_cffi_backend")
    with pytest.raises(ImportError) as caught:
        raise_missing(broken, "semkg.serve", "serve")
    assert caught.value is broken


def test_every_extra_is_declared_in_pyproject() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"][
        "optional-dependencies"
    ]
    assert set(EXTRAS) <= set(extras)
    for extra, modules in EXTRAS.items():
        assert extras[extra], extra
        assert all(m.isidentifier() for m in modules)
    # 'all' pulls in every extra a user may want, 'test' all of them
    assert all(extra in extras["all"][0] for extra in EXTRAS)
    assert "semkg[all]" in extras["test"]


@pytest.mark.parametrize(
    ("missing", "argv", "extra"),
    [
        (("starlette",), ["serve", "{tmp}/kb.ttl"], "serve"),
        (("uvicorn",), ["serve", "{tmp}/kb.ttl"], "serve"),
        (
            ("matplotlib",),
            ["plot", "{tmp}/kb.ttl", "--kind", "heatmap", "-o", "{tmp}/h.png"],
            "plot",
        ),
        (("pyshacl",), ["validate", "{tmp}/kb.ttl"], "shacl"),
        (("rosbags",), ["demo"], "ros"),
        (("rosbags",), ["simulate", "-o", "{tmp}/study"], "ros"),
    ],
)
def test_cli_names_the_missing_extra(
    missing: tuple[str, ...], argv: list[str], extra: str, tmp_path: Path
) -> None:
    # The KB files do not exist: the missing extra is reported before any input is read.
    done = _cli_without(missing, [a.format(tmp=tmp_path) for a in argv])
    assert done.returncode == 2, done.stderr
    assert done.stderr == (
        f"semkg {argv[0]}: needs the {extra!r} extra: python -m pip install 'semkg[{extra}]'\n"
    )
    assert done.stdout == ""
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_api_raises_the_error_with_the_same_message() -> None:
    done = _without(
        ("matplotlib",),
        "try:\n"
        "    import semkg.plot\n"
        "except ImportError as err:\n"
        "    print(type(err).__name__, err)\n",
    )
    assert done.stdout == (
        "MissingExtraError semkg.plot needs the 'plot' extra: python -m pip install 'semkg[plot]'\n"
    )


def test_the_core_answers_without_any_extra(tmp_path: Path) -> None:
    """Build, query, export to RDF and ingest a pose table with every extra absent."""
    absent = tuple(m for modules in EXTRAS.values() for m in modules)
    poses = tmp_path / "take.csv"
    rows = ["time,frame,x,y,z"] + [
        f"{t / 10},{frame},{x},0.0,0.8"
        for t in range(30)
        for frame, x in (("hand_right", 0.1 + t / 100), ("knife", 0.1 + t / 100))
    ]
    poses.write_text("\n".join(rows) + "\n", encoding="utf-8")
    code = (
        "import json\n"
        "from semkg.cli import main\n"
        f"kb = {str(tmp_path / 'kb.ttl')!r}\n"
        f"assert main(['build', {str(COUNTS)!r}, '-o', kb, '--rule', 'thesis']) == 0\n"
        "assert main(['query', 'objects-for', 'cut the apple', '--kb', kb]) == 0\n"
        "from semkg.ingest import read_recording\n"
        f"recording = read_recording({str(poses)!r})\n"
        "sys.stderr.write(json.dumps(sorted(recording.objects)) + '\\n')\n"
        "loaded = {m.split('.')[0] for m in sys.modules if sys.modules[m] is not None}\n"
        f"sys.stderr.write(json.dumps(sorted(loaded & set({list(absent)!r}))) + '\\n')\n"
    )
    done = _without(absent, code)
    assert done.returncode == 0, done.stderr
    assert "knife" in done.stdout
    objects, loaded_extras = (json.loads(line) for line in done.stderr.splitlines()[-2:])
    assert objects == ["knife"]
    assert loaded_extras == []


def test_a_bag_without_the_ros_extra(tmp_path: Path) -> None:
    bag = tmp_path / "take.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    done = _without(
        ("rosbags",),
        "from semkg.ingest import read_recording\n"
        "try:\n"
        f"    read_recording({str(bag)!r})\n"
        "except ImportError as err:\n"
        "    print(err)\n",
    )
    assert (
        done.stdout
        == "reading ROS bags needs the 'ros' extra: python -m pip install 'semkg[ros]'\n"
    )


def test_ingest_of_bags_names_the_ros_extra(tmp_path: Path) -> None:
    study = tmp_path / "study"
    study.mkdir()
    (study / "p01_setup1_cut_the_apple.bag").write_bytes(b"#ROSBAG V2.0\n")
    out = tmp_path / "episodes.csv"
    for extra_flags in ([], ["--keep-going"]):  # not a per-recording failure to skip
        argv = ["ingest", str(study), "-o", str(out), "--workers", "1", *extra_flags]
        done = _cli_without(("rosbags",), argv)
        assert done.returncode == 2
        assert done.stderr == (
            "semkg ingest: needs the 'ros' extra: python -m pip install 'semkg[ros]'\n"
        )
        assert not out.exists()


def test_the_error_crosses_process_boundaries() -> None:
    # ingest workers are processes: the error they raise is pickled back whole
    err = pickle.loads(pickle.dumps(MissingExtraError("reading ROS bags", "ros", "rosbags")))
    assert isinstance(err, MissingExtraError)
    assert (err.feature, err.extra, err.name) == ("reading ROS bags", "ros", "rosbags")
    assert "'semkg[ros]'" in str(err)
