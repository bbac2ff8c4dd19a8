"""Reading a KB back from RDF: one pass over the triples into an index, then
the KB built through its constructor parameters and the learned state the
build records (:class:`semkg.kb.RestoredState`)."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np
import pyoxigraph
from numpy.typing import NDArray
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import OWL, PROV, RDF, RDFS

from semkg._rdfterms import OXIGRAPH_FORMATS, literal_value, rdf_file
from semkg.consistency import check_counts, check_read, kb_base
from semkg.episodes import CRITERIA, CountTable
from semkg.errors import (
    KBIntegrityError,
    ParameterError,
    RDFFormatError,
    SemkgError,
    first_line,
)
from semkg.hierarchy import HierarchicalPrior
from semkg.kb import KnowledgeBase, RestoredState
from semkg.namespace import SEMKG
from semkg.pairs import PairCounts
from semkg.rdf._blocks import COUNT_ORDER, NodeTable, read_blocks
from semkg.rdf._nodeindex import index_path, read_node_index
from semkg.rdf._shape import parse_size_counts, parse_type_counts, remember_build_time
from semkg.rdf._writer import written_as
from semkg.recognition import Temperatures
from semkg.taxonomy import Taxonomy

__all__ = ["graph_to_kb", "read_kb"]

_MAX_COUNT = 2**53
#: A software IRI the consistency check takes (``prov:wasAssociatedWith``).
_SOFTWARE_FORM = re.compile(r"https://w3id\.org/semkg/software/[^\s<>\"{}|\\^`]+")


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class _Iri(str):
    """An IRI (or ``_:`` blank node) among the values of a :class:`_TripleIndex`;
    plain ``str`` values are string literals."""


class _TripleIndex:
    """Subject -> predicate -> values, literals as Python values.

    Reading a KB needs a handful of lookups per node; a dictionary built in
    one pass over the triples serves them from rdflib graphs and from
    Oxigraph's parser alike (the latter reads millions of triples in
    seconds, where an rdflib graph takes minutes).
    """

    def __init__(self, where: str) -> None:
        self.where = where
        self.values: dict[str, dict[str, list[object]]] = {}
        self.typed: dict[tuple[str, str], list[str]] = {}
        #: The involvement nodes, when a reader gathered them apart (see NodeTable).
        self.nodes: NodeTable | None = None

    def add(self, subject: str, predicate: str, value: object) -> None:
        """Record one triple (callers skip predicates outside :data:`_READ`)."""
        self.values.setdefault(subject, {}).setdefault(predicate, []).append(value)
        if predicate in _INDEXED and isinstance(value, _Iri):
            self.typed.setdefault((predicate, value), []).append(subject)

    def subjects(self, predicate: URIRef, value: URIRef) -> list[str]:
        return self.typed.get((str(predicate), str(value)), [])

    def has(self, subject: str, predicate: URIRef) -> bool:
        return str(predicate) in self.values.get(subject, {})

    def all(self, subject: str, predicate: URIRef) -> list[object]:
        return self.values.get(subject, {}).get(str(predicate), [])

    def one(self, subject: str, predicate: URIRef) -> object:
        values = self.all(subject, predicate)
        if len(values) != 1:
            raise RDFFormatError(
                f"{self.where}: {subject} has {len(values)} values of {predicate}, "
                "expected exactly one"
            )
        return values[0]

    def number(self, subject: str, predicate: URIRef) -> float:
        value = self.one(subject, predicate)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RDFFormatError(
                f"{self.where}: {predicate} of {subject} is not a number: {value!r}"
            )
        number = float(value) if abs(value) < 2.0**1023 else math.inf
        if not math.isfinite(number):
            raise RDFFormatError(
                f"{self.where}: {predicate} of {subject} is not a finite number: {value!r}"
            )
        return number

    def count(self, subject: str, predicate: URIRef) -> int:
        """A whole number of episodes: 0 <= n <= 2**53 (exact as a double)."""
        value = self.one(subject, predicate)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or (isinstance(value, float) and not value.is_integer())
            or not 0 <= value <= _MAX_COUNT
        ):
            raise RDFFormatError(
                f"{self.where}: {predicate} of {subject} must be a whole number of episodes "
                f"between 0 and 2^53, found {_shown(value)}"
            )
        return int(value)

    def text(self, subject: str, predicate: URIRef) -> str:
        return str(self.one(subject, predicate))


_INDEXED = {str(RDF.type), str(RDFS.subClassOf)}
#: The predicates a KB is rebuilt from; the derived numbers (means, masses,
#: intervals, ...) are recomputed, so their triples are not even converted.
_READ = _INDEXED | {
    str(term)
    for term in (
        RDFS.label,
        PROV.used,
        PROV.wasAssociatedWith,
        PROV.endedAtTime,
        SEMKG.position,
        SEMKG.action,
        SEMKG.object,
        SEMKG.episodes,
        SEMKG.graspedEpisodes,
        SEMKG.movedEpisodes,
        SEMKG.stateChangedEpisodes,
        SEMKG.involvedEpisodes,
        SEMKG.pseudoAlpha,
        SEMKG.pseudoBeta,
        SEMKG.involvementTypeCounts,
        SEMKG.actionEpisodes,
        SEMKG.priorEffect,
        SEMKG.priorModel,
        SEMKG.priorIntercept,
        SEMKG.priorConcentration,
        SEMKG.temperatureNamesOpen,
        SEMKG.temperatureNamesClosed,
        SEMKG.temperatureTypesOpen,
        SEMKG.temperatureTypesClosed,
        SEMKG.temperatureSource,
        SEMKG.typeConcentration,
        SEMKG.sizeCounts,
        SEMKG.unmeasuredCriterion,
        SEMKG.decisionRule,
        SEMKG.priorAlpha,
        SEMKG.priorBeta,
        SEMKG.requiredThreshold,
        SEMKG.notRequiredThreshold,
        SEMKG.decisiveness,
        SEMKG.credibleLevel,
        SEMKG.actionPrior,
        SEMKG.involvedEstimated,
        SEMKG.pairStorage,
        # A sparse KB read trusted takes these instead of a pass over every pair.
        SEMKG.totalLogNotInvolved,
        SEMKG.totalLogOneMinusMean,
    )
}


def _index_graph(graph: Graph, where: str) -> _TripleIndex:
    index = _TripleIndex(where)
    for s, p, o in graph:
        if str(p) not in _READ:
            continue
        value: object
        if isinstance(o, Literal):
            value = literal_value(str(o), str(o.datatype) if o.datatype else None)
        else:
            value = _Iri(o.n3() if not isinstance(o, URIRef) else str(o))
        index.add(str(s) if isinstance(s, URIRef) else s.n3(), str(p), value)
    return index


def _index_file(file: Path, fmt: str, keep: list[pyoxigraph.Quad] | None = None) -> _TripleIndex:
    index = _TripleIndex(str(file))
    for quad in pyoxigraph.parse(path=str(file), format=OXIGRAPH_FORMATS[fmt]):
        if keep is not None:
            keep.append(quad)  # every triple, for the consistency check
        _add_quad(index, quad)
    return index


def _add_quad(index: _TripleIndex, quad: pyoxigraph.Quad) -> None:
    predicate = quad.predicate.value
    if predicate not in _READ:
        return
    subject, obj = quad.subject, quad.object
    value: object
    if isinstance(obj, pyoxigraph.Literal):
        value = literal_value(obj.value, obj.datatype.value)
    elif isinstance(obj, pyoxigraph.NamedNode):
        value = _Iri(obj.value)
    else:
        value = _Iri(str(obj))
    key = subject.value if isinstance(subject, pyoxigraph.NamedNode) else str(subject)
    index.add(key, predicate, value)


def _index_blocks(file: Path) -> _TripleIndex | None:
    """The index of a semkg N-Triples file read by blocks (:mod:`semkg.rdf._blocks`):
    a sparse file's stored nodes as arrays, its other lines parsed as usual.
    None when the file is not semkg's layout (or holds a dense KB)."""
    index = _TripleIndex(str(file))

    def feed(text: bytes) -> None:
        for quad in pyoxigraph.parse(text, format=pyoxigraph.RdfFormat.N_TRIPLES):
            _add_quad(index, quad)

    where = str(file)
    nodes = read_blocks(file, feed, lambda text: parse_type_counts(text, where))
    if nodes is None:
        return None
    if nodes.size:
        builds = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)
        if len(builds) != 1 or not _evidence_pairs_only(index, builds[0]):
            return None  # only a sparse file's nodes are read apart
    index.nodes = nodes
    return index


