"""The knowledge base as a networkx graph: relations, substitutes, groups.

The KB is a weighted bipartite graph: one node per action and per object,
one edge per pair whose label is in *labels* (required and optional by
default), with the posterior as edge attributes. On top of it:

:func:`relation`
    the actions that link two objects, with the posterior of their
    *co-involvement*, and the shortest explanation path.
:func:`similar_objects`
    objects with similar action profiles (posterior-weighted Jaccard or
    SimRank), with a substitute score that discounts objects used together.
:func:`object_projection`, :func:`action_projection`
    the one-mode projections.
:func:`object_communities`
    groups of objects used together (Louvain on the object projection).
:func:`write_graphml`
    the graph for Gephi, Cytoscape or yEd.

Node ids are ``"action:<name>"`` and ``"object:<name>"`` (GraphML needs
strings); attribute ``name`` holds the name, ``kind`` ``"action"`` or
``"object"`` and ``bipartite`` 0 or 1.

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> kb = KnowledgeBase().fit(thesis_episodes())
>>> rel = relation(kb, "pen", "paper")
>>> rel.actions[0].action, rel.method.value
('write something down', 'co_involvement')
"""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, TypeAlias, cast

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from semkg._atomic import atomic_write
from semkg.errors import UnknownNameError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.priors import Prior
from semkg.stats import LABELS, BetaPosterior, Label

__all__ = [
    "CoInvolvement",
    "ObjectSimilarity",
    "Relation",
    "RelationMethod",
    "SimilarityMethod",
    "action_node",
    "action_projection",
    "kb_graph",
    "object_communities",
    "object_node",
    "object_projection",
    "relation",
    "similar_objects",
    "write_graphml",
]

#: A fitted knowledge base or a graph made by :func:`kb_graph`.
KBOrGraph: TypeAlias = "KnowledgeBase | nx.Graph[str]"


def action_node(name: str) -> str:
    """The node id of action *name*."""
    return f"action:{name}"


def object_node(name: str) -> str:
    """The node id of object *name*."""
    return f"object:{name}"


def kb_graph(
    kb: KnowledgeBase, *, labels: Collection[Label | str] | None = (Label.REQUIRED, Label.OPTIONAL)
) -> nx.Graph[str]:
    """The KB as a bipartite graph of actions and objects.

    Parameters
    ----------
    kb
        A fitted knowledge base.
    labels
        Pairs with these labels become edges; ``None`` keeps every pair with
        at least one involved episode.

    Returns
    -------
    networkx.Graph
        Every action and object is a node (also those without edges). Edge
        attributes: ``label``, ``mean`` (also ``weight``), ``lower``,
        ``upper``, ``confidence``, ``undecided``, ``episodes``, ``involved``, and ``cost``
        ``= -log(mean)`` for shortest paths that prefer strong links.
    """
    check_is_fitted(kb)
    graph: nx.Graph[str] = nx.Graph(name="semkg knowledge base")
    for a in kb.actions:
        graph.add_node(action_node(a), name=a, kind="action", bipartite=0)
    for o in kb.objects:
        graph.add_node(object_node(o), name=o, kind="object", bipartite=1)
    if labels is None:
        keep = kb.counts_.involved > 0
    else:
        codes = [Label(label).code for label in labels]
        keep = np.isin(kb.labels_, codes)
    for i, j in zip(*np.nonzero(keep), strict=False):
        mean = float(kb.mean_[i, j])
        graph.add_edge(
            action_node(kb.actions[i]),
            object_node(kb.objects[j]),
            label=LABELS[int(kb.labels_[i, j])].value,
            mean=mean,
            weight=mean,
            cost=-math.log(mean),
            lower=float(kb.lower_[i, j]),
            upper=float(kb.upper_[i, j]),
            confidence=float(kb.confidence_[i, j]),
            undecided=bool(kb.undecided_[i, j]),
            episodes=int(kb.counts_.episodes[i, j]),
            involved=int(kb.counts_.involved[i, j]),
        )
    return graph


def _as_graph(kb_or_graph: KBOrGraph) -> nx.Graph[str]:
    if isinstance(kb_or_graph, KnowledgeBase):
        return kb_graph(kb_or_graph)
    return kb_or_graph


def _nodes_of_kind(graph: nx.Graph[str], kind: str) -> list[str]:
    return [n for n, d in graph.nodes(data=True) if d.get("kind") == kind]


def object_projection(kb_or_graph: KBOrGraph) -> nx.Graph[str]:
    """Objects linked when an action uses both.

    The weight of an edge is the sum over shared actions of the product of
    the two posterior means (the expected number of actions, among the
    shared ones, that involve both if they were independent); attribute
    ``via`` lists the shared actions.
    """
    return _projection(_as_graph(kb_or_graph), keep="object", through="action")


