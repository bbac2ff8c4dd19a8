"""Writing a KB as RDF: N-Triples lines formatted one action at a time.

:func:`kb_ntriples` chains small generators (classes, taxonomy, build
record, size terms, involvement nodes), each given what it needs; no list
or graph of the whole KB is built, so :func:`write_kb` streams any size of
KB to disk (Turtle, JSON-LD and RDF/XML through Oxigraph's streaming
serialisers).

A dense KB gets a node for every pair; a sparse KB (``layout="sparse"``)
a node for each stored pair only (evidence or pseudo-counts), its build
record saying so (``semkg:pairStorage semkg:EvidencePairs``), and no
``(A, O)`` array is built for it: every other pair's values follow from
the prior the file records.
"""

from __future__ import annotations

import io
import itertools
import logging
import os
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any, NamedTuple, cast

import numpy as np
import pyoxigraph
from numpy.typing import NDArray
from rdflib import Graph, URIRef
from rdflib.namespace import OWL, PROV, RDF, RDFS

from semkg import __version__
from semkg._atomic import atomic_write
from semkg._digest import ChunkedDigest
from semkg._provenance import source_iri
from semkg._rdfterms import (
    OXIGRAPH_FORMATS,
    XSD,
    guess_format,
    nt_boolean,
    nt_count,
    nt_double,
    nt_iri,
    nt_string,
)
from semkg.episodes import CountTable
from semkg.errors import OutputError, ParameterError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.pairs import PairCounts
from semkg.rdf._blocks import NodeTable
from semkg.rdf._nodeindex import remove_node_index, write_node_index
from semkg.rdf._shape import (
    PREFIXES,
    ClassIris,
    build_time,
    check_base,
    class_iris,
    format_size_counts,
    format_type_counts,
)
from semkg.roles import Role, RoleHints, role_hints, stored_role_hints
from semkg.stats import Label
from semkg.taxonomy import Taxonomy

__all__ = ["kb_ntriples", "kb_to_graph", "new_graph", "ntriples_stream", "write_kb"]

logger = logging.getLogger(__name__)

#: The software every file this semkg writes records (``prov:wasAssociatedWith``).
SOFTWARE_IRI = f"https://w3id.org/semkg/software/{__version__}"

#: Real numbers to format (float64 in either layout; numpy stubs widen slices).
_Floats = NDArray[np.floating[Any]]


def _p(term: URIRef) -> str:
    """A term's N-Triples text; terms come as attributes of their namespaces,
    so a misspelt one fails where it is named."""
    return nt_iri(str(term))


_TYPE, _LABEL, _SUBCLASS = _p(RDF.type), _p(RDFS.label), _p(RDFS.subClassOf)
_ROLE_IRIS = {
    Role.INSTRUMENT.code: _p(SEMKG.Instrument),
    Role.PATIENT.code: _p(SEMKG.Patient),
    Role.INCIDENTAL.code: _p(SEMKG.Incidental),
    Role.DEVICE.code: _p(SEMKG.Device),
}
_LEVEL_IRIS = {
    Label.REQUIRED.code: _p(SEMKG.Required),
    Label.OPTIONAL.code: _p(SEMKG.Optional),
    Label.NOT_REQUIRED.code: _p(SEMKG.NotRequired),
}


def kb_ntriples(
    kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE, roles: RoleHints | None = None
) -> Iterator[str]:
    """Every triple of the KB's RDF form as an N-Triples line (no newline).

    The KB is checked and its class IRIs and role hints computed when this
    is called; the lines are then formatted as they are consumed, one
    action's involvement nodes at a time.

    Parameters
    ----------
    kb
        A fitted knowledge base.
    base
        Namespace of the KB's own IRIs (classes, involvement nodes).
    roles
        The KB's role hints (:func:`semkg.roles.role_hints`), when the
        caller has them already.

    Raises
    ------
    NotFittedError
        For a KB that is not fitted.
    ParameterError
        For a base that is not an absolute IRI ending in ``/`` or ``#``, or
        role hints of another KB.
    """
    parts = _line_parts(kb, base, roles)
    return itertools.chain(parts.head, parts.pairs)


class _LineParts(NamedTuple):
    """A KB's N-Triples in two parts: everything but the involvement nodes
    (classes, taxonomy, build record, size terms), then the nodes and their
    class axioms; and the class IRIs both use."""

    head: Iterator[str]
    pairs: Iterator[str]
    iris: ClassIris