#: The original a file was copied from and the content digest of the copy.
_CopyOf = tuple[Path, str]


def _index_node_index(file: Path, copy_of: _CopyOf | None = None) -> _TripleIndex | None:
    """The index of a sparse semkg N-Triples file whose node index
    (:mod:`semkg.rdf._nodeindex`) still describes it: the file's first part
    parsed, its nodes taken from the node index (that of the original, for
    *copy_of*). None without a usable one."""
    if copy_of is None:
        found = read_node_index(file)
    else:
        original, digest = copy_of
        found = read_node_index(file, index=index_path(original), digest=digest)
    if found is None:
        return None
    nodes, head_bytes = found
    index = _TripleIndex(str(file))
    with file.open("rb") as handle:
        head = handle.read(head_bytes)
    try:
        for quad in pyoxigraph.parse(head, format=pyoxigraph.RdfFormat.N_TRIPLES):
            _add_quad(index, quad)
    except (SyntaxError, ValueError):
        return None  # the offset cuts a line: not this file's index after all
    builds = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)
    if len(builds) != 1 or not _evidence_pairs_only(index, builds[0]):
        return None
    if index.subjects(RDF.type, SEMKG.Involvement):
        return None  # nodes before the offset: they would be counted twice
    index.nodes = nodes
    return index