def action_projection(kb_or_graph: KBOrGraph) -> nx.Graph[str]:
    """Actions linked when they use a common object; weights as in
    :func:`object_projection`, ``via`` lists the shared objects."""
    return _projection(_as_graph(kb_or_graph), keep="action", through="object")


def _projection(graph: nx.Graph[str], *, keep: str, through: str) -> nx.Graph[str]:
    projection: nx.Graph[str] = nx.Graph()
    projection.add_nodes_from((n, graph.nodes[n]) for n in _nodes_of_kind(graph, keep))
    for hub in _nodes_of_kind(graph, through):
        linked = sorted(graph[hub])
        name = graph.nodes[hub]["name"]
        for x, u in enumerate(linked):
            for v in linked[x + 1 :]:
                w = graph[hub][u]["mean"] * graph[hub][v]["mean"]
                if projection.has_edge(u, v):
                    projection[u][v]["weight"] += w
                    projection[u][v]["via"].append(name)
                else:
                    projection.add_edge(u, v, weight=w, via=[name])
    return projection


class RelationMethod(str, Enum):
    """How the co-involvement probability of a relation was obtained."""

    #: counted per episode: both involved among the episodes with both present
    CO_INVOLVEMENT = "co_involvement"
    #: only counts were known: product of the two posterior means (assumes
    #: the two objects are involved independently of each other)
    PRODUCT_OF_MEANS = "product_of_means"


@dataclass(frozen=True)
class CoInvolvement:
    """One action linking two objects.

    ``probability`` is the posterior mean of the rate at which an episode of
    the action involves both objects; ``interval`` its credible interval
    (with :attr:`RelationMethod.PRODUCT_OF_MEANS`, the product of the two
    95 % bounds, which covers at least 90 %). ``episodes`` are the episodes
    with both objects present and ``co_involved`` those that involved both
    (``None`` when only counts were known).
    """

    action: str
    probability: float
    interval: tuple[float, float]
    episodes: int
    co_involved: int | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "probability": self.probability,
            "interval": list(self.interval),
            "episodes": self.episodes,
            "co_involved": self.co_involved,
        }


@dataclass(frozen=True)
class Relation:
    """The answer to *how are these two objects related?*

    ``actions`` holds the actions where both were ever involved, most
    probable first; ``path`` the shortest path between the two objects in
    the graph of required and optional pairs (alternating object and action
    names; empty when none exists).
    """

    objects: tuple[str, str]
    method: RelationMethod
    actions: tuple[CoInvolvement, ...]
    path: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "objects": list(self.objects),
            "method": self.method.value,
            "actions": [a.to_dict() for a in self.actions],
            "path": list(self.path),
        }


def _explanation_path(graph: nx.Graph[str], a: str, b: str) -> tuple[str, ...]:
    try:
        nodes = nx.shortest_path(graph, object_node(a), object_node(b), weight="cost")
    except nx.NetworkXNoPath:
        return ()
    return tuple(graph.nodes[n]["name"] for n in nodes)


def relation(kb_or_graph: KBOrGraph, a: str, b: str) -> Relation:
    """The actions that link objects *a* and *b*, and an explanation path.

    With a :class:`KnowledgeBase` fitted on per-episode data, the
    co-involvement of each action is counted per episode: ``Beta(a0 + k,
    b0 + n - k)`` with ``n`` the episodes where both were present and ``k``
    those where both were involved. With counts only (a KB read from RDF, a
    count table, or a graph) it is the product of the two posterior means,
    and :attr:`Relation.method` says so.

    Raises
    ------
    UnknownNameError
        For an object the KB does not know (with the nearest names).
    """
    if isinstance(kb_or_graph, KnowledgeBase):
        kb = kb_or_graph
        ja, jb = kb.object_index(a), kb.object_index(b)
        a, b = kb.objects[ja], kb.objects[jb]
        graph = kb_graph(kb)
        if kb.episodes_ is not None:
            actions = _counted(kb, ja, jb)
            method = RelationMethod.CO_INVOLVEMENT
        else:
            actions = _product(kb, ja, jb)
            method = RelationMethod.PRODUCT_OF_MEANS
    else:
        graph = kb_or_graph
        for name in (a, b):
            if object_node(name) not in graph:
                raise UnknownNameError(f"unknown object {name!r} in the graph")
        actions = _product_from_graph(graph, a, b)
        method = RelationMethod.PRODUCT_OF_MEANS
    ordered = tuple(sorted(actions, key=lambda c: (-c.probability, c.action)))
    return Relation(
        objects=(a, b), method=method, actions=ordered, path=_explanation_path(graph, a, b)
    )


