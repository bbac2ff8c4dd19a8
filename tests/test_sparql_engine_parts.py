"""The ``# oxigraph`` / ``# not oxigraph`` parts of the shipped queries: each
engine runs one way of reading the same values, and the rows are the same."""

from __future__ import annotations

import pytest

from semkg import sparql
from semkg.kb import KnowledgeBase
from semkg.sparql.queryfile import for_engine

ENGINES = ("oxigraph", "rdflib")
OBJECT_SETS = (["pen", "paper"], ["glass", "jar"], ["knife"], ["candle", "lighter", "remote"])


def _with_engine_parts() -> list[str]:
    return [name for name in sparql.list_queries() if sparql.find_query(name).has_engine_parts]


def test_actions_for_objects_has_engine_parts() -> None:
    assert "actions_for_objects" in _with_engine_parts()


@pytest.mark.parametrize("name", _with_engine_parts())
def test_each_engine_keeps_only_its_part(name: str) -> None:
    text = sparql.find_query(name).text
    for oxigraph in (True, False):
        kept = for_engine(text, oxigraph=oxigraph)
        assert ("# oxigraph begin" in kept) is oxigraph
        assert ("# not oxigraph begin" in kept) is not oxigraph
        # Everything outside the parts stays, in order.
        assert for_engine(kept, oxigraph=not oxigraph) == for_engine(
            for_engine(text, oxigraph=True), oxigraph=False
        )


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("closed", [False, True])
def test_the_whole_file_gives_the_rows_semkg_runs(
    thesis_kb: KnowledgeBase, engine: str, closed: bool
) -> None:
    # The whole file: both engine parts, and the closed world's switched part
    # kept (unmarked) even when ?closedWorld is false.
    query = sparql.find_query("actions_for_objects")
    whole = sparql.QueryFile.parse(
        query.text.replace("# if ?closedWorld ", "# (if ?closedWorld) "),
        name="actions_for_objects",
    )
    backend = sparql.open_kb(thesis_kb, engine=engine)
    for objects in OBJECT_SETS:
        fitted = sparql.run(backend, query, objectLabel=objects, closedWorld=closed).rows
        assert fitted, objects
        text = whole.bind(objectLabel=objects, closedWorld=closed)
        assert "# oxigraph begin" in text and "# not oxigraph begin" in text
        assert backend.select(text).rows == fitted, objects