def graph_to_kb(graph: Graph, *, where: str = "graph", trust: bool = False) -> KnowledgeBase:
    """Rebuild the KnowledgeBase an rdflib graph of :func:`kb_to_graph` describes.

    Unless *trust* is true the graph is checked as :func:`read_kb` checks a
    file (:mod:`semkg.consistency`): every stored node and number must be
    what semkg writes for the counts and parameters it records.

    Raises
    ------
    RDFFormatError
        When the graph lacks the build record or an involvement node is
        incomplete; the message names the node.
    KBIntegrityError
        For a graph whose stored values do not follow from its counts.
    """
    index = _index_graph(graph, where)
    kb = _index_to_kb(index, trust=trust)
    if not trust:
        text = graph.serialize(format="nt", encoding="utf-8")
        quads = list(pyoxigraph.parse(text, format=pyoxigraph.RdfFormat.N_TRIPLES))
        check_read(kb, quads, build=_build(index), where=where).raise_for_problems()
    return kb


def _build(index: _TripleIndex) -> str:
    """The one build record's IRI."""
    builds = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)
    if not builds:
        raise RDFFormatError(
            f"{index.where}: no semkg KB found (no semkg:KnowledgeBaseBuild record)"
        )
    if len(builds) != 1:
        raise RDFFormatError(
            f"{index.where}: expected one semkg:KnowledgeBaseBuild, found {len(builds)}"
        )
    return builds[0]