def _counted(kb: KnowledgeBase, ja: int, jb: int) -> list[CoInvolvement]:
    episodes = kb.episodes_
    if episodes is None:
        return []
    both_present = episodes.present[:, ja] & episodes.present[:, jb]
    both = episodes.involved[:, ja] & episodes.involved[:, jb]
    n_actions = len(episodes.actions)
    n = np.bincount(episodes.action_index[both_present], minlength=n_actions)
    k = np.bincount(episodes.action_index[both], minlength=n_actions)
    alpha, beta = _co_involvement_prior(kb, ja, jb)
    posterior = BetaPosterior(alpha + k, beta + n - k)
    lower, upper = posterior.interval(kb.thresholds.credible)
    mean = posterior.mean()
    return [
        CoInvolvement(
            action=episodes.actions[i],
            probability=float(mean[i]),
            interval=(float(lower[i]), float(upper[i])),
            episodes=int(n[i]),
            co_involved=int(k[i]),
        )
        for i in np.flatnonzero(k > 0)
    ]


def _co_involvement_prior(
    kb: KnowledgeBase, ja: int, jb: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(A,)`` Beta prior of the rate at which two objects are involved together.

    A flat prior applies as it is; under the hierarchical prior the joint
    rate's prior mean is the product of the two pairs' prior means, with the
    fitted concentration (see :mod:`semkg.hierarchy`).
    """
    flat = kb.flat_prior
    n_actions = len(kb.actions)
    if flat is not None or kb.hierarchical_prior_ is None:
        prior = flat if flat is not None else Prior()
        return np.full(n_actions, prior.alpha), np.full(n_actions, prior.beta)
    mean = kb.hierarchical_prior_.mean()
    joint = mean[:, ja] * mean[:, jb]
    kappa = kb.hierarchical_prior_.concentration
    return kappa * joint, kappa * (1.0 - joint)


def _product(kb: KnowledgeBase, ja: int, jb: int) -> list[CoInvolvement]:
    involved = kb.counts_.involved
    return [
        CoInvolvement(
            action=kb.actions[i],
            probability=float(kb.mean_[i, ja] * kb.mean_[i, jb]),
            interval=(
                float(kb.lower_[i, ja] * kb.lower_[i, jb]),
                float(kb.upper_[i, ja] * kb.upper_[i, jb]),
            ),
            episodes=int(min(kb.counts_.episodes[i, ja], kb.counts_.episodes[i, jb])),
            co_involved=None,
        )
        for i in np.flatnonzero((involved[:, ja] > 0) & (involved[:, jb] > 0))
    ]


def _product_from_graph(graph: nx.Graph[str], a: str, b: str) -> list[CoInvolvement]:
    u, v = object_node(a), object_node(b)
    rows = []
    for action in sorted(set(graph[u]) & set(graph[v])):
        eu, ev = graph[action][u], graph[action][v]
        rows.append(
            CoInvolvement(
                action=graph.nodes[action]["name"],
                probability=eu["mean"] * ev["mean"],
                interval=(eu["lower"] * ev["lower"], eu["upper"] * ev["upper"]),
                episodes=min(eu["episodes"], ev["episodes"]),
                co_involved=None,
            )
        )
    return rows


class SimilarityMethod(str, Enum):
    """How :func:`similar_objects` compares objects."""

    #: weighted Jaccard of the posterior-mean involvement profiles over actions
    PROFILE = "profile"
    #: networkx SimRank on the graph of all pairs with any involvement
    SIMRANK = "simrank"


@dataclass(frozen=True)
class ObjectSimilarity:
    """How alike two objects are used.

    ``similarity`` in [0, 1] compares the action profiles;
    ``together`` is the share of episodes involving either object that
    involved both (per episode; the profile overlap when only counts are
    known); ``substitute = similarity * (1 - together)`` is high for objects
    used for the same actions but instead of each other.
    """

    object: str
    other: str
    similarity: float
    together: float
    substitute: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "object": self.object,
            "other": self.other,
            "similarity": self.similarity,
            "together": self.together,
            "substitute": self.substitute,
        }


def _together(kb: KnowledgeBase, j: int) -> NDArray[np.float64]:
    """Per other object, the share of episodes with either involved that had both."""
    episodes = kb.episodes_
    if episodes is None or j >= len(episodes.objects):
        profile = kb.mean_
        both = np.minimum(profile[:, [j]], profile).sum(axis=0)
        either = np.maximum(profile[:, [j]], profile).sum(axis=0)
        return np.asarray(np.divide(both, either, out=np.zeros_like(both), where=either > 0))
    involved = episodes.involved.astype(np.int64)
    both = involved[:, j] @ involved
    either = involved[:, j].sum() + involved.sum(axis=0) - both
    share = np.divide(both, either, out=np.zeros(both.shape), where=either > 0)
    out = np.zeros(len(kb.objects))
    out[: len(share)] = share
    return out


def similar_objects(
    kb: KnowledgeBase,
    obj: str,
    *,
    method: SimilarityMethod | str = SimilarityMethod.PROFILE,
    top: int | None = 5,
) -> tuple[ObjectSimilarity, ...]:
    """Objects used like *obj*, most likely substitutes first.

    Parameters
    ----------
    kb
        A fitted knowledge base.
    obj
        The object to compare the others with.
    method
        ``"profile"``: weighted Jaccard (Ruzicka) similarity
        ``sum_a min(p_a, q_a) / sum_a max(p_a, q_a)`` of the posterior-mean
        involvement rates over actions, each taken above the object's
        baseline (its smallest rate), so that two objects alike only in
        being rarely used are not similar, and an object used half as often
        for the same actions is half as similar. ``"simrank"``: SimRank on the graph of pairs with
        any involvement (structural, ignores the rates).
    top
        How many to return (``None`` for all).

    Returns
    -------
    tuple of ObjectSimilarity
        Objects with a positive similarity, by decreasing substitute score,
        then similarity.
    """
    j = kb.object_index(obj)
    chosen = SimilarityMethod(method)
    if chosen is SimilarityMethod.PROFILE:
        profile = kb.mean_ - kb.mean_.min(axis=0, keepdims=True)
        both = np.minimum(profile[:, [j]], profile).sum(axis=0)
        either = np.maximum(profile[:, [j]], profile).sum(axis=0)
        similarity = np.divide(both, either, out=np.zeros(either.shape), where=either > 0)
    else:
        graph = kb_graph(kb, labels=None)
        # One source node gives a dict of scores (a float only for a source and a target).
        scores = cast(
            "dict[str, float]", nx.simrank_similarity(graph, source=object_node(kb.objects[j]))
        )
        similarity = np.array([float(scores.get(object_node(o), 0.0)) for o in kb.objects])
    together = _together(kb, j)
    rows = [
        ObjectSimilarity(
            object=kb.objects[j],
            other=kb.objects[x],
            similarity=float(np.clip(similarity[x], 0.0, 1.0)),
            together=float(together[x]),
            substitute=float(np.clip(similarity[x], 0.0, 1.0) * (1.0 - together[x])),
        )
        for x in range(len(kb.objects))
        if x != j and similarity[x] > 0
    ]
    rows.sort(key=lambda r: (-r.substitute, -r.similarity, r.other))
    return tuple(rows if top is None else rows[:top])


def object_communities(
    kb_or_graph: KBOrGraph, *, seed: int = 0, resolution: float = 1.0
) -> tuple[frozenset[str], ...]:
    """Groups of objects used together: Louvain on :func:`object_projection`.

    Objects that no action links to another form groups of their own.
    Deterministic for a given *seed*; largest groups first.
    """
    projection = object_projection(kb_or_graph)
    if projection.number_of_nodes() == 0:
        return ()
    groups = nx.community.louvain_communities(
        projection, weight="weight", resolution=resolution, seed=seed
    )
    named = [frozenset(projection.nodes[n]["name"] for n in group) for group in groups]
    named.sort(key=lambda g: (-len(g), sorted(g)))
    return tuple(named)


def write_graphml(
    kb_or_graph: KBOrGraph,
    path: str | os.PathLike[str],
    *,
    labels: Collection[Label | str] | None = (Label.REQUIRED, Label.OPTIONAL),
) -> Path:
    """Write the bipartite graph as GraphML, atomically.

    Nodes carry ``label`` (the name, which Gephi, Cytoscape and yEd show),
    ``name`` and ``kind``; edges the attributes of :func:`kb_graph`, among
    them ``label`` (required / optional) and ``undecided``.

    Parameters
    ----------
    labels
        Which pairs become edges when a KB is given (see :func:`kb_graph`).
    """
    graph = (
        kb_graph(kb_or_graph, labels=labels)
        if isinstance(kb_or_graph, KnowledgeBase)
        else kb_or_graph
    )
    target = Path(path)
    with atomic_write(target, binary=True) as handle:
        nx.write_graphml(_graphml_ready(graph), handle)
    return target


def _graphml_ready(graph: nx.Graph[str]) -> nx.Graph[str]:
    """A copy whose attribute values GraphML can store (no lists)."""
    ready: nx.Graph[str] = nx.Graph(name=str(graph.graph.get("name", "")))
    for node, data in graph.nodes(data=True):
        shown = {"label": str(data.get("name", node))}  # what graph viewers display
        ready.add_node(node, **shown, **{k: _scalar(v) for k, v in data.items()})
    for u, v, data in graph.edges(data=True):
        ready.add_edge(u, v, **{k: _scalar(v) for k, v in data.items()})
    return ready


def _scalar(value: Any) -> Any:
    if isinstance(value, Sequence) and not isinstance(value, str):
        return ";".join(map(str, value))
    return value