def _line_parts(
    kb: KnowledgeBase, base: str, roles: RoleHints | None, software: str | None = None
) -> _LineParts:
    """:func:`kb_ntriples`'s lines, as the file's first part and its nodes
    (*software*: the IRI of the software to record, by default this semkg's)."""
    check_is_fitted(kb)
    check_base(base)
    if roles is not None and (roles.actions, roles.objects) != (kb.actions, kb.objects):
        raise ParameterError("the role hints given are those of another KB")
    iris = class_iris(kb, base)
    pair_lines: Iterator[str]
    if kb.layout_ == "sparse":
        codes, confidence = stored_role_hints(kb) if roles is None else _stored_hints(kb, roles)
        pair_lines = _sparse_pair_lines(kb, base, iris, codes, confidence)
    else:
        pair_lines = _pair_lines(kb, base, iris, role_hints(kb) if roles is None else roles)
    ended = build_time(kb) or datetime.now(timezone.utc).replace(microsecond=0).isoformat()
    head = itertools.chain(
        _class_lines(kb.actions, iris.actions, SEMKG.Action, _action_scores(kb)),
        _class_lines(kb.objects, iris.objects, SEMKG.Object, _object_scores(kb)),
        _taxonomy_lines(kb.taxonomy_, iris),
        _build_lines(kb, base, ended, software or SOFTWARE_IRI),
        _size_correction_lines(kb, base, iris.actions),
    )
    return _LineParts(head, pair_lines, iris)


def _stored_hints(
    kb: KnowledgeBase, roles: RoleHints
) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """A sparse KB's stored pairs' entries of role hints given for every pair."""
    pairs = kb.pair_counts_
    return roles.codes[pairs.action, pairs.object], roles.confidence[pairs.action, pairs.object]


def _held_counts(kb: KnowledgeBase) -> CountTable | PairCounts:
    """The counts a KB holds: the stored pairs' (sparse) or the dense table,
    for what both have (sources, unmeasured criteria, involved estimated)."""
    return kb.pair_counts_ if kb.layout_ == "sparse" else kb.counts_


def _class_lines(
    names: tuple[str, ...], iris: tuple[str, ...], kind: URIRef, extras: list[list[str]]
) -> Iterator[str]:
    """Action or object classes: label, position and the numbers SPARQL needs."""
    owl_class, sub, position = _p(OWL.Class), _p(kind), _p(SEMKG.position)
    for index, (name, iri) in enumerate(zip(names, iris, strict=True)):
        s = nt_iri(iri)
        yield f"{s} {_TYPE} {owl_class} ."
        yield f"{s} {_SUBCLASS} {sub} ."
        yield f"{s} {_LABEL} {nt_string(name, 'en')} ."
        yield f"{s} {position} {nt_count(index)} ."
        for predicate_object in extras[index]:
            yield f"{s} {predicate_object} ."


def _action_scores(kb: KnowledgeBase) -> list[list[str]]:
    """Per action, the predicate-object texts of what SPARQL needs to score it
    (log-sums, since SPARQL has no log) and the hierarchical prior's effect."""
    total, total_not, episodes, log_prior = (
        _p(SEMKG.totalLogOneMinusMean),
        _p(SEMKG.totalLogNotInvolved),
        _p(SEMKG.actionEpisodes),
        _p(SEMKG.logActionPrior),
    )
    scores = []
    # Sums over every object, computed by the fit (in a sparse KB a block of actions at a time).
    totals = kb.total_log_one_minus_mean_.tolist()
    totals_not = kb.total_log_not_involved_.tolist()
    for i, n in enumerate(kb.action_episodes_.tolist()):
        row = [
            f"{total} {nt_double(totals[i])}",
            f"{total_not} {nt_double(totals_not[i])}",
            f"{episodes} {nt_count(n)}",
        ]
        prior = float(kb.action_log_prior_[i])
        if np.isfinite(prior):
            row.append(f"{log_prior} {nt_double(prior)}")
        scores.append(row)
    if kb.size_model_ is not None and kb.size_counts_ is not None:
        sizes, beyond = _p(SEMKG.sizeCounts), _p(SEMKG.logSizeCorrectionOther)
        for row, counts, other in zip(
            scores, kb.size_counts_.tolist(), kb.size_model_.beyond.tolist(), strict=True
        ):
            row.append(f"{sizes} {nt_string(format_size_counts(counts))}")
            row.append(f"{beyond} {nt_double(other)}")
    hierarchical = kb.hierarchical_prior_
    if hierarchical is not None:
        _append_effects(scores, hierarchical.action_effects)
    return scores


def _object_scores(kb: KnowledgeBase) -> list[list[str]]:
    """Per object, the hierarchical prior's effect (nothing under a flat prior)."""
    scores: list[list[str]] = [[] for _ in kb.objects]
    hierarchical = kb.hierarchical_prior_
    if hierarchical is not None:
        _append_effects(scores, hierarchical.object_effects)
    return scores