def _index_to_kb(index: _TripleIndex, *, trust: bool = False) -> KnowledgeBase:
    """The KB an index describes, built from the parameters it records and
    fitted to its counts with the learned state it records.

    Trusted, a sparse KB also takes the closed world's per-action totals the
    file records instead of recomputing them over every pair (a checked
    read recomputes them, so that the check compares them with the file)."""
    build = _build(index)
    actions = _ordered_classes(index, SEMKG.Action)
    objects = _ordered_classes(index, SEMKG.Object)
    sparse = _evidence_pairs_only(index, build)
    shared = {
        "actions": tuple(name for _, name in actions),
        "objects": tuple(name for _, name in objects),
        "involved_estimated": index.one(build, SEMKG.involvedEstimated) is True,
        "sources": tuple(_uri_to_path(str(u)) for u in index.all(build, PROV.used)),
        "unmeasured": _recorded_unmeasured(index, build),
    }
    counts: CountTable | PairCounts
    if sparse:
        nodes = _index_nodes(index, NodeTable() if index.nodes is None else index.nodes)
        counts, pseudo, type_counts = _stored_pairs(nodes, index.where, actions, objects, shared)
        # The counts hold the nodes now: the table goes before the fit needs its memory.
        del nodes
        index.nodes = None
    else:
        arrays, pseudo, type_counts = _pairs(index, actions, objects)
        counts = CountTable(
            episodes=arrays[0],
            in_hand=arrays[1],
            moved=arrays[2],
            state_changed=arrays[3],
            involved=arrays[4],
            **shared,  # type: ignore[arg-type]
        )
    kb = KnowledgeBase(
        rule=index.text(build, SEMKG.decisionRule),
        prior=_recorded_prior(index, build),
        pseudo_counts=pseudo or None,
        required=index.number(build, SEMKG.requiredThreshold),
        not_required=index.number(build, SEMKG.notRequiredThreshold),
        decisive=index.number(build, SEMKG.decisiveness),
        credible=index.number(build, SEMKG.credibleLevel),
        action_prior=index.text(build, SEMKG.actionPrior),
        taxonomy=_recorded_taxonomy(index, build, actions, objects),
        layout="sparse" if sparse else "dense",
    )
    restored = _restored_state(
        index, build, [iri for iri, _ in actions], [iri for iri, _ in objects], type_counts, counts
    )
    if sparse and trust:
        restored = replace(restored, totals=_recorded_totals(index, [iri for iri, _ in actions]))
    kb._fit_restored(counts, restored)
    ended = index.all(build, PROV.endedAtTime)
    if len(ended) == 1:
        remember_build_time(kb, str(ended[0]))
    return kb


def _ordered_classes(index: _TripleIndex, kind: URIRef) -> list[tuple[str, str]]:
    """``(IRI, label)`` of the action or object classes, in their recorded positions."""
    classes = [c for c in index.subjects(RDFS.subClassOf, kind) if not c.startswith("_:")]
    classes.sort(key=lambda c: index.number(c, SEMKG.position))
    return [(c, index.text(c, RDFS.label)) for c in classes]


_COUNT_PREDICATES = tuple(SEMKG[name] for name in COUNT_ORDER)

#: The :class:`PairCounts` names of :data:`_COUNT_PREDICATES`, in that order.
_COUNT_NAMES = ("episodes", "in_hand", "moved", "state_changed", "involved")

PseudoCounts = dict[tuple[str, str], tuple[float, float]]


def _pairs(
    index: _TripleIndex, actions: list[tuple[str, str]], objects: list[tuple[str, str]]
) -> tuple[NDArray[np.int64], PseudoCounts, NDArray[np.int64] | None]:
    """The involvement nodes' counts (stacked as :data:`_COUNT_PREDICATES`),
    pseudo-counts and involvement type counts (None when not recorded)."""
    where = index.where
    a_index = {iri: i for i, (iri, _) in enumerate(actions)}
    o_index = {iri: j for j, (iri, _) in enumerate(objects)}
    shape = (len(actions), len(objects))
    arrays = np.zeros((len(_COUNT_PREDICATES),) + shape, np.int64)
    seen = np.zeros(shape, bool)
    pseudo: PseudoCounts = {}
    type_counts = np.zeros(shape + (8,), np.int64)
    typed = np.zeros(shape, bool)
    for node in index.subjects(RDF.type, SEMKG.Involvement):
        action = index.one(node, SEMKG.action)
        obj = index.one(node, SEMKG.object)
        if action not in a_index or obj not in o_index:
            raise RDFFormatError(
                f"{where}: involvement {node} names an undeclared action or object"
            )
        i, j = a_index[str(action)], o_index[str(obj)]
        seen[i, j] = True
        for row, predicate in enumerate(_COUNT_PREDICATES):
            arrays[row, i, j] = index.count(node, predicate)
        if index.has(node, SEMKG.involvementTypeCounts):
            type_counts[i, j] = parse_type_counts(
                index.text(node, SEMKG.involvementTypeCounts), f"{where}: {node}"
            )
            typed[i, j] = True
        if index.has(node, SEMKG.pseudoAlpha):
            pseudo[(actions[i][1], objects[j][1])] = (
                index.number(node, SEMKG.pseudoAlpha),
                index.number(node, SEMKG.pseudoBeta),
            )
    if not seen.all():
        i, j = map(int, np.argwhere(~seen)[0])
        raise RDFFormatError(
            f"{where}: no involvement node for action {actions[i][1]!r} "
            f"and object {objects[j][1]!r}"
        )
    if typed.any() and not typed.all():
        raise RDFFormatError(f"{where}: involvement type counts are given for some pairs only")
    return arrays, pseudo, type_counts if typed.all() else None


