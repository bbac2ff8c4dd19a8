"""A KB is checked before it is believed (issue 11, points 5 and 6).

Each tampering below used to be read (or validated as conforming) without a
word; now reading refuses it, ``semkg validate`` names it, and ``--trust`` /
``trust=True`` is the one way round the check.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np
import pytest

from semkg.cli import main
from semkg.consistency import check_counts
from semkg.episodes import CountTable
from semkg.errors import KBIntegrityError, RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb

from .servers import answers, free_port, running

S = "https://w3id.org/semkg/ontology#"
XSD = "http://www.w3.org/2001/XMLSchema#"
NODE = "<https://w3id.org/semkg/kb/Involvement_CutTheApple_Knife>"


@pytest.fixture(scope="module")
def lines(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    from semkg.data import thesis_episodes

    kb = KnowledgeBase(prior="uniform").fit(thesis_episodes())
    path = write_kb(kb, tmp_path_factory.mktemp("kb") / "kb.nt")
    return path.read_text(encoding="utf-8").splitlines()


def _set(node: str, prop: str, value: str) -> Callable[[list[str]], list[str]]:
    """Replace the object of one stored triple."""
    start = f"{node} <{S}{prop}> "

    def edit(lines: list[str]) -> list[str]:
        hits = [i for i, line in enumerate(lines) if line.startswith(start)]
        assert len(hits) == 1, start
        out = list(lines)
        out[hits[0]] = f"{start}{value} ."
        return out

    return edit


def _drop(prefix: str) -> Callable[[list[str]], list[str]]:
    return lambda lines: [line for line in lines if not line.startswith(prefix)]


def _twin(lines: list[str]) -> list[str]:
    twin = [line.replace("Involvement_CutTheApple_Knife", "Involvement_Twin") for line in lines]
    return lines + [line for line in twin if "Involvement_Twin" in line]


def _zero(lines: list[str]) -> list[str]:
    out = []
    for line in lines:
        if line.startswith(NODE) and re.search(r"#(grasped|moved|involved)Episodes>", line):
            line = re.sub(r'"\d+"', '"0"', line)
        out.append(line)
    return out


def _count(n: str) -> str:
    return f'"{n}"^^<{XSD}nonNegativeInteger>'


def _double(x: str) -> str:
    return f'"{x}"^^<{XSD}double>'


TAMPERED = {
    "level flipped": (_set(NODE, "level", f"<{S}NotRequired>"), "semkg:level"),
    "episodes 30 -> 3000": (_set(NODE, "episodes", _count("3000")), "semkg:level"),
    "counts zeroed": (_zero, "semkg:alpha"),
    "log term edited": (_set(NODE, "logMean", _double("-0.5")), "semkg:logMean"),
    "duplicate positions": (
        _set("<https://w3id.org/semkg/kb/Apple>", "position", _count("0")),
        "semkg:position",
    ),
    "confidence NaN": (_set(NODE, "confidence", _double("NaN")), "semkg:confidence"),
    "criterion above episodes": (
        _set(NODE, "stateChangedEpisodes", _count("31")),
        "stateChangedEpisodes 31 is above episodes 30",
    ),
    "second node for a pair": (_twin, "Involvement_Twin"),
    "foreign node with semkg terms": (
        lambda lines: [*lines, f"<http://example.org/x> <{S}alpha> {_double('3.0')} ."],
        "<http://example.org/x>",
    ),
    "build time missing": (
        _drop("<https://w3id.org/semkg/kb/build> <http://www.w3.org/ns/prov#endedAtTime>"),
        "prov:endedAtTime",
    ),
}

UNREADABLE = {
    "empty file": (lambda lines: [], "no semkg KB found"),
    "one unrelated triple": (
        lambda lines: ["<http://example.org/a> <http://example.org/b> <http://example.org/c> ."],
        "no semkg KB found",
    ),
    "involvement node deleted": (_drop(NODE), "no involvement node for action 'cut the apple'"),
    "episodes 1e400 as a double": (
        _set(NODE, "episodes", _double("1e400")),
        "must be a whole number of episodes",
    ),
    "a count too large for any count": (
        _set(NODE, "episodes", _count("9" * 30)),
        "must be a whole number of episodes",
    ),
    "a count of 4,400 digits": (
        _set(NODE, "episodes", _count("9" * 4400)),
        "must be a whole number of episodes",
    ),
    "threshold NaN": (
        _set("<https://w3id.org/semkg/kb/build>", "requiredThreshold", _double("NaN")),
        "not a finite number",
    ),
}


def _write(tmp_path: Path, lines: list[str], name: str = "kb.nt") -> Path:
    path = tmp_path / name
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return path


def test_an_untouched_kb_is_read_and_validates(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, lines)
    assert read_kb(path).equals(read_kb(path, trust=True))
    assert main(["validate", str(path)]) == 0
    assert "consistent" in capsys.readouterr().err


@pytest.mark.parametrize("case", sorted(TAMPERED))
def test_tampered_kb_is_refused_and_named(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    edit, words = TAMPERED[case]
    path = _write(tmp_path, edit(lines))
    with pytest.raises(KBIntegrityError, match="not a consistent semkg KB") as caught:
        read_kb(path)
    assert "\n" not in str(caught.value)
    capsys.readouterr()
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out
    assert words in out, out
    assert all(line.startswith(f"{path}: ") for line in out.splitlines())


@pytest.mark.parametrize("case", sorted(UNREADABLE))
def test_broken_kb_is_one_clean_line(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    edit, words = UNREADABLE[case]
    path = _write(tmp_path, edit(lines))
    for trust in (False, True):
        with pytest.raises(RDFFormatError, match=re.escape(words)):
            read_kb(path, trust=trust)
    capsys.readouterr()
    assert main(["validate", str(path)]) == 1
    captured = capsys.readouterr()
    assert words in captured.out and "Traceback" not in captured.err
    assert main(["query", "objects-for", "cut the apple", "--kb", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err


def test_trust_reads_a_tampered_kb_as_it_is(lines: list[str], tmp_path: Path) -> None:
    path = _write(tmp_path, TAMPERED["level flipped"][0](lines))
    kb = read_kb(path, trust=True)
    # What it reads is recomputed from the counts: the stored level is not used.
    assert kb.pair("cut the apple", "knife").label.value == "required"


def test_query_and_sparql_cannot_give_two_answers(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, TAMPERED["level flipped"][0](lines))
    objects = ["query", "objects-for", "cut the apple", "--kb", str(path), "--format", "json"]
    sparql = [
        "sparql", "objects_for_action", "--kb", str(path),
        "--param", "actionLabel=cut the apple", "--format", "json",
    ]  # fmt: skip
    for argv in (objects, sparql):
        capsys.readouterr()
        assert main(argv) == 1
        assert "not a consistent semkg KB" in capsys.readouterr().err
    assert main([*objects, "--trust"]) == 0
    assert main([*sparql, "--trust"]) == 0


def test_many_problems_are_capped_in_the_table_but_all_in_json(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    edited = [
        re.sub(r'(#logMean> )"[^"]*"', r'\1"-0.5"', line) if "#logMean>" in line else line
        for line in lines
    ]
    path = _write(tmp_path, edited)
    capsys.readouterr()
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 21 and re.search(r"and \d+ more$", out[-1])
    assert main(["validate", str(path), "--format", "json"]) == 1
    payload = json.loads(capsys.readouterr().out)
    assert len([v for v in payload["violations"] if v["path"] == "semkg:logMean"]) >= 54


@pytest.mark.parametrize("suffix", [".ttl", ".jsonld", ".rdf"])
def test_other_serialisations_are_checked_too(tmp_path: Path, suffix: str) -> None:
    from semkg.data import thesis_episodes

    path = write_kb(KnowledgeBase(prior="uniform").fit(thesis_episodes()), tmp_path / f"kb{suffix}")
    read_kb(path)
    text = path.read_text(encoding="utf-8")
    flipped = text.replace("31.0", "32.0", 1)
    assert flipped != text
    path.write_text(flipped, encoding="utf-8")
    with pytest.raises(KBIntegrityError):
        read_kb(path)


def test_count_problems_name_the_pair() -> None:
    one = [[1]]
    table = CountTable(
        ("cut",), ("knife",), np.array(one) * 5, np.array(one) * 3, np.array(one),
        np.array(one), np.array(one) * 2,
    )  # fmt: skip
    (problem,) = check_counts(table)
    assert str(problem) == (
        "action 'cut', object 'knife': involvedEpisodes 2 is below the largest criterion count 3"
    )


# -- serving ---------------------------------------------------------------------------


def test_serve_refuses_a_tampered_kb(lines: list[str], tmp_path: Path) -> None:
    path = _write(tmp_path, TAMPERED["level flipped"][0](lines))
    done = subprocess.run(
        [sys.executable, "-m", "semkg", "serve", str(path), "--port", str(free_port())],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1
    assert f"{path}: not a consistent semkg KB" in done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1


def test_serve_trust_serves_a_tampered_kb(lines: list[str], tmp_path: Path) -> None:
    path = _write(tmp_path, TAMPERED["level flipped"][0](lines))
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with running(
        [sys.executable, "-m", "semkg", "serve", str(path), "--port", str(port), "--trust"],
        lambda: answers(url + "/health"),
        timeout=90,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ):
        assert httpx.get(url + "/objects", params={"action": "cut the apple"}).status_code == 200


def test_reload_keeps_the_old_kb_when_the_new_one_is_tampered(
    lines: list[str], tmp_path: Path
) -> None:
    path = _write(tmp_path, lines)
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    command = [sys.executable, "-m", "semkg", "serve", str(path), "--port", str(port)]
    with running(
        [*command, "--reload-kb"],
        lambda: answers(url + "/health"),
        timeout=90,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ):
        tampered = _write(tmp_path, TAMPERED["level flipped"][0](lines), "next.nt")
        os.replace(tampered, path)
        time.sleep(3)
        assert httpx.get(url + "/health").json()["generation"] == 1
        query = f"SELECT ?level WHERE {{ {NODE} <{S}level> ?level }}"
        answer = httpx.get(
            url + "/sparql", params={"query": query},
            headers={"Accept": "application/sparql-results+json"},
        )  # fmt: skip
        (row,) = answer.json()["results"]["bindings"]
        assert row["level"]["value"] == S + "Required"


def test_an_owl_export_read_as_a_kb_says_what_it_is(tmp_path: Path) -> None:
    from semkg.data import thesis_episodes
    from semkg.export import write_owl

    path = write_owl(KnowledgeBase(prior="uniform").fit(thesis_episodes()), tmp_path / "kb.owl")
    with pytest.raises(KBIntegrityError, match="OWL export rather than a KB file"):
        read_kb(path)
    assert read_kb(path, trust=True).actions


def test_graph_to_kb_checks_the_graph_too() -> None:
    """The rdflib-graph reader believes a graph only after the same check as read_kb."""
    from rdflib import Literal, URIRef
    from rdflib.namespace import XSD

    from semkg.data import thesis_episodes
    from semkg.errors import KBIntegrityError
    from semkg.kb import KnowledgeBase
    from semkg.namespace import SEMKG
    from semkg.rdf import graph_to_kb, kb_to_graph

    kb = KnowledgeBase().fit(thesis_episodes())
    graph = kb_to_graph(kb)
    assert graph_to_kb(graph).equals(kb)
    node = URIRef("https://w3id.org/semkg/kb/Involvement_CutTheApple_Knife")
    graph.set((node, SEMKG.confidence, Literal(0.01, datatype=XSD.double)))
    with pytest.raises(KBIntegrityError):
        graph_to_kb(graph)
    assert graph_to_kb(graph, trust=True).equals(kb)