def _append_effects(scores: list[list[str]], effects: NDArray[np.float64]) -> None:
    effect = _p(SEMKG.priorEffect)
    for row, value in zip(scores, effects.tolist(), strict=True):
        row.append(f"{effect} {nt_double(value)}")


def _taxonomy_lines(taxonomy: Taxonomy | None, iris: ClassIris) -> Iterator[str]:
    """The taxonomy's links as subclass axioms (queries can ask at either
    level); its classes no episode observed are declared, with their label,
    so that the whole taxonomy reads back."""
    if taxonomy is None:
        return
    owl_class = _p(OWL.Class)
    for name, iri in iris.unobserved.items():
        yield f"{nt_iri(iri)} {_TYPE} {owl_class} ."
        yield f"{nt_iri(iri)} {_LABEL} {nt_string(name, 'en')} ."
    for child, parent in taxonomy.links():
        yield f"{nt_iri(iris.by_name[child])} {_SUBCLASS} {nt_iri(iris.by_name[parent])} ."


def _build_lines(kb: KnowledgeBase, base: str, ended: str, software_iri: str) -> Iterator[str]:
    """The KB's provenance: the record, the build activity and its parameters."""
    record, build = nt_iri(base + "knowledgeBase"), nt_iri(base + "build")
    counts, thresholds = _held_counts(kb), kb.thresholds
    yield f"{record} {_TYPE} {_p(PROV.Entity)} ."
    yield f"{record} {_LABEL} {nt_string('semkg knowledge base', 'en')} ."
    yield f"{record} {_p(PROV.wasGeneratedBy)} {build} ."
    yield f"{build} {_TYPE} {_p(PROV.Activity)} ."
    yield f"{build} {_TYPE} {_p(SEMKG.KnowledgeBaseBuild)} ."
    yield f'{build} {_p(PROV.endedAtTime)} "{ended}"^^<{XSD}dateTime> .'
    software = nt_iri(software_iri)
    yield f"{build} {_p(PROV.wasAssociatedWith)} {software} ."
    yield f"{build} {_p(SEMKG.decisionRule)} {nt_string(kb.decision_rule.value)} ."
    yield f"{build} {_p(SEMKG.requiredThreshold)} {nt_double(thresholds.required)} ."
    yield f"{build} {_p(SEMKG.notRequiredThreshold)} {nt_double(thresholds.not_required)} ."
    yield f"{build} {_p(SEMKG.decisiveness)} {nt_double(thresholds.decisive)} ."
    yield f"{build} {_p(SEMKG.credibleLevel)} {nt_double(thresholds.credible)} ."
    yield from _prior_lines(kb, build)
    yield f"{build} {_p(SEMKG.actionPrior)} {nt_string(str(kb.action_prior))} ."
    yield f"{build} {_p(SEMKG.episodeCount)} {nt_count(kb.n_episodes_)} ."
    yield f"{build} {_p(SEMKG.involvedEstimated)} {nt_boolean(counts.involved_estimated)} ."
    for criterion in counts.unmeasured:
        yield f"{build} {_p(SEMKG.unmeasuredCriterion)} {nt_string(criterion)} ."
    if kb.layout_ == "sparse":
        # Dense files carry no such triple (and older files none at all).
        yield f"{build} {_p(SEMKG.pairStorage)} {_p(SEMKG.EvidencePairs)} ."
    # File names and content hashes, never paths (semkg._provenance).
    for source in counts.sources:
        yield f"{build} {_p(PROV.used)} {nt_iri(source_iri(source))} ."


def _prior_lines(kb: KnowledgeBase, build: str) -> Iterator[str]:
    """The build's prior and recognition parameters (see :mod:`semkg.hierarchy`,
    :mod:`semkg.recognition`)."""
    yield f"{build} {_p(SEMKG.priorModel)} {nt_string(kb.prior_name)} ."
    prior, hierarchical = kb.flat_prior, kb.hierarchical_prior_
    if prior is not None:
        yield f"{build} {_p(SEMKG.priorAlpha)} {nt_double(prior.alpha)} ."
        yield f"{build} {_p(SEMKG.priorBeta)} {nt_double(prior.beta)} ."
    elif hierarchical is not None:
        yield f"{build} {_p(SEMKG.priorIntercept)} {nt_double(hierarchical.intercept)} ."
        yield f"{build} {_p(SEMKG.priorConcentration)} {nt_double(hierarchical.concentration)} ."
    temperatures = kb.temperatures_
    for term, value in (
        (SEMKG.temperatureNamesOpen, temperatures.names_open),
        (SEMKG.temperatureNamesClosed, temperatures.names_closed),
        (SEMKG.temperatureTypesOpen, temperatures.types_open),
        (SEMKG.temperatureTypesClosed, temperatures.types_closed),
    ):
        yield f"{build} {_p(term)} {nt_double(value)} ."
    yield f"{build} {_p(SEMKG.temperatureSource)} {nt_string(temperatures.source)} ."
    if kb.type_model_ is not None:
        yield f"{build} {_p(SEMKG.typeConcentration)} {nt_double(kb.type_model_.concentration)} ."