def _evidence_pairs_only(index: _TripleIndex, build: str) -> bool:
    """True when the build says only the pairs with evidence have a node
    (``semkg:pairStorage semkg:EvidencePairs``); a build without the triple
    (or with ``semkg:EveryPair``) has a node for every pair."""
    stated = index.all(build, SEMKG.pairStorage)
    if not stated:
        return False
    value = index.one(build, SEMKG.pairStorage)
    if value == str(SEMKG.EvidencePairs):
        return True
    if value == str(SEMKG.EveryPair):
        return False
    raise RDFFormatError(
        f"{index.where}: semkg:pairStorage of {build} must be semkg:EvidencePairs or "
        f"semkg:EveryPair, found {_shown(value)}"
    )


def _index_nodes(index: _TripleIndex, table: NodeTable) -> NodeTable:
    """*table* with the involvement nodes of *index* added."""
    for node in index.subjects(RDF.type, SEMKG.Involvement):
        pseudo = (
            (index.number(node, SEMKG.pseudoAlpha), index.number(node, SEMKG.pseudoBeta))
            if index.has(node, SEMKG.pseudoAlpha) or index.has(node, SEMKG.pseudoBeta)
            else None
        )
        types = (
            parse_type_counts(
                index.text(node, SEMKG.involvementTypeCounts), f"{index.where}: {node}"
            )
            if index.has(node, SEMKG.involvementTypeCounts)
            else None
        )
        table.add(
            node,
            str(index.one(node, SEMKG.action)),
            str(index.one(node, SEMKG.object)),
            [index.count(node, predicate) for predicate in _COUNT_PREDICATES],
            pseudo,
            types,
        )
    return table


