"""``prov:used`` records file names and content hashes, never paths (issue 11, point 10)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from rdflib import Graph
from rdflib.namespace import PROV

from semkg._provenance import source_iri, source_parts
from semkg.cli import main
from semkg.data import thesis_study_path
from semkg.rdf import read_kb, write_kb


def _used(path: Path) -> list[str]:
    graph = Graph()
    graph.parse(path, format="turtle")
    return sorted(str(o) for o in graph.objects(None, PROV.used))


def test_a_built_kb_names_its_inputs_by_name_and_hash(tmp_path: Path) -> None:
    folder = tmp_path / "private" / "study"
    folder.mkdir(parents=True)
    table = folder / "episodes.csv"
    table.write_bytes(thesis_study_path().read_bytes())
    kb_path = tmp_path / "kb.ttl"
    assert main(["build", str(table), "-o", str(kb_path)]) == 0
    text = kb_path.read_text(encoding="utf-8")
    assert str(tmp_path) not in text and "file:" not in text
    (used,) = _used(kb_path)
    assert source_parts(used) == ("episodes.csv", hashlib.sha256(table.read_bytes()).hexdigest())
    # Reading and writing the KB again keeps the record as it was.
    again = write_kb(read_kb(kb_path), tmp_path / "again.ttl")
    assert _used(again) == [used]


def test_two_inputs_give_two_records(tmp_path: Path) -> None:
    first = tmp_path / "a" / "part.csv"
    second = tmp_path / "b" / "part2.csv"
    lines = thesis_study_path().read_text(encoding="utf-8").splitlines(keepends=True)
    for path, body in ((first, lines[1:78]), (second, lines[78:])):
        path.parent.mkdir()
        path.write_text(lines[0] + "".join(body), encoding="utf-8")
    kb_path = tmp_path / "kb.ttl"
    assert main(["build", str(first), str(second), "-o", str(kb_path)]) == 0
    names = sorted(source_parts(u)[0] for u in _used(kb_path))
    assert names == ["part.csv", "part2.csv"]


def test_an_old_path_record_loses_its_folder_when_written_again(tmp_path: Path) -> None:
    assert source_iri("/home/someone/secret/study.csv") == "urn:semkg:source:study.csv"
    table = tmp_path / "t.csv"
    table.write_text("x", encoding="utf-8")
    name, digest = source_parts(source_iri(table))
    assert (name, digest) == ("t.csv", hashlib.sha256(b"x").hexdigest())
    assert source_iri(source_iri(table)) == source_iri(table)