def _size_correction_lines(
    kb: KnowledgeBase, base: str, action_iris: tuple[str, ...]
) -> Iterator[str]:
    """One node per action and observed number of involved objects, holding the
    closed world's size term (see :class:`semkg.recognition.SizeModel`), for SPARQL."""
    if kb.size_model_ is None or kb.size_counts_ is None:
        return
    kind, action, size, term = (
        _p(SEMKG.SizeCorrection),
        _p(SEMKG.forAction),
        _p(SEMKG.involvedObjects),
        _p(SEMKG.logSizeCorrection),
    )
    correction = kb.size_model_.correction.tolist()
    for i, action_iri in enumerate(action_iris):
        local = action_iri[len(base) :]
        for m, count in enumerate(kb.size_counts_[i].tolist()):
            if count:
                node = nt_iri(f"{base}SizeCorrection_{local}_{m}")
                yield f"{node} {_TYPE} {kind} ."
                yield f"{node} {action} {nt_iri(action_iri)} ."
                yield f"{node} {size} {nt_count(m)} ."
                yield f"{node} {term} {nt_double(correction[i][m])} ."


def _pair_doubles(kb: KnowledgeBase, i: int) -> list[tuple[str, _Floats]]:
    """The real numbers of action *i*'s involvement nodes, by predicate text."""
    mean, involved = kb.mean_[i], kb.involvement_probability_[i]
    masses = kb.masses_[i]
    return _doubles(
        kb.confidence_[i],
        kb.posterior_.alpha[i],
        kb.posterior_.beta[i],
        mean,
        involved,
        kb.lower_[i],
        kb.upper_[i],
        masses,
        kb.episodes_needed_[i],
    )


def _doubles(
    confidence: _Floats,
    alpha: _Floats,
    beta: _Floats,
    mean: _Floats,
    involved: _Floats,
    lower: _Floats,
    upper: _Floats,
    masses: _Floats,
    needed: _Floats,
) -> list[tuple[str, _Floats]]:
    """The real numbers of a row of involvement nodes, by predicate text."""
    return [
        (_p(SEMKG.confidence), confidence),
        (_p(SEMKG.alpha), alpha),
        (_p(SEMKG.beta), beta),
        (_p(SEMKG.posteriorMean), mean),
        # Logs of the predictive probabilities, so that SPARQL (which has no
        # log) can score actions for objects as a log-sum, as the core does.
        (_p(SEMKG.logMean), np.log(mean)),
        (_p(SEMKG.logOneMinusMean), np.log1p(-mean)),
        (_p(SEMKG.logInvolved), np.log(involved)),
        (_p(SEMKG.logNotInvolved), np.log1p(-involved)),
        (_p(SEMKG.credibleLower), lower),
        (_p(SEMKG.credibleUpper), upper),
        (_p(SEMKG.probabilityRequired), masses[:, 0]),
        (_p(SEMKG.probabilityOptional), masses[:, 1]),
        (_p(SEMKG.probabilityNotRequired), masses[:, 2]),
        (_p(SEMKG.episodesToDecide), needed),
    ]


def _pair_counts(kb: KnowledgeBase, i: int) -> list[tuple[str, NDArray[np.int64]]]:
    """The episode counts of action *i*'s involvement nodes, by predicate text."""
    counts = kb.counts_
    return _counts(
        counts.episodes[i], counts.involved[i], counts.in_hand[i], counts.moved[i],
        counts.state_changed[i],
    )  # fmt: skip


def _counts(
    episodes: NDArray[np.int64],
    involved: NDArray[np.int64],
    in_hand: NDArray[np.int64],
    moved: NDArray[np.int64],
    state_changed: NDArray[np.int64],
) -> list[tuple[str, NDArray[np.int64]]]:
    """The episode counts of a row of involvement nodes, by predicate text."""
    return [
        (_p(SEMKG.episodes), episodes),
        (_p(SEMKG.involvedEpisodes), involved),
        (_p(SEMKG.graspedEpisodes), in_hand),
        (_p(SEMKG.movedEpisodes), moved),
        (_p(SEMKG.stateChangedEpisodes), state_changed),
    ]