def _stored_pairs(
    nodes: NodeTable,
    where: str,
    actions: list[tuple[str, str]],
    objects: list[tuple[str, str]],
    shared: dict[str, Any],
) -> tuple[PairCounts, PseudoCounts, NDArray[np.int64] | None]:
    """A sparse file's nodes as the stored pairs' counts, pseudo-counts and
    involvement type counts (None when not recorded); no ``(A, O)`` array
    is built, except the type counts the fit keeps in that shape.

    Raises
    ------
    RDFFormatError
        For two nodes of one pair (their counts would otherwise be summed),
        or type counts on some nodes only.
    """
    objects_at = {iri: j for j, (iri, _) in enumerate(objects)}
    actions_at = {iri: i for i, (iri, _) in enumerate(actions)}
    action_of = np.array([actions_at.get(iri, -1) for iri in nodes.iris], np.int64)
    object_of = np.array([objects_at.get(iri, -1) for iri in nodes.iris], np.int64)
    action_iri, object_iri, columns = nodes.arrays()
    action = action_of[action_iri] if action_iri.size else action_iri
    obj = object_of[object_iri] if object_iri.size else object_iri
    unknown = np.flatnonzero((action < 0) | (obj < 0))
    if unknown.size:
        node = nodes.names.get(int(unknown[0]), "a node")
        raise RDFFormatError(f"{where}: involvement {node} names an undeclared action or object")
    keys = action * len(objects) + obj
    order = np.argsort(keys, kind="stable")
    twice = np.flatnonzero(np.diff(keys[order]) == 0)
    if twice.size:
        first, second = int(order[twice[0]]), int(order[twice[0] + 1])
        named = [nodes.names[n] for n in (first, second) if n in nodes.names]
        raise RDFFormatError(
            f"{where}: two involvement nodes for action {actions[action[first]][1]!r} and "
            f"object {objects[obj[first]][1]!r}" + (f" ({', '.join(named)})" if named else "")
        )
    counts = PairCounts.from_arrays(
        shared["actions"],
        shared["objects"],
        action,
        obj,
        {name: columns[:, c] for c, name in enumerate(_COUNT_NAMES)},
        involved_estimated=shared["involved_estimated"],
        sources=shared["sources"],
        unmeasured=shared["unmeasured"],
    )
    pseudo: PseudoCounts = {
        (actions[action[n]][1], objects[obj[n]][1]): value for n, value in nodes.pseudo.items()
    }
    type_counts = None
    if nodes.types:
        if len(nodes.types) != len(keys):
            raise RDFFormatError(f"{where}: involvement type counts are given for some pairs only")
        type_counts = np.zeros((len(actions), len(objects), 8), np.int64)
        positions = np.fromiter(nodes.types.keys(), np.int64, len(nodes.types))
        type_counts[action[positions], obj[positions]] = np.asarray(
            list(nodes.types.values()), np.int64
        )
    return counts, pseudo, type_counts


def _recorded_taxonomy(
    index: _TripleIndex,
    build: str,
    actions: list[tuple[str, str]],
    objects: list[tuple[str, str]],
) -> Taxonomy | None:
    """The taxonomy the KB was fitted with: the subclass links between its
    object classes and the labelled classes under the KB's base that are
    neither actions nor objects (taxonomy classes no episode observed)."""
    try:
        base: str | None = kb_base(build)
    except KBIntegrityError:
        base = None  # a file another writer named differently: its object classes only
    known = {iri for iri, _ in actions} | {iri for iri, _ in objects}
    names = dict(objects)
    if base:
        for iri in index.subjects(RDF.type, OWL.Class):
            if iri.startswith(base) and iri not in known and index.has(iri, RDFS.label):
                names[iri] = index.text(iri, RDFS.label)
    links: dict[str, list[str]] = {}
    for child, child_name in names.items():
        for parent in index.all(child, RDFS.subClassOf):
            if parent in names:
                links.setdefault(child_name, []).append(names[str(parent)])
    if not links:
        return None
    return Taxonomy({c: tuple(sorted(ps)) for c, ps in links.items()}, source=index.where)


def _recorded_unmeasured(index: _TripleIndex, build: str) -> tuple[str, ...]:
    """The criteria the build says were not measured, in criterion order."""
    names = {str(value) for value in index.all(build, SEMKG.unmeasuredCriterion)}
    unknown = names - {c.value for c in CRITERIA}
    if unknown:
        raise RDFFormatError(
            f"{index.where}: semkg:unmeasuredCriterion names no criterion: {sorted(unknown)!r}"
        )
    return tuple(c.value for c in CRITERIA if c.value in names)


def _recorded_prior(index: _TripleIndex, build: str) -> str:
    """The ``prior`` parameter a build records (``"hierarchical"`` or ``"A,B"``)."""
    if index.has(build, SEMKG.priorModel) and index.text(build, SEMKG.priorModel) == "hierarchical":
        return "hierarchical"
    return f"{index.number(build, SEMKG.priorAlpha)!r},{index.number(build, SEMKG.priorBeta)!r}"


