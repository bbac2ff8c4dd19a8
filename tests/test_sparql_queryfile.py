"""Query files: header parsing and parameter binding (never formatting)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semkg import sparql
from semkg.episodes import CountTable
from semkg.errors import QueryError
from semkg.kb import KnowledgeBase
from semkg.resources import queries_dir
from semkg.sparql import QueryFile, find_query, format_term, list_queries

NAMED = [
    "actions_for_objects",
    "confident_pairs",
    "kb_summary",
    "objects_for_action",
    "relation_between_objects",
    "relevant_objects_for_action",
    "required_objects_for_action",
    "undecided_pairs",
]


def test_shipped_queries_are_listed() -> None:
    assert set(NAMED) <= set(list_queries())


@pytest.mark.parametrize("name", NAMED)
def test_every_file_has_the_design_header(name: str) -> None:
    query = find_query(name)
    text = (queries_dir() / f"{name}.rq").read_text(encoding="utf-8")
    assert query.summary and query.returns
    assert text.startswith("# summary: ")
    assert "PREFIX semkg: <https://w3id.org/semkg/ontology#>" in text
    for parameter in query.parameters:
        assert f"# param {parameter.header()}" in text


def test_find_query_accepts_names_files_and_refuses_unknown(tmp_path: Path) -> None:
    assert find_query("objects-for-action").name == "objects_for_action"
    assert find_query("kb_summary.rq").name == "kb_summary"
    own = tmp_path / "mine.rq"
    own.write_text("SELECT ?s WHERE { ?s ?p ?o } LIMIT 1", encoding="utf-8")
    assert find_query(own).parameters == ()
    with pytest.raises(QueryError, match="shipped queries: .*objects_for_action"):
        find_query("objects_for_actoin")
    with pytest.raises(QueryError, match="no such query file"):
        find_query(tmp_path / "absent.rq")


def test_bad_header_line_is_named() -> None:
    with pytest.raises(QueryError, match="line 2"):
        QueryFile.parse("# summary: x\n# param ?x: colour\nSELECT * WHERE {}")


def test_unknown_missing_and_extra_values_are_refused() -> None:
    query = find_query("objects_for_action")
    with pytest.raises(QueryError, match="unknown parameter 'nope'"):
        query.bind(actionLabel="cut the apple", nope="1")
    with pytest.raises(QueryError, match="missing parameter 'actionLabel'"):
        query.bind()
    with pytest.raises(QueryError, match="takes one value"):
        query.bind(actionLabel=["a", "b"])
    with pytest.raises(QueryError, match="not a valid boolean"):
        find_query("actions_for_objects").bind(objectLabel="pen", closedWorld="perhaps")


def test_values_blocks_get_the_rows_and_defaults() -> None:
    query = find_query("actions_for_objects")
    text = query.bind(objectLabel=["pen", "paper", "pen"])
    blocks = query.text.count("VALUES ?objectLabel {")
    assert blocks >= 2
    assert text.count('VALUES ?objectLabel { "pen"@en "paper"@en }') == blocks
    assert "VALUES ?closedWorld { false }" in text


@pytest.mark.parametrize(
    ("kind", "value", "term"),
    [
        ("label", 'a "quoted" } # name', '"a \\"quoted\\" } # name"@en'),
        ("string", "line\nbreak\\", '"line\\nbreak\\\\"'),
        ("integer", 3, '"3"^^<http://www.w3.org/2001/XMLSchema#integer>'),
        ("double", 0.25, '"0.25"^^<http://www.w3.org/2001/XMLSchema#double>'),
        ("boolean", "TRUE", "true"),
        ("iri", "https://example.org/a#b", "<https://example.org/a#b>"),
    ],
)
def test_terms_are_escaped(kind: str, value: object, term: str) -> None:
    assert format_term(kind, value) == term  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["https://x.org/a> . }", "no scheme", "https://a b"])
def test_bad_iris_are_refused(value: str) -> None:
    with pytest.raises(QueryError):
        format_term("iri", value)


def test_parameter_without_values_block_is_inserted_in_outer_where() -> None:
    query = QueryFile.parse(
        '# param ?o: string\nSELECT ?s WHERE { ?s ?p ?o . FILTER (?o != "{ # }") } # trailing {'
    )
    bound = query.bind(o="x")
    assert bound.startswith('# param ?o: string\nSELECT ?s WHERE { VALUES ?o { "x" } ?s ?p ?o')
    assert bound.endswith('"{ # }") } # trailing {')


def _awkward_kb() -> KnowledgeBase:
    names = ('say "}" # hi', "O'Brien's {knife}")
    shape = (1, 2)
    counts = CountTable(
        actions=("cut {it} # now",),
        objects=names,
        episodes=np.full(shape, 10),
        in_hand=np.array([[10, 1]]),
        moved=np.array([[10, 1]]),
        state_changed=np.zeros(shape, np.int64),
        involved=np.array([[10, 1]]),
    )
    return KnowledgeBase().fit(counts)


@pytest.mark.parametrize("engine", ["rdflib", "oxigraph"])
def test_values_with_quotes_braces_and_hashes_stay_values(engine: str) -> None:
    kb = _awkward_kb()
    store = sparql.open_kb(kb, engine=engine)
    rows = sparql.run(store, "objects_for_action", actionLabel="cut {it} # now", all=True).rows
    assert [r["objectLabel"] for r in rows] == ['say "}" # hi', "O'Brien's {knife}"]
    ranked = sparql.run(store, "actions_for_objects", objectLabel=['say "}" # hi']).rows
    assert [r["actionLabel"] for r in ranked] == ["cut {it} # now"]
    injection = 'x"@en } ?a ?b ?c . { "'
    assert sparql.run(store, "objects_for_action", actionLabel=injection).rows == ()