class _Row:
    """One action's involvement nodes, as Python lists ready to format
    (indexing lists is much cheaper than numpy scalars)."""

    __slots__ = (
        "counts", "doubles", "labels", "objects", "pseudo_alpha", "pseudo_beta", "role_codes",
        "role_confidence", "types", "undecided",
    )  # fmt: skip

    def __init__(
        self,
        objects: list[tuple[str, str]],
        doubles: list[tuple[str, _Floats]],
        counts: list[tuple[str, NDArray[np.int64]]],
        labels: NDArray[np.int8],
        undecided: NDArray[np.bool_],
        roles: tuple[NDArray[np.int8], _Floats],
        pseudo: tuple[_Floats, _Floats],
        types: NDArray[np.int64] | None,
    ) -> None:
        self.objects = objects
        self.doubles = [(p, [nt_double(x) for x in values.tolist()]) for p, values in doubles]
        self.counts = [(p, [nt_count(x) for x in values.tolist()]) for p, values in counts]
        self.labels: list[int] = labels.tolist()
        self.undecided: list[bool] = undecided.tolist()
        self.role_codes: list[int] = roles[0].tolist()
        self.role_confidence: list[float] = roles[1].tolist()
        self.pseudo_alpha: list[float] = pseudo[0].tolist()
        self.pseudo_beta: list[float] = pseudo[1].tolist()
        self.types = (
            [nt_string(format_type_counts(cell)) for cell in types.tolist()]
            if types is not None
            else None
        )


class _NodeWriter:
    """Formats rows of involvement nodes and the class axioms of their required
    pairs, numbering the axioms' blank nodes across rows."""

    def __init__(self, base: str) -> None:
        self.base = base
        self.restrictions = 0
        self.node_type, self.action_p, self.object_p, self.level = (
            _p(SEMKG.Involvement),
            _p(SEMKG.action),
            _p(SEMKG.object),
            _p(SEMKG.level),
        )
        self.undecided_p, self.types_p = _p(SEMKG.undecided), _p(SEMKG.involvementTypeCounts)
        self.relevant_p = _p(SEMKG.relevantFor)
        self.hint_p, self.hint_confidence_p = _p(SEMKG.roleHint), _p(SEMKG.roleConfidence)
        self.pseudo_alpha_p, self.pseudo_beta_p = _p(SEMKG.pseudoAlpha), _p(SEMKG.pseudoBeta)

    def nodes(self, action_iri: str, row: _Row) -> Iterator[str]:
        """The nodes of one action's row, each followed by its class axiom if required."""
        a, a_local = nt_iri(action_iri), action_iri[len(self.base) :]
        no_role, required = Role.NONE.code, Label.REQUIRED.code
        not_required = Label.NOT_REQUIRED.code
        labels, undecided, types = row.labels, row.undecided, row.types
        numbers = row.doubles + row.counts
        role_codes, role_confidence = row.role_codes, row.role_confidence
        pseudo_alpha, pseudo_beta = row.pseudo_alpha, row.pseudo_beta
        for j, (o, o_local) in enumerate(row.objects):
            node = nt_iri(f"{self.base}Involvement_{a_local}_{o_local}")
            yield f"{node} {_TYPE} {self.node_type} ."
            yield f"{node} {self.action_p} {a} ."
            yield f"{node} {self.object_p} {o} ."
            yield f"{node} {self.level} {_LEVEL_IRIS[labels[j]]} ."
            for predicate, column in numbers:
                yield f"{node} {predicate} {column[j]} ."
            yield f"{node} {self.undecided_p} {nt_boolean(undecided[j])} ."
            if labels[j] != not_required or undecided[j]:
                yield f"{node} {self.relevant_p} {a} ."
            if types is not None:
                yield f"{node} {self.types_p} {types[j]} ."
            if role_codes[j] != no_role:
                yield f"{node} {self.hint_p} {_ROLE_IRIS[role_codes[j]]} ."
                yield f"{node} {self.hint_confidence_p} {nt_double(role_confidence[j])} ."
            if pseudo_alpha[j] != 0 or pseudo_beta[j] != 0:
                yield f"{node} {self.pseudo_alpha_p} {nt_double(pseudo_alpha[j])} ."
                yield f"{node} {self.pseudo_beta_p} {nt_double(pseudo_beta[j])} ."
            if labels[j] == required:
                yield from self.axiom(a, o)

    def stored_nodes(self, action_iri: str, row: _Row) -> Iterator[str]:
        """As :meth:`nodes`, for a sparse KB's stored pairs: the same triples,
        those a reader needs first (type, action, object, counts, type counts,
        pseudo-counts), so that reading semkg's own N-Triples can take them as
        one block of lines and skip the derived numbers (see the reader)."""
        a, a_local = nt_iri(action_iri), action_iri[len(self.base) :]
        no_role, required = Role.NONE.code, Label.REQUIRED.code
        not_required = Label.NOT_REQUIRED.code
        labels, undecided, types = row.labels, row.undecided, row.types
        doubles, counts = row.doubles, row.counts
        role_codes, role_confidence = row.role_codes, row.role_confidence
        pseudo_alpha, pseudo_beta = row.pseudo_alpha, row.pseudo_beta
        for j, (o, o_local) in enumerate(row.objects):
            node = nt_iri(f"{self.base}Involvement_{a_local}_{o_local}")
            yield f"{node} {_TYPE} {self.node_type} ."
            yield f"{node} {self.action_p} {a} ."
            yield f"{node} {self.object_p} {o} ."
            for predicate, column in counts:
                yield f"{node} {predicate} {column[j]} ."
            if types is not None:
                yield f"{node} {self.types_p} {types[j]} ."
            if pseudo_alpha[j] != 0 or pseudo_beta[j] != 0:
                yield f"{node} {self.pseudo_alpha_p} {nt_double(pseudo_alpha[j])} ."
                yield f"{node} {self.pseudo_beta_p} {nt_double(pseudo_beta[j])} ."
            yield f"{node} {self.level} {_LEVEL_IRIS[labels[j]]} ."
            for predicate, column in doubles:
                yield f"{node} {predicate} {column[j]} ."
            yield f"{node} {self.undecided_p} {nt_boolean(undecided[j])} ."
            if labels[j] != not_required or undecided[j]:
                yield f"{node} {self.relevant_p} {a} ."
            if role_codes[j] != no_role:
                yield f"{node} {self.hint_p} {_ROLE_IRIS[role_codes[j]]} ."
                yield f"{node} {self.hint_confidence_p} {nt_double(role_confidence[j])} ."
            if labels[j] == required:
                yield from self.axiom(a, o)

    def axiom(self, a: str, o: str) -> Iterator[str]:
        """``a rdfs:subClassOf [owl:onProperty semkg:requiresObject; owl:someValuesFrom o]``."""
        self.restrictions += 1
        r = f"_:r{self.restrictions}"
        yield f"{a} {_SUBCLASS} {r} ."
        yield f"{r} {_TYPE} {_p(OWL.Restriction)} ."
        yield f"{r} {_p(OWL.onProperty)} {_p(SEMKG.requiresObject)} ."
        yield f"{r} {_p(OWL.someValuesFrom)} {o} ."