def _restored_state(
    index: _TripleIndex,
    build: str,
    action_iris: Sequence[str],
    object_iris: Sequence[str],
    type_counts: NDArray[np.int64] | None,
    counts: CountTable | PairCounts,
) -> RestoredState:
    """The learned state beyond counts that the build records (older KBs without
    it get the values a fit from counts alone gives)."""
    hierarchical = None
    if index.has(build, SEMKG.priorIntercept):
        hierarchical = HierarchicalPrior(
            index.number(build, SEMKG.priorIntercept),
            np.array([index.number(a, SEMKG.priorEffect) for a in action_iris], np.float64),
            np.array([index.number(o, SEMKG.priorEffect) for o in object_iris], np.float64),
            index.number(build, SEMKG.priorConcentration),
        )
    temperatures = Temperatures()
    if index.has(build, SEMKG.temperatureNamesOpen):
        temperatures = Temperatures(
            names_open=index.number(build, SEMKG.temperatureNamesOpen),
            names_closed=index.number(build, SEMKG.temperatureNamesClosed),
            types_open=index.number(build, SEMKG.temperatureTypesOpen),
            types_closed=index.number(build, SEMKG.temperatureTypesClosed),
            source=index.text(build, SEMKG.temperatureSource),
        )
    action_episodes = (
        np.array([index.count(a, SEMKG.actionEpisodes) for a in action_iris], np.int64)
        if action_iris and all(index.has(a, SEMKG.actionEpisodes) for a in action_iris)
        else counts.episodes_per_action()
    )
    size_counts = None
    if action_iris and all(index.has(a, SEMKG.sizeCounts) for a in action_iris):
        by_action = [
            parse_size_counts(index.text(a, SEMKG.sizeCounts), f"{index.where}: {a}")
            for a in action_iris
        ]
        upto = max((max(d) for d in by_action if d), default=0)
        size_counts = np.zeros((len(action_iris), upto + 1), np.int64)
        for i, sizes in enumerate(by_action):
            for m, count in sizes.items():
                size_counts[i, m] = count
    concentration = (
        index.number(build, SEMKG.typeConcentration)
        if index.has(build, SEMKG.typeConcentration)
        else None
    )
    return RestoredState(
        hierarchical_prior=hierarchical,
        type_counts=type_counts if concentration is not None else None,
        type_concentration=concentration,
        temperatures=temperatures,
        action_episodes=action_episodes,
        size_counts=size_counts,
    )


