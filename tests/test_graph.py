"""Tests of semkg.graph: the bipartite graph, relations, substitutes, groups."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import pytest

from semkg.errors import UnknownNameError
from semkg.graph import (
    RelationMethod,
    SimilarityMethod,
    action_node,
    action_projection,
    kb_graph,
    object_communities,
    object_node,
    object_projection,
    relation,
    similar_objects,
    write_graphml,
)
from semkg.kb import KnowledgeBase

from .crafted import substitutes_study


@pytest.fixture(scope="module")
def kb() -> KnowledgeBase:
    return KnowledgeBase(prior="uniform").fit(substitutes_study())  # numbers below: flat prior


def test_graph_is_bipartite_with_posterior_attributes(kb: KnowledgeBase) -> None:
    graph = kb_graph(kb)
    assert nx.is_bipartite(graph)
    assert graph.number_of_nodes() == len(kb.actions) + len(kb.objects)
    edge = graph[action_node("slice the bread")][object_node("bread")]
    assert edge["label"] == "required"
    assert edge["mean"] == pytest.approx(21 / 22)
    assert edge["lower"] < edge["mean"] < edge["upper"]
    # not-required pairs are no edges by default, every involved pair with labels=None
    assert not graph.has_edge(action_node("write"), object_node("bread"))
    assert kb_graph(kb, labels=None).number_of_edges() == int((kb.counts_.involved > 0).sum())


def test_relation_counts_co_involvement_per_episode(kb: KnowledgeBase) -> None:
    rel = relation(kb, "bread", "board")
    assert rel.method is RelationMethod.CO_INVOLVEMENT
    (link,) = rel.actions
    assert (link.action, link.episodes, link.co_involved) == ("slice the bread", 20, 8)
    assert link.probability == pytest.approx(9 / 22)
    assert link.interval[0] < link.probability < link.interval[1]
    assert rel.path == ("bread", "slice the bread", "board")


def test_substitutes_are_never_co_involved(kb: KnowledgeBase) -> None:
    rel = relation(kb, "knife", "butter knife")
    assert rel.actions == ()
    # ... but the graph explains them through the action they share
    assert rel.path == ("knife", "slice the bread", "butter knife")


def test_relation_from_counts_only_says_so(kb: KnowledgeBase) -> None:
    counts_kb = KnowledgeBase(prior="uniform").fit(kb.counts_)
    rel = relation(counts_kb, "bread", "board")
    assert rel.method is RelationMethod.PRODUCT_OF_MEANS
    (link,) = rel.actions
    assert link.co_involved is None
    expected = (
        counts_kb.pair("slice the bread", "bread").mean
        * counts_kb.pair("slice the bread", "board").mean
    )
    assert link.probability == pytest.approx(expected)
    assert rel.to_dict()["method"] == "product_of_means"


def test_relation_on_a_graph_and_without_path(kb: KnowledgeBase) -> None:
    graph = kb_graph(kb)
    rel = relation(graph, "pen", "paper")
    assert rel.method is RelationMethod.PRODUCT_OF_MEANS
    assert [a.action for a in rel.actions] == ["write"]
    assert relation(kb, "pen", "bread").path == ()
    with pytest.raises(UnknownNameError, match="knif"):
        relation(kb, "knif", "bread")
    with pytest.raises(UnknownNameError):
        relation(graph, "spoon", "bread")


def test_relation_json_shape(kb: KnowledgeBase) -> None:
    payload = relation(kb, "pen", "paper").to_dict()
    assert payload["objects"] == ["pen", "paper"]
    assert set(payload["actions"][0]) >= {"action", "probability", "interval", "episodes"}
    assert payload["path"] == ["pen", "write", "paper"]


@pytest.mark.parametrize("method", list(SimilarityMethod))
def test_planted_substitute_is_found(kb: KnowledgeBase, method: SimilarityMethod) -> None:
    best = similar_objects(kb, "knife", method=method, top=3)
    assert best[0].other == "butter knife"
    assert best[0].together == 0.0
    if method is SimilarityMethod.PROFILE:
        assert best[0].similarity == pytest.approx(1.0)
    # the bread is used for the same action, but always with the knife: a complement
    rows = {s.other: s for s in similar_objects(kb, "knife", method=method, top=None)}
    assert rows["bread"].together == pytest.approx(0.5)
    assert rows["board"].together == pytest.approx(4 / 14)
    assert max(rows["bread"].substitute, rows["board"].substitute) < best[0].substitute
    assert "pen" not in rows  # never used for slicing: no similarity at all


def test_projection_and_communities(kb: KnowledgeBase) -> None:
    projection = object_projection(kb)
    assert projection.has_edge(object_node("pen"), object_node("paper"))
    assert not projection.has_edge(object_node("pen"), object_node("bread"))
    assert projection[object_node("pen")][object_node("paper")]["via"] == ["write"]
    actions = action_projection(kb)
    assert set(actions.nodes) == {action_node("write"), action_node("slice the bread")}
    assert actions.number_of_edges() == 0  # the two actions share no required/optional object
    groups = object_communities(kb, seed=1)
    assert groups == object_communities(kb, seed=1)
    assert frozenset({"pen", "paper"}) in groups
    assert any({"bread", "knife", "butter knife"} <= g for g in groups)


def test_graphml_round_trip(kb: KnowledgeBase, tmp_path: Path) -> None:
    path = write_graphml(kb, tmp_path / "kb.graphml")
    back = nx.read_graphml(path)
    assert set(back.nodes) == set(kb_graph(kb).nodes)
    assert back.nodes[object_node("knife")]["kind"] == "object"
    edge = back[action_node("write")][object_node("pen")]
    assert edge["label"] == "required" and edge["mean"] == pytest.approx(21 / 22)