def _pair_lines(kb: KnowledgeBase, base: str, iris: ClassIris, roles: RoleHints) -> Iterator[str]:
    """One involvement node per pair, and the class axiom of each required pair,
    one action at a time."""
    writer = _NodeWriter(base)
    object_texts = [(nt_iri(o), o[len(base) :]) for o in iris.objects]
    for i, action_iri in enumerate(iris.actions):
        row = _Row(
            object_texts,
            _pair_doubles(kb, i),
            _pair_counts(kb, i),
            kb.labels_[i],
            kb.undecided_[i],
            (roles.codes[i], roles.confidence[i]),
            (kb.pseudo_alpha_[i], kb.pseudo_beta_[i]),
            kb.type_counts_[i] if kb.type_counts_ is not None else None,
        )
        yield from writer.nodes(action_iri, row)


def _sparse_pair_lines(
    kb: KnowledgeBase,
    base: str,
    iris: ClassIris,
    role_codes: NDArray[np.int8],
    role_confidence: NDArray[np.float64],
) -> Iterator[str]:
    """A sparse KB's stored pairs' involvement nodes, and the class axiom of
    every required pair, one action at a time; no ``(A, O)`` array is built.

    A pair without a node is required only when its prior alone makes it so
    (a flat or hierarchical prior confident enough); its axiom is written
    all the same, so that a reasoner sees what a dense file would say.
    """
    values, pairs = kb.pairs_, kb.pair_counts_
    assert values is not None
    writer = _NodeWriter(base)
    object_texts = [(nt_iri(o), o[len(base) :]) for o in iris.objects]
    types = _stored_type_counts(kb)
    for i, action_iri in enumerate(iris.actions):
        here = pairs.row(i)
        if here.start != here.stop:
            v = values.take(here)
            row = _Row(
                [object_texts[j] for j in pairs.object[here].tolist()],
                _doubles(
                    v.confidence,
                    v.alpha,
                    v.beta,
                    v.mean,
                    kb.stored_involvement_[here],
                    v.lower,
                    v.upper,
                    v.masses,
                    v.episodes_needed,
                ),  # fmt: skip
                _counts(v.episodes, v.involved, v.in_hand, v.moved, v.state_changed),
                v.labels,
                v.undecided,
                (role_codes[here], role_confidence[here]),
                (v.pseudo_alpha, v.pseudo_beta),
                types[here] if types is not None else None,
            )
            yield from writer.stored_nodes(action_iri, row)
        for j in np.sort(kb._unseen_required(i)).tolist():
            yield from writer.axiom(nt_iri(action_iri), object_texts[j][0])