def _recorded_totals(
    index: _TripleIndex, action_iris: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Per action, the recorded sums over every object of ``log(1 - p)`` and
    ``log(1 - mean)`` (``None`` unless every action records both)."""
    wanted = (SEMKG.totalLogNotInvolved, SEMKG.totalLogOneMinusMean)
    if not all(index.has(a, term) for a in action_iris for term in wanted):
        return None
    return (
        np.array([index.number(a, SEMKG.totalLogNotInvolved) for a in action_iris], np.float64),
        np.array([index.number(a, SEMKG.totalLogOneMinusMean) for a in action_iris], np.float64),
    )


def _uri_to_path(uri: str) -> str:
    parsed = urlparse(uri)
    return unquote(parsed.path) if parsed.scheme == "file" else uri


def read_kb(
    path: str | os.PathLike[str], *, format: str | None = None, trust: bool = False
) -> KnowledgeBase:
    """Read a KB written by :func:`write_kb` in any RDF serialisation.

    The file is parsed by Oxigraph (Turtle, N-Triples, JSON-LD, RDF/XML).
    Unless *trust* is true, the KB is then checked (:mod:`semkg.consistency`):
    every stored node and number must be what semkg writes for the counts
    and parameters the file records, so no reader of the file can get an
    answer the counts do not support. A file semkg wrote is compared with
    the writer's output for those counts byte for byte, none of its triples
    kept; any other file statement by statement.

    Parameters
    ----------
    trust
        Skip the consistency check (faster on large KBs one has written
        oneself). A trusted read of a sparse KB's N-Triples also takes the
        stored nodes from the node index :func:`write_kb` wrote beside the
        file (``NAME.nt.semkg-nodes.npz``), when it is the same file,
        untouched (same inode, size and modification time), or a copy with
        the same content digest; otherwise it parses them.

    Raises
    ------
    RDFFormatError
        For a missing file, a parse error, or a graph that is not a semkg KB.
    KBIntegrityError
        For a KB whose stored values do not follow from its counts (a
        subclass of :class:`RDFFormatError`).
    """
    return _read(path, format, trust=trust, recorded_totals=trust, node_index=trust)


def read_copy(
    copy: Path, original: Path, digest: str, *, format: str | None = None, trust: bool = False
) -> KnowledgeBase:
    """:func:`read_kb` of *copy*, a copy of *original* whose content digest
    is *digest* (computed while copying): a trusted read takes the nodes from
    the original's node index when it was written for those bytes, without
    hashing the copy again. Errors name the copy."""
    return _read(
        copy,
        format,
        trust=trust,
        recorded_totals=trust,
        node_index=trust,
        copy_of=(original, digest),
    )


def read_kb_to_check(path: str | os.PathLike[str], *, format: str | None = None) -> KnowledgeBase:
    """The KB a file's counts and parameters give, unchecked and with every
    derived number recomputed (none taken from the file), for a check to
    compare with the file (:func:`semkg.validate.consistency_violations`)."""
    return _read(path, format, trust=True, recorded_totals=False, node_index=False)


def _read(
    path: str | os.PathLike[str],
    format: str | None,
    *,
    trust: bool,
    recorded_totals: bool,
    node_index: bool,
    copy_of: _CopyOf | None = None,
) -> KnowledgeBase:
    file, fmt = rdf_file(path, format)
    if fmt not in OXIGRAPH_FORMATS:
        raise RDFFormatError(f"{file}: unknown RDF format {fmt!r}")
    built: KnowledgeBase | None = None
    if not trust:
        built, as_written = _read_as_written(file, fmt)
        if built is not None and as_written:
            return built
    quads: list[pyoxigraph.Quad] | None = None if trust else []
    index = None
    if trust and fmt == "nt":
        try:
            by_index = _index_node_index(file, copy_of) if node_index else None
            index = by_index or _index_blocks(file)
        except (SyntaxError, ValueError, OSError):
            index = None  # the general parser says where
    try:
        if index is None:
            index = _index_file(file, fmt, quads)
    except (SyntaxError, ValueError, OSError) as err:
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first_line(err)})") from err
    try:
        # A checked read that built the KB already only needs the file's statements now.
        kb = built if built is not None else _index_to_kb(index, trust=recorded_totals)
    except ParameterError as err:
        raise RDFFormatError(f"{file}: the recorded build parameters are refused ({err})") from err
    if quads is not None:
        build = _build(index)
        check_read(kb, quads, build=build, where=str(file)).raise_for_problems()
    return kb


def _read_as_written(file: Path, fmt: str) -> tuple[KnowledgeBase | None, bool]:
    """A checked read of a file holding exactly what semkg's writer emits for
    the KB its counts and parameters give, in bounded memory.

    The KB is built as a trusted read builds it (every derived number
    recomputed, none taken from the file), and the writer's output for it
    is compared with the file byte for byte as it is formatted; no triple
    of the file is kept. Such a file passes the statement-by-statement
    check by construction.

    Returns
    -------
    tuple
        The KB built (None when it could not be) and whether the file is
        what the writer emits for it. Otherwise the caller checks the file
        statement by statement, which names the problem.
    """
    kb: KnowledgeBase | None = None
    try:
        index = (_index_blocks(file) if fmt == "nt" else None) or _index_file(file, fmt, None)
        kb = _index_to_kb(index, trust=False)
        build = _build(index)
        base = kb_base(build)
        if check_counts(kb.pair_counts_ if kb.layout_ == "sparse" else kb.counts_):
            return kb, False
        # The check takes any semkg software IRI (a file of another version):
        # the file's own is written in the comparison.
        software = index.all(build, PROV.wasAssociatedWith)
        recorded = str(software[0]) if len(software) == 1 else None
        if recorded is None or not _SOFTWARE_FORM.fullmatch(recorded):
            recorded = None
        return kb, written_as(kb, file, fmt, base, recorded)
    except (SyntaxError, ValueError, OSError, SemkgError):
        return kb, False
