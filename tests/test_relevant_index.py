"""semkg:relevantFor: the writer states it on exactly the relevant nodes, the
named queries find those nodes through it, and a KB file without it (written
before semkg stated it) answers the same rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rdflib import Graph, URIRef

from semkg import sparql
from semkg.errors import KBIntegrityError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.rdf import kb_to_graph, read_kb, write_kb
from semkg.sparql.queryfile import without_sparse_parts, without_unindexed_parts
from semkg.stats import Label
from semkg.validate import validate_graph

ENGINES = ("oxigraph", "rdflib")
#: The queries that find the relevant nodes through semkg:relevantFor, with
#: the parameter sets each is run with.
INDEXED = (
    ("objects_for_action", {}),
    ("objects_for_action", {"all": True}),
    ("relevant_objects_for_action", {}),
    ("required_objects_for_action", {}),
)


def _relevant_pairs(kb: KnowledgeBase) -> set[tuple[str, str]]:
    """The relevant pairs by the API: required, optional, or undecided."""
    return {
        (action, o.object)
        for action in kb.actions
        for o in kb.objects_for(action).objects
        if o.label is not Label.NOT_REQUIRED or o.undecided
    }


def _stated(graph: Graph) -> set[tuple[str, str]]:
    """The (action, object) labels of the nodes that state semkg:relevantFor,
    checking that it names the node's own action."""
    label = URIRef("http://www.w3.org/2000/01/rdf-schema#label")
    found = set()
    for node, action in graph.subject_objects(SEMKG.relevantFor):
        assert graph.value(node, SEMKG.action) == action, node
        obj = graph.value(node, SEMKG.object)
        found.add((str(graph.value(action, label)), str(graph.value(obj, label))))
    return found


def test_the_writer_states_it_on_exactly_the_relevant_nodes(thesis_kb: KnowledgeBase) -> None:
    relevant = _relevant_pairs(thesis_kb)
    assert 0 < len(relevant) < len(thesis_kb.actions) * len(thesis_kb.objects)
    # "light the candle" x jar is an undecided not-required pair: it is relevant.
    assert ("light the candle", "jar") in relevant
    assert _stated(kb_to_graph(thesis_kb)) == relevant


def test_a_sparse_file_states_it_on_its_relevant_stored_nodes(thesis_kb: KnowledgeBase) -> None:
    sparse = KnowledgeBase(layout="sparse").fit(thesis_kb.counts_)
    stored = sparse.pair_counts_
    kept = {
        (a, o)
        for a, o in _relevant_pairs(sparse)
        if stored.find(np.array([sparse.action_index(a)]), np.array([sparse.object_index(o)]))[0]
        >= 0
    }
    assert _stated(kb_to_graph(sparse)) == kept


def _without_index(path: Path, target: Path) -> Path:
    """A copy of an N-Triples KB file as semkg wrote it before semkg:relevantFor."""
    predicate = f"<{SEMKG.relevantFor}>"
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    kept = [line for line in lines if predicate not in line]
    assert len(kept) < len(lines)
    target.write_text("".join(kept), encoding="utf-8")
    return target


@pytest.mark.parametrize("engine", ENGINES)
def test_a_file_without_it_answers_the_same_rows(
    thesis_kb: KnowledgeBase, tmp_path: Path, engine: str
) -> None:
    path = write_kb(thesis_kb, tmp_path / "kb.nt")
    older = sparql.open_kb(_without_index(path, tmp_path / "older.nt"), engine=engine)
    current = sparql.open_kb(path, engine=engine)
    for name, params in INDEXED:
        query = sparql.find_query(name)
        assert query.has_unindexed_parts, name
        for action in thesis_kb.actions:
            text = query.bind(actionLabel=action, **params)
            want = sparql.run(current, name, actionLabel=action, **params).rows
            assert want, (name, action)
            # Through semkg (the unindexed part kept only for the older file)
            # and as the whole file, as any SPARQL tool runs it.
            assert sparql.run(older, name, actionLabel=action, **params).rows == want
            assert older.select(text).rows == want, (name, action)
            assert current.select(text).rows == want, (name, action)
        dense = without_sparse_parts(text)  # both files are dense
        assert sparql.fit_to_kb(query, text, older) == dense
        assert sparql.fit_to_kb(query, text, current) == without_unindexed_parts(dense)
        assert "semkg:relevantFor" in without_unindexed_parts(dense)


