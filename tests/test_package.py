"""The built wheel carries the data files the package finds at run time."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from semkg.resources import ontology_dir, queries_dir

ROOT = Path(__file__).resolve().parents[1]


def test_resources_resolve_to_real_folders() -> None:
    assert (ontology_dir() / "semkg.ttl").is_file()
    assert sorted(p.suffix for p in queries_dir().iterdir()) and all(
        p.suffix == ".rq" for p in queries_dir().iterdir()
    )


@pytest.mark.skipif(not (ROOT / "pyproject.toml").is_file(), reason="needs the source checkout")
def test_wheel_holds_ontology_queries_and_embedded_data(tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(ROOT),
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path),
            "-q",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    (wheel,) = tmp_path.glob("semkg-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "semkg/py.typed" in names
    assert "semkg/data/thesis_study.csv" in names
    for ttl in ("semkg.ttl", "shapes.ttl", "align-dul.ttl"):
        assert f"semkg/_data/ontology/{ttl}" in names
    shipped = {n.rsplit("/", 1)[1] for n in names if n.startswith("semkg/_data/queries/")}
    assert shipped == {p.name for p in (ROOT / "queries").iterdir()}