def _stored_node_table(kb: KnowledgeBase, iris: ClassIris) -> NodeTable:
    """A sparse KB's stored nodes as the reader takes them from its N-Triples
    (:mod:`semkg.rdf._blocks`): the node index written beside the file."""
    pairs, values = kb.pair_counts_, kb.pairs_
    assert values is not None
    counts = np.stack(
        [pairs.episodes, pairs.in_hand, pairs.moved, pairs.state_changed, pairs.involved], axis=1
    )  # the order of semkg.rdf._blocks.COUNT_ORDER
    alpha, beta = values.pseudo_alpha, values.pseudo_beta
    with_pseudo = np.flatnonzero((alpha != 0) | (beta != 0))
    types = _stored_type_counts(kb)
    return NodeTable.of(
        [*iris.actions, *iris.objects],
        pairs.action,
        pairs.object + len(iris.actions),
        counts,
        dict(
            zip(
                with_pseudo.tolist(),
                zip(alpha[with_pseudo].tolist(), beta[with_pseudo].tolist(), strict=True),
                strict=True,
            )
        ),
        {} if types is None else dict(enumerate(types.tolist())),
    )


def _stored_type_counts(kb: KnowledgeBase) -> NDArray[np.int64] | None:
    """``(m, 8)`` involvement type counts of a sparse KB's stored pairs (None without)."""
    types = kb.type_counts_
    if types is None:
        return None
    if types.ndim == 2:  # held per stored pair already
        return np.asarray(types, np.int64)
    pairs = kb.pair_counts_
    return np.asarray(types[pairs.action, pairs.object], np.int64)


def new_graph(base: str = DEFAULT_KB_BASE) -> Graph:
    """An empty rdflib graph with only semkg's own prefixes bound."""
    graph = Graph(bind_namespaces="none")
    for prefix, namespace in {**PREFIXES, "kb": base}.items():
        graph.bind(prefix, namespace)
    return graph


def kb_to_graph(kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE) -> Graph:
    """The KB as an rdflib graph (see :mod:`semkg.rdf` for the shape).

    An in-memory graph of the whole KB, for rdflib users; :func:`write_kb`
    streams instead.
    """
    graph = new_graph(base)
    graph.parse(ntriples_stream(kb, base=base), format="nt")
    return graph


def ntriples_stream(kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE) -> io.BufferedReader:
    """The KB's N-Triples (:func:`kb_ntriples`) as a binary file, formatted
    as it is read: what Oxigraph's and rdflib's parsers take without the
    whole text in memory (``store.bulk_load(ntriples_stream(kb), ...)``)."""
    return _stream(kb_ntriples(kb, base=base))


def _stream(lines: Iterator[str]) -> io.BufferedReader:
    """*lines* as a buffered binary file for parsers."""
    return io.BufferedReader(_LineStream(lines), buffer_size=1 << 16)


class _LineStream(io.RawIOBase):
    """The writer's lines as a readable binary stream, read as it is consumed,
    so that a parser can take them without the whole text in memory."""

    def __init__(self, lines: Iterator[str]) -> None:
        super().__init__()
        self._lines = lines
        self._pending = b""
        self._offset = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        while self._offset >= len(self._pending):
            batch = "".join(line + "\n" for line in itertools.islice(self._lines, 1024))
            if not batch:
                return 0
            self._pending, self._offset = batch.encode("utf-8"), 0
        view = memoryview(buffer).cast("B")
        size = min(len(view), len(self._pending) - self._offset)
        view[:size] = self._pending[self._offset : self._offset + size]
        self._offset += size
        return size