def test_the_default_answer_is_the_api_without_its_decided_tail(
    thesis_kb: KnowledgeBase,
) -> None:
    backend = sparql.open_kb(thesis_kb, engine="oxigraph")
    for action in thesis_kb.actions:
        rows = sparql.run(backend, "objects_for_action", actionLabel=action).rows
        api = [
            o.object
            for o in thesis_kb.objects_for(action).objects
            if o.label is not Label.NOT_REQUIRED or o.undecided
        ]
        assert [r["objectLabel"] for r in rows] == api
        everything = sparql.run(backend, "objects_for_action", actionLabel=action, all=True)
        assert [r["objectLabel"] for r in everything.rows] == [
            o.object for o in thesis_kb.objects_for(action).objects
        ]


NODE = URIRef(DEFAULT_KB_BASE + "Involvement_CutTheApple_Knife")  # required
TAIL = URIRef(DEFAULT_KB_BASE + "Involvement_CutTheApple_Pen")  # decided not required
OTHER_ACTION = URIRef(DEFAULT_KB_BASE + "LightTheCandle")


@pytest.mark.parametrize(
    "change",
    ["dropped from a required node", "stated on a not-required node", "another action named"],
)
def test_a_wrong_statement_is_named(thesis_kb: KnowledgeBase, tmp_path: Path, change: str) -> None:
    graph = kb_to_graph(thesis_kb)
    assert graph.value(TAIL, SEMKG.relevantFor) is None
    if change == "dropped from a required node":
        graph.remove((NODE, SEMKG.relevantFor, None))
        node = NODE
    elif change == "stated on a not-required node":
        graph.add((TAIL, SEMKG.relevantFor, graph.value(TAIL, SEMKG.action)))
        node = TAIL
    else:
        graph.set((NODE, SEMKG.relevantFor, OTHER_ACTION))
        node = NODE
    shapes = validate_graph(graph, source="kb.ttl")
    assert not shapes.conforms
    assert any(
        "relevantFor" in v.message and v.focus_node.endswith(node.rsplit("/", 1)[-1])
        for v in shapes.violations
    ), shapes.lines()
    # Reading the file checked refuses it too, naming the node.
    path = tmp_path / "kb.nt"
    graph.serialize(path, format="nt", encoding="utf-8")
    with pytest.raises(KBIntegrityError, match=rf"{node.rsplit('/', 1)[-1]}.*relevantFor"):
        read_kb(path)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_part_all_switches_on_changes_no_row(thesis_kb: KnowledgeBase, engine: str) -> None:
    query = sparql.find_query("objects_for_action")
    # The same file with its switched part unmarked: binding keeps it whole.
    whole = sparql.QueryFile.parse(
        query.text.replace("# if ?all ", "# (if ?all) "), name="objects_for_action"
    )
    assert "FILTER (?all)" not in query.bind(actionLabel="cut the apple")
    assert "FILTER (?all)" in query.bind(actionLabel="cut the apple", all=True)
    assert "FILTER (?all)" in whole.bind(actionLabel="cut the apple")
    backend = sparql.open_kb(thesis_kb, engine=engine)
    for action in thesis_kb.actions:
        for everything in (False, True):
            want = sparql.run(backend, query, actionLabel=action, all=everything).rows
            assert sparql.run(backend, whole, actionLabel=action, all=everything).rows == want
            assert len(want) == len(thesis_kb.objects) if everything else len(want) < 11


def test_a_file_without_it_is_read_checked_and_conforms(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    # The statement only repeats semkg:action on the relevant nodes: a file
    # that states it on no node is a consistent KB (read checked, valid).
    older = _without_index(write_kb(thesis_kb, tmp_path / "kb.nt"), tmp_path / "older.nt")
    assert read_kb(older).equals(thesis_kb)
    report = validate_graph(Graph().parse(older, format="nt"), source="older.nt")
    assert report.conforms, report.lines()
    # Once one node states it, every relevant node must.
    text = older.read_text(encoding="utf-8")
    line = f"<{NODE}> <{SEMKG.relevantFor}> <{DEFAULT_KB_BASE}CutTheApple> .\n"
    (tmp_path / "one.nt").write_text(text + line, encoding="utf-8")
    with pytest.raises(KBIntegrityError, match="relevantFor"):
        read_kb(tmp_path / "one.nt")
    assert not validate_graph(Graph().parse(tmp_path / "one.nt", format="nt")).conforms