def write_kb(
    kb: KnowledgeBase,
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    base: str = DEFAULT_KB_BASE,
    node_index: bool = True,
) -> Path:
    """Write the KB as RDF, atomically (temporary file, then rename).

    The lines are streamed to the file as they are formatted: N-Triples
    directly, the other serialisations through Oxigraph's streaming
    parser and serialiser (which keep every number's exact text). Memory
    stays that of one action's nodes, whatever the size of the KB.

    Parameters
    ----------
    format
        ``turtle`` (default for unknown suffixes), ``nt``, ``json-ld`` or
        ``xml``; by default guessed from the file suffix.
    node_index
        For a sparse KB written as N-Triples, also write its stored nodes
        as arrays beside the file (``NAME.nt.semkg-nodes.npz``), which a
        trusted read of the unchanged file takes instead of parsing them
        (see :func:`read_kb`). Every write first removes the node index
        an earlier write left beside *path*, which would describe another
        file.

    Raises
    ------
    ParameterError
        For an unknown format or a bad base (nothing is written).
    """
    target = Path(path)
    fmt = format or guess_format(target)
    if fmt not in OXIGRAPH_FORMATS:
        raise ParameterError(
            f"unknown RDF format {fmt!r}; expected one of {', '.join(OXIGRAPH_FORMATS)}"
        )
    digest = ChunkedDigest() if node_index and fmt == "nt" and kb.layout_ == "sparse" else None
    with atomic_write(target, binary=True) as handle:
        emitted = _emit(kb, handle, fmt, base, digest)
        handle.flush()
        # The file's identity as written (a rename keeps its inode and time).
        written = os.fstat(handle.fileno())
    remove_node_index(target)  # it describes the file this one replaced
    if digest is not None:
        _write_index(target, written, _stored_node_table(kb, emitted.iris), emitted, digest)
    return target


def _write_index(
    target: Path,
    written: os.stat_result,
    nodes: NodeTable,
    emitted: _Emitted,
    digest: ChunkedDigest,
) -> None:
    """Write the node index of *target*, unless another file took its place
    since; a failure to write it leaves the KB file without one (the KB is
    complete: the index only makes reading it faster)."""
    try:
        now = target.stat()
        if (now.st_ino, now.st_dev) != (written.st_ino, written.st_dev):
            return
        write_node_index(
            target, nodes, written, head_bytes=emitted.head_bytes, digest=digest.hexdigest()
        )
    except OutputError as err:
        logger.warning("%s; the KB is written, without its node index", err)
    except OSError as err:  # the file went away meanwhile
        logger.warning("%s: %s; the KB's node index is not written", target, err.strerror)


class _Emitted(NamedTuple):
    """What :func:`_emit` wrote: the class IRIs, and the bytes before the
    first involvement node (N-Triples only; 0 for other formats)."""

    iris: ClassIris
    head_bytes: int


def _emit(
    kb: KnowledgeBase,
    handle: IO[bytes],
    fmt: str,
    base: str,
    digest: ChunkedDigest | None,
    software: str | None = None,
) -> _Emitted:
    """Write the KB in format *fmt* to *handle*: N-Triples directly (hashed
    into *digest*), other formats through Oxigraph's streaming serialiser."""
    parts = _line_parts(kb, base, None, software)
    if fmt == "nt":
        head_bytes = _write_lines(handle, parts.head, digest)
        _write_lines(handle, parts.pairs, digest)
        return _Emitted(parts.iris, head_bytes)
    lines = itertools.chain(parts.head, parts.pairs)
    triples = pyoxigraph.parse(_stream(lines), format=pyoxigraph.RdfFormat.N_TRIPLES)
    pyoxigraph.serialize(
        triples, handle, format=OXIGRAPH_FORMATS[fmt], prefixes={**PREFIXES, "kb": base}
    )
    return _Emitted(parts.iris, 0)


class _Differs(Exception):
    """Raised by :class:`_ComparingSink` at the first byte that differs."""


class _ComparingSink:
    """A binary output that compares what is written to it with a file's
    bytes instead of storing it (at most one write's bytes in memory)."""

    def __init__(self, reading: IO[bytes]) -> None:
        self._reading = reading

    def write(self, data: bytes | bytearray | memoryview) -> int:
        size = len(data)
        if self._reading.read(size) != data:
            raise _Differs
        return size

    def flush(self) -> None:
        """Nothing is buffered."""


def written_as(
    kb: KnowledgeBase, path: Path, fmt: str, base: str, software: str | None = None
) -> bool:
    """True when the file at *path* holds exactly the bytes :func:`write_kb`
    writes for *kb* in format *fmt* under *base* (recording *software* as
    the software that wrote it), compared as they are formatted: no more
    than one action's lines are held."""
    with path.open("rb") as reading:
        try:
            _emit(kb, cast("IO[bytes]", _ComparingSink(reading)), fmt, base, None, software)
        except _Differs:
            return False
        return reading.read(1) == b""


def _write_lines(handle: IO[bytes], lines: Iterator[str], digest: ChunkedDigest | None) -> int:
    """Write *lines* (each ended by a newline) in batches; the bytes written."""
    written = 0
    for batch in iter(lambda: list(itertools.islice(lines, 4096)), []):
        data = "".join(line + "\n" for line in batch).encode("utf-8")
        handle.write(data)
        if digest is not None:
            digest.update(data)
        written += len(data)
    return written
