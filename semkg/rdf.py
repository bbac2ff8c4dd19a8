"""The knowledge base as RDF, in the KnowRob style of DESIGN.md, and back.

Shape (ABox over the TBox ``ontology/semkg.ttl``)::

    kb:CutTheApple rdfs:subClassOf semkg:Action ; rdfs:label "cut the apple"@en .
    kb:Knife rdfs:subClassOf semkg:Object ; rdfs:label "knife"@en .
    kb:Involvement_CutTheApple_Knife a semkg:Involvement ;
        semkg:action kb:CutTheApple ; semkg:object kb:Knife ;
        semkg:level semkg:Required ; semkg:confidence 0.96 ; semkg:alpha 31.0 ;
        semkg:logMean -0.03 ; semkg:logOneMinusMean -3.47 ; ...
    kb:CutTheApple semkg:totalLogOneMinusMean -7.8 .   # SPARQL has no log (queries/)
    kb:CutTheApple rdfs:subClassOf [ a owl:Restriction ;
        owl:onProperty semkg:requiresObject ; owl:someValuesFrom kb:Knife ] .
    kb:knowledgeBase a prov:Entity ; prov:wasGeneratedBy kb:build .
    kb:build a prov:Activity, semkg:KnowledgeBaseBuild ; semkg:decisionRule "bayes" ; ...

Reading a graph back re-fits a :class:`~semkg.kb.KnowledgeBase` from the
stored counts, settings and pseudo-counts, so the result equals the KB that
was written (:meth:`KnowledgeBase.equals`).
"""

from __future__ import annotations

import math
import os
import re
import weakref
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pyoxigraph
from numpy.typing import NDArray
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import OWL, PROV, RDF, RDFS, XSD

from semkg import __version__
from semkg._atomic import atomic_write
from semkg._provenance import source_iri
from semkg.episodes import CRITERIA, CountTable
from semkg.errors import ParameterError, RDFFormatError
from semkg.hierarchy import HierarchicalPrior
from semkg.involvement_types import TYPE_CODES
from semkg.kb import KnowledgeBase, RestoredState, check_is_fitted
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.recognition import Temperatures
from semkg.roles import ROLES, Role, role_hints
from semkg.stats import Label
from semkg.taxonomy import Taxonomy

__all__ = [
    "RDF_FORMATS",
    "IriMinter",
    "graph_to_kb",
    "guess_format",
    "kb_ntriples",
    "kb_to_graph",
    "new_graph",
    "oxigraph_format",
    "read_kb",
    "write_kb",
]

#: rdflib format names by file suffix.
RDF_FORMATS: dict[str, str] = {
    ".ttl": "turtle",
    ".nt": "nt",
    ".jsonld": "json-ld",
    ".json": "json-ld",
    ".rdf": "xml",
    ".owl": "xml",
    ".xml": "xml",
}


def guess_format(path: str | os.PathLike[str]) -> str:
    """The rdflib format name for a file suffix (Turtle when unknown)."""
    return RDF_FORMATS.get(Path(path).suffix.lower(), "turtle")


def _upper_camel(label: str) -> str:
    words = re.findall(r"[A-Za-z0-9]+", label)
    name = "".join(w[:1].upper() + w[1:] for w in words) or "Unnamed"
    return f"_{name}" if name[0].isdigit() else name


@dataclass
class IriMinter:
    """Class IRIs for labels, UpperCamel under the KB base, without clashes.

    A second name with the same UpperCamel form (``"Cut the apple"`` beside
    ``"cut the apple"``, or an object named like an action) gets a numeric
    suffix, so no two classes share an IRI.

    Examples
    --------
    >>> m = IriMinter("https://w3id.org/semkg/kb/")
    >>> str(m.mint("cut the apple")), str(m.mint("Cut the apple"))
    ('https://w3id.org/semkg/kb/CutTheApple', 'https://w3id.org/semkg/kb/CutTheApple2')
    """

    base: str

    def __post_init__(self) -> None:
        self._taken: set[str] = set()

    def mint(self, label: str) -> URIRef:
        """A new IRI for *label*, unused so far by this minter."""
        stem = _upper_camel(label)
        local, suffix = stem, 1
        while local in self._taken:
            suffix += 1
            local = f"{stem}{suffix}"
        self._taken.add(local)
        return URIRef(self.base + local)


def _check_base(base: str) -> str:
    if not re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:[^\s<>\"{}|\\^`]*[/#]$", base):
        raise ParameterError(
            f"KB base must be an absolute IRI ending in '/' or '#', found {base!r}"
        )
    return base


_XSD = str(XSD)
_DOUBLE = f"^^<{_XSD}double>"
_NNI = f"^^<{_XSD}nonNegativeInteger>"
_TRUE = f'"true"^^<{_XSD}boolean>'
_FALSE = f'"false"^^<{_XSD}boolean>'


def _double(value: float) -> str:
    # repr() is the shortest text that reads back as the same double, so
    # numbers survive every serialisation exactly (rdflib's own Turtle writer
    # would round them to 7 digits).
    number = float(value)
    if np.isfinite(number):
        return f'"{number!r}"{_DOUBLE}'
    return f'"{"INF" if number > 0 else "-INF"}"{_DOUBLE}'


def _count(value: int) -> str:
    return f'"{int(value)}"{_NNI}'


def _boolean(value: bool) -> str:
    return _TRUE if value else _FALSE


def _string(text: str, lang: str | None = None) -> str:
    escaped = (
        text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\r", "\\r")
    )
    return f'"{escaped}"' + (f"@{lang}" if lang else "")


def _iri(value: str) -> str:
    return f"<{value}>"


#: prov:endedAtTime of the KBs read from RDF, valid while a KB holds the counts
#: read with it: writing such a KB again (an export) keeps its build's time.
_BUILD_TIMES: weakref.WeakKeyDictionary[KnowledgeBase, tuple[CountTable, str]] = (
    weakref.WeakKeyDictionary()
)


def build_time(kb: KnowledgeBase) -> str | None:
    """When the build of a KB read from RDF ended (None for a KB fitted since)."""
    entry = _BUILD_TIMES.get(kb)
    return entry[1] if entry is not None and entry[0] is kb.counts_ else None


def kb_ntriples(kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE) -> Iterator[str]:
    """Every triple of the KB's RDF form as an N-Triples line (no newline).

    Strings are formatted directly rather than through rdflib terms: this is
    the one hot loop of writing large KBs (see ``benchmarks/``).

    Parameters
    ----------
    kb
        A fitted knowledge base.
    base
        Namespace of the KB's own IRIs (classes, involvement nodes).
    """
    check_is_fitted(kb)
    _check_base(base)
    minter = IriMinter(base)
    counts = kb.counts_
    t = {name: _iri(str(iri)) for name, iri in _TERMS.items()}
    action_iris = [minter.mint(a) for a in counts.actions]
    object_iris = [minter.mint(o) for o in counts.objects]
    # Logs of the predictive probabilities, so that SPARQL (which has no log)
    # can score actions for objects as a log-sum, exactly as the core does.
    log_mean = np.log(kb.mean_)
    log_one_minus_mean = np.log1p(-kb.mean_)
    action_scores, object_extras = _class_scores(kb, t, log_one_minus_mean)
    for kind, names, iris, extra in (
        (t["Action"], counts.actions, action_iris, action_scores),
        (t["Object"], counts.objects, object_iris, object_extras),
    ):
        for position, (name, iri) in enumerate(zip(names, iris, strict=False)):
            s = _iri(iri)
            yield f"{s} {t['type']} {t['Class']} ."
            yield f"{s} {t['subClassOf']} {kind} ."
            yield f"{s} {t['label']} {_string(name, 'en')} ."
            yield f"{s} {t['position']} {_count(position)} ."
            for predicate_object in extra[position]:
                yield f"{s} {predicate_object} ."

    # Taxonomy parents are object classes of their own; the links make the
    # children their subclasses (queries can ask at either level).
    if kb.taxonomy_ is not None:
        by_name = dict(zip(counts.objects, object_iris, strict=False))
        for child, parent in kb.taxonomy_.links():
            if child in by_name and parent in by_name:
                yield f"{_iri(by_name[child])} {t['subClassOf']} {_iri(by_name[parent])} ."

    thresholds = kb.thresholds
    record = _iri(base + "knowledgeBase")
    build = _iri(base + "build")
    ended = build_time(kb) or datetime.now(timezone.utc).replace(microsecond=0).isoformat()
    yield f"{record} {t['type']} {t['Entity']} ."
    yield f"{record} {t['label']} {_string('semkg knowledge base', 'en')} ."
    yield f"{record} {t['wasGeneratedBy']} {build} ."
    yield f"{build} {t['type']} {t['Activity']} ."
    yield f"{build} {t['type']} {t['KnowledgeBaseBuild']} ."
    yield f'{build} {t["endedAtTime"]} "{ended}"^^<{_XSD}dateTime> .'
    yield f"{build} {t['wasAssociatedWith']} <https://w3id.org/semkg/software/{__version__}> ."
    yield f"{build} {t['decisionRule']} {_string(kb.decision_rule.value)} ."
    yield f"{build} {t['requiredThreshold']} {_double(thresholds.required)} ."
    yield f"{build} {t['notRequiredThreshold']} {_double(thresholds.not_required)} ."
    yield f"{build} {t['decisiveness']} {_double(thresholds.decisive)} ."
    yield f"{build} {t['credibleLevel']} {_double(thresholds.credible)} ."
    yield from _prior_provenance(kb, build, t)
    yield f"{build} {t['actionPrior']} {_string(str(kb.action_prior))} ."
    yield f"{build} {t['episodeCount']} {_count(kb.n_episodes_)} ."
    yield f"{build} {t['involvedEstimated']} {_boolean(counts.involved_estimated)} ."
    for criterion in counts.unmeasured:
        yield f"{build} {t['unmeasuredCriterion']} {_string(criterion)} ."
    # File names and content hashes, never paths (semkg._provenance).
    for source in counts.sources:
        yield f"{build} {t['used']} {_iri(source_iri(source))} ."

    # Columns as Python lists: indexing them is much cheaper than numpy scalars.
    level_iris = [t["Required"], t["Optional"], t["NotRequired"]]
    numbers = {
        "confidence": kb.confidence_,
        "alpha": kb.posterior_.alpha,
        "beta": kb.posterior_.beta,
        "posteriorMean": kb.mean_,
        "logMean": log_mean,
        "logOneMinusMean": log_one_minus_mean,
        "logInvolved": np.log(kb.involvement_probability_),
        "logNotInvolved": np.log1p(-kb.involvement_probability_),
        "credibleLower": kb.lower_,
        "credibleUpper": kb.upper_,
        "probabilityRequired": kb.masses_[..., 0],
        "probabilityOptional": kb.masses_[..., 1],
        "probabilityNotRequired": kb.masses_[..., 2],
        "episodesToDecide": kb.episodes_needed_,
    }
    integers = {
        "episodes": counts.episodes,
        "involvedEpisodes": counts.involved,
        "graspedEpisodes": counts.in_hand,
        "movedEpisodes": counts.moved,
        "stateChangedEpisodes": counts.state_changed,
    }
    double_text = {k: [[_double(x) for x in row] for row in v.tolist()] for k, v in numbers.items()}
    count_text = {k: [[_count(x) for x in row] for row in v.tolist()] for k, v in integers.items()}
    labels = kb.labels_.tolist()
    undecided = kb.undecided_.tolist()
    hints = role_hints(kb)
    role_codes = hints.codes.tolist()
    role_confidence = [[_double(x) for x in row] for row in hints.confidence.tolist()]
    role_iris = [
        _iri(str(SEMKG[role.value.capitalize()])) for role in ROLES if role is not Role.NONE
    ]
    no_role = Role.NONE.code
    role_hint, role_hint_confidence = _iri(str(SEMKG.roleHint)), _iri(str(SEMKG.roleConfidence))
    pseudo = (kb.pseudo_alpha_ != 0) | (kb.pseudo_beta_ != 0)
    type_text = (
        [[_string(format_type_counts(cell)) for cell in row] for row in kb.type_counts_.tolist()]
        if kb.type_counts_ is not None
        else None
    )
    required = Label.REQUIRED.code
    yield from _size_corrections(kb, base, t)
    restriction_count = 0
    for i, action_iri in enumerate(action_iris):
        a = _iri(action_iri)
        a_local = action_iri[len(base) :]
        for j, object_iri in enumerate(object_iris):
            o = _iri(object_iri)
            node = _iri(f"{base}Involvement_{a_local}_{object_iri[len(base) :]}")
            yield f"{node} {t['type']} {t['Involvement']} ."
            yield f"{node} {t['action']} {a} ."
            yield f"{node} {t['object']} {o} ."
            yield f"{node} {t['level']} {level_iris[labels[i][j]]} ."
            for name, column in double_text.items():
                yield f"{node} {t[name]} {column[i][j]} ."
            for name, column in count_text.items():
                yield f"{node} {t[name]} {column[i][j]} ."
            yield f"{node} {t['undecided']} {_boolean(undecided[i][j])} ."
            if type_text is not None:
                yield f"{node} {t['involvementTypeCounts']} {type_text[i][j]} ."
            if role_codes[i][j] != no_role:
                yield f"{node} {role_hint} {role_iris[role_codes[i][j]]} ."
                yield f"{node} {role_hint_confidence} {role_confidence[i][j]} ."
            if pseudo[i, j]:
                yield f"{node} {t['pseudoAlpha']} {_double(kb.pseudo_alpha_[i, j])} ."
                yield f"{node} {t['pseudoBeta']} {_double(kb.pseudo_beta_[i, j])} ."
            if labels[i][j] == required:
                restriction_count += 1
                r = f"_:r{restriction_count}"
                yield f"{a} {t['subClassOf']} {r} ."
                yield f"{r} {t['type']} {t['Restriction']} ."
                yield f"{r} {t['onProperty']} {t['requiresObject']} ."
                yield f"{r} {t['someValuesFrom']} {o} ."


def format_type_counts(counts: Sequence[int]) -> str:
    """``"000=12 110=3"``: the non-zero episode counts of each involvement type.

    Examples
    --------
    >>> format_type_counts([5, 0, 0, 0, 0, 0, 2, 0])
    '000=5 110=2'
    """
    return " ".join(f"{TYPE_CODES[t]}={int(c)}" for t, c in enumerate(counts) if c)


def parse_type_counts(text: str, where: str) -> list[int]:
    """The eight counts of :func:`format_type_counts` text.

    Raises
    ------
    RDFFormatError
        For text that is not ``code=count`` items, naming *where*.
    """
    counts = [0] * 8
    for item in text.split():
        code, sep, number = item.partition("=")
        if not sep or code not in TYPE_CODES or not number.isascii() or not number.isdigit():
            raise RDFFormatError(
                f"{where}: involvement type counts {text!r} are not code=count items"
            )
        counts[TYPE_CODES.index(code)] = int(number)
    return counts


def format_size_counts(counts: Sequence[int]) -> str:
    """``"1=3 2=25"``: the episodes of an action by number of involved objects (non-zero only).

    Examples
    --------
    >>> format_size_counts([0, 3, 25])
    '1=3 2=25'
    """
    return " ".join(f"{m}={int(c)}" for m, c in enumerate(counts) if c)


def parse_size_counts(text: str, where: str) -> dict[int, int]:
    """``{involved objects: episodes}`` of :func:`format_size_counts` text.

    Raises
    ------
    RDFFormatError
        For text that is not ``size=count`` items of whole numbers.
    """
    counts: dict[int, int] = {}
    for item in text.split():
        size, sep, number = item.partition("=")
        if not (
            sep and size.isascii() and size.isdigit() and number.isascii() and number.isdigit()
        ):
            raise RDFFormatError(f"{where}: size counts {text!r} are not size=count items")
        if len(size) > 6:
            raise RDFFormatError(f"{where}: size counts {text!r} name an implausible size")
        counts[int(size)] = int(number)
    return counts


def _size_corrections(kb: KnowledgeBase, base: str, t: Mapping[str, str]) -> Iterator[str]:
    """One node per action and observed number of involved objects, holding the
    closed world's size term (see :class:`semkg.recognition.SizeModel`), for SPARQL."""
    if kb.size_model_ is None or kb.size_counts_ is None:
        return
    minter = IriMinter(base)
    correction = kb.size_model_.correction.tolist()
    for i, action in enumerate(kb.actions):
        action_iri = minter.mint(action)
        local = action_iri[len(base) :]
        for m, count in enumerate(kb.size_counts_[i].tolist()):
            if not count:
                continue
            node = _iri(f"{base}SizeCorrection_{local}_{m}")
            yield f"{node} {t['type']} {t['SizeCorrection']} ."
            yield f"{node} {t['forAction']} {_iri(action_iri)} ."
            yield f"{node} {t['involvedObjects']} {_count(m)} ."
            yield f"{node} {t['logSizeCorrection']} {_double(correction[i][m])} ."


def _class_scores(
    kb: KnowledgeBase, t: Mapping[str, str], log_one_minus_mean: NDArray[np.float64]
) -> tuple[list[list[str]], list[list[str]]]:
    """Per action and per object class, the predicate-object texts of its numbers:
    what a SPARQL query needs to score actions, and the hierarchical prior's effects."""
    log_not_involved = np.log1p(-kb.involvement_probability_)
    actions = [
        [
            f"{t['totalLogOneMinusMean']} {_double(total)}",
            f"{t['totalLogNotInvolved']} {_double(total_not)}",
            f"{t['actionEpisodes']} {_count(episodes)}",
        ]
        for total, total_not, episodes in zip(
            log_one_minus_mean.sum(axis=1).tolist(),
            log_not_involved.sum(axis=1).tolist(),
            kb.action_episodes_.tolist(),
            strict=False,
        )
    ]
    for scores, log_prior in zip(actions, kb.action_log_prior_.tolist(), strict=False):
        if math.isfinite(log_prior):
            scores.append(f"{t['logActionPrior']} {_double(log_prior)}")
    if kb.size_model_ is not None and kb.size_counts_ is not None:
        for scores, counts, beyond in zip(
            actions, kb.size_counts_.tolist(), kb.size_model_.beyond.tolist(), strict=False
        ):
            scores.append(f"{t['sizeCounts']} {_string(format_size_counts(counts))}")
            scores.append(f"{t['logSizeCorrectionOther']} {_double(beyond)}")
    objects: list[list[str]] = [[] for _ in kb.objects]
    hierarchical = kb.hierarchical_prior_
    if hierarchical is not None:
        for extra, effects in (
            (actions, hierarchical.action_effects),
            (objects, hierarchical.object_effects),
        ):
            for scores, effect in zip(extra, effects.tolist(), strict=False):
                scores.append(f"{t['priorEffect']} {_double(effect)}")
    return actions, objects


def _prior_provenance(kb: KnowledgeBase, build: str, t: Mapping[str, str]) -> Iterator[str]:
    """The build's prior and recognition parameters (see :mod:`semkg.hierarchy`,
    :mod:`semkg.recognition`)."""
    yield f"{build} {t['priorModel']} {_string(kb.prior_name)} ."
    prior = kb.flat_prior
    hierarchical = kb.hierarchical_prior_
    if prior is not None:
        yield f"{build} {t['priorAlpha']} {_double(prior.alpha)} ."
        yield f"{build} {t['priorBeta']} {_double(prior.beta)} ."
    elif hierarchical is not None:
        yield f"{build} {t['priorIntercept']} {_double(hierarchical.intercept)} ."
        yield f"{build} {t['priorConcentration']} {_double(hierarchical.concentration)} ."
    temperatures = kb.temperatures_
    for name, value in (
        ("temperatureNamesOpen", temperatures.names_open),
        ("temperatureNamesClosed", temperatures.names_closed),
        ("temperatureTypesOpen", temperatures.types_open),
        ("temperatureTypesClosed", temperatures.types_closed),
    ):
        yield f"{build} {t[name]} {_double(value)} ."
    yield f"{build} {t['temperatureSource']} {_string(temperatures.source)} ."
    if kb.type_model_ is not None:
        yield f"{build} {t['typeConcentration']} {_double(kb.type_model_.concentration)} ."


_TERMS: dict[str, URIRef] = {
    "type": RDF.type,
    "label": RDFS.label,
    "subClassOf": RDFS.subClassOf,
    "Class": OWL.Class,
    "Restriction": OWL.Restriction,
    "onProperty": OWL.onProperty,
    "someValuesFrom": OWL.someValuesFrom,
    "Entity": PROV.Entity,
    "Activity": PROV.Activity,
    "wasGeneratedBy": PROV.wasGeneratedBy,
    "wasAssociatedWith": PROV.wasAssociatedWith,
    "endedAtTime": PROV.endedAtTime,
    "used": PROV.used,
    **{
        name: SEMKG[name]
        for name in [
            "Action",
            "Object",
            "Involvement",
            "KnowledgeBaseBuild",
            "Required",
            "Optional",
            "NotRequired",
            "action",
            "object",
            "level",
            "position",
            "totalLogOneMinusMean",
            "totalLogNotInvolved",
            "actionEpisodes",
            "logActionPrior",
            "priorEffect",
            "logInvolved",
            "logNotInvolved",
            "involvementTypeCounts",
            "priorModel",
            "priorIntercept",
            "priorConcentration",
            "temperatureNamesOpen",
            "temperatureNamesClosed",
            "temperatureTypesOpen",
            "temperatureTypesClosed",
            "temperatureSource",
            "typeConcentration",
            "unmeasuredCriterion",
            "SizeCorrection",
            "forAction",
            "sizeCounts",
            "logSizeCorrectionOther",
            "involvedObjects",
            "logSizeCorrection",
            "requiresObject",
            "confidence",
            "alpha",
            "beta",
            "pseudoAlpha",
            "pseudoBeta",
            "posteriorMean",
            "logMean",
            "logOneMinusMean",
            "credibleLower",
            "credibleUpper",
            "probabilityRequired",
            "probabilityOptional",
            "probabilityNotRequired",
            "episodes",
            "involvedEpisodes",
            "graspedEpisodes",
            "movedEpisodes",
            "stateChangedEpisodes",
            "undecided",
            "episodesToDecide",
            "decisionRule",
            "requiredThreshold",
            "notRequiredThreshold",
            "decisiveness",
            "credibleLevel",
            "priorAlpha",
            "priorBeta",
            "actionPrior",
            "episodeCount",
            "involvedEstimated",
        ]
    },
}

#: Prefixes bound in every serialisation semkg writes.
PREFIXES: dict[str, str] = {
    "semkg": str(SEMKG),
    "rdf": str(RDF),
    "rdfs": str(RDFS),
    "owl": str(OWL),
    "xsd": str(XSD),
    "prov": str(PROV),
}


def new_graph(base: str = DEFAULT_KB_BASE) -> Graph:
    """An empty rdflib graph with only semkg's own prefixes bound."""
    graph = Graph(bind_namespaces="none")
    for prefix, namespace in {**PREFIXES, "kb": base}.items():
        graph.bind(prefix, namespace)
    return graph


def kb_to_graph(kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE) -> Graph:
    """The KB as an rdflib graph (see the module docstring for the shape)."""
    graph = new_graph(base)
    graph.parse(data="\n".join(kb_ntriples(kb, base=base)), format="nt")
    return graph


_OXIGRAPH_FORMATS = {
    "turtle": pyoxigraph.RdfFormat.TURTLE,
    "nt": pyoxigraph.RdfFormat.N_TRIPLES,
    "json-ld": pyoxigraph.RdfFormat.JSON_LD,
    "xml": pyoxigraph.RdfFormat.RDF_XML,
}


def oxigraph_format(path: str | os.PathLike[str]) -> pyoxigraph.RdfFormat:
    """Oxigraph's format for a KB file, by suffix (Turtle when unknown)."""
    return _OXIGRAPH_FORMATS[guess_format(path)]


def write_kb(
    kb: KnowledgeBase,
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    base: str = DEFAULT_KB_BASE,
) -> Path:
    """Write the KB as RDF, atomically (temporary file, then rename).

    N-Triples are streamed as they are formatted; the other serialisations
    go through Oxigraph, which keeps every number's exact text.

    Parameters
    ----------
    format
        ``turtle`` (default for unknown suffixes), ``nt``, ``json-ld`` or
        ``xml``; by default guessed from the file suffix.
    """
    target = Path(path)
    fmt = format or guess_format(target)
    if fmt not in _OXIGRAPH_FORMATS:
        raise ParameterError(
            f"unknown RDF format {fmt!r}; expected one of {', '.join(_OXIGRAPH_FORMATS)}"
        )
    lines = kb_ntriples(kb, base=base)
    if fmt == "nt":
        with atomic_write(target) as handle:
            for line in lines:
                handle.write(line + "\n")
        return target
    triples = pyoxigraph.parse("\n".join(lines), format=pyoxigraph.RdfFormat.N_TRIPLES)
    with atomic_write(target, binary=True) as handle:
        pyoxigraph.serialize(
            triples, handle, format=_OXIGRAPH_FORMATS[fmt], prefixes={**PREFIXES, "kb": base}
        )
    return target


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


_MAX_COUNT = 2**53


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


_INDEXED = {str(RDF.type), str(RDFS.subClassOf)}
#: The predicates a KB is rebuilt from; the derived numbers (means, masses,
#: intervals, ...) are recomputed, so their triples are not even converted.
_READ = _INDEXED | {
    str(term)
    for term in (
        RDFS.label,
        PROV.used,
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
    )
}
_NUMERIC = {
    str(XSD.double): float,
    str(XSD.float): float,
    str(XSD.decimal): float,
    str(XSD.integer): int,
    str(XSD.nonNegativeInteger): int,
    str(XSD.int): int,
    str(XSD.long): int,
}


def _literal_value(lexical: str, datatype: str) -> object:
    if datatype in _NUMERIC:
        try:
            if datatype.endswith(("double", "float")):
                text = lexical.strip()
                return float({"INF": "inf", "-INF": "-inf", "NaN": "nan"}.get(text, text))
            return _NUMERIC[datatype](lexical)
        except ValueError:
            return lexical
    if datatype == str(XSD.boolean):
        return lexical.strip() in ("true", "1")
    return lexical


def _index_graph(graph: Graph, where: str) -> _TripleIndex:
    index = _TripleIndex(where)
    for s, p, o in graph:
        if str(p) not in _READ:
            continue
        value: object
        if isinstance(o, Literal):
            value = _literal_value(str(o), str(o.datatype) if o.datatype else "")
        else:
            value = _Iri(o.n3() if not isinstance(o, URIRef) else str(o))
        index.add(str(s) if isinstance(s, URIRef) else s.n3(), str(p), value)
    return index


def _index_file(file: Path, fmt: str, keep: list[pyoxigraph.Quad] | None = None) -> _TripleIndex:
    index = _TripleIndex(str(file))
    for quad in pyoxigraph.parse(path=str(file), format=_OXIGRAPH_FORMATS[fmt]):
        if keep is not None:
            keep.append(quad)  # every triple, for the consistency check
        predicate = quad.predicate.value
        if predicate not in _READ:
            continue
        subject, obj = quad.subject, quad.object
        value: object
        if isinstance(obj, pyoxigraph.Literal):
            value = _literal_value(obj.value, obj.datatype.value)
        elif isinstance(obj, pyoxigraph.NamedNode):
            value = _Iri(obj.value)
        else:
            value = _Iri(str(obj))
        key = subject.value if isinstance(subject, pyoxigraph.NamedNode) else str(subject)
        index.add(key, predicate, value)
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
    kb = _index_to_kb(index)
    if not trust:
        from semkg.consistency import check_read  # imported late: it uses this module's writer

        text = graph.serialize(format="nt", encoding="utf-8")
        quads = list(pyoxigraph.parse(text, format=pyoxigraph.RdfFormat.N_TRIPLES))
        build = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)[0]
        check_read(kb, quads, build=build, where=where).raise_for_problems()
    return kb


def _index_to_kb(index: _TripleIndex) -> KnowledgeBase:
    where = index.where
    builds = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)
    if not builds:
        raise RDFFormatError(f"{where}: no semkg KB found (no semkg:KnowledgeBaseBuild record)")
    if len(builds) != 1:
        raise RDFFormatError(f"{where}: expected one semkg:KnowledgeBaseBuild, found {len(builds)}")
    build = builds[0]
    kb = KnowledgeBase(
        rule=index.text(build, SEMKG.decisionRule),
        prior=_recorded_prior(index, build),
        required=index.number(build, SEMKG.requiredThreshold),
        not_required=index.number(build, SEMKG.notRequiredThreshold),
        decisive=index.number(build, SEMKG.decisiveness),
        credible=index.number(build, SEMKG.credibleLevel),
        action_prior=index.text(build, SEMKG.actionPrior),
    )
    estimated = index.one(build, SEMKG.involvedEstimated) is True

    def ordered(kind: URIRef) -> list[tuple[str, str]]:
        classes = [c for c in index.subjects(RDFS.subClassOf, kind) if not c.startswith("_:")]
        classes.sort(key=lambda c: index.number(c, SEMKG.position))
        return [(c, index.text(c, RDFS.label)) for c in classes]

    actions = ordered(SEMKG.Action)
    objects = ordered(SEMKG.Object)
    a_index = {iri: i for i, (iri, _) in enumerate(actions)}
    o_index = {iri: j for j, (iri, _) in enumerate(objects)}
    shape = (len(actions), len(objects))
    predicates = (
        SEMKG.episodes,
        SEMKG.graspedEpisodes,
        SEMKG.movedEpisodes,
        SEMKG.stateChangedEpisodes,
        SEMKG.involvedEpisodes,
    )
    arrays = np.zeros((len(predicates),) + shape, np.int64)
    seen = np.zeros(shape, bool)
    pseudo = {}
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
        for row, predicate in enumerate(predicates):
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
    sources = tuple(_uri_to_path(str(u)) for u in index.all(build, PROV.used))
    counts = CountTable(
        actions=tuple(name for _, name in actions),
        objects=tuple(name for _, name in objects),
        episodes=arrays[0],
        in_hand=arrays[1],
        moved=arrays[2],
        state_changed=arrays[3],
        involved=arrays[4],
        involved_estimated=estimated,
        sources=sources,
        unmeasured=_recorded_unmeasured(index, build),
    )
    if pseudo:
        kb.pseudo_counts = pseudo
    if typed.any() and not typed.all():
        raise RDFFormatError(f"{where}: involvement type counts are given for some pairs only")
    restored = _restored_state(
        index,
        build,
        [iri for iri, _ in actions],
        [iri for iri, _ in objects],
        type_counts if typed.all() else None,
        counts,
    )
    kb._fit_restored(counts, restored)
    names = dict(objects)
    links: dict[str, list[str]] = {}
    for child in o_index:
        for parent in index.all(child, RDFS.subClassOf):
            if parent in o_index:
                links.setdefault(names[child], []).append(names[str(parent)])
    if links:
        kb.taxonomy_ = Taxonomy({c: tuple(sorted(ps)) for c, ps in links.items()}, source=where)
    ended = index.all(build, PROV.endedAtTime)
    if len(ended) == 1:
        _BUILD_TIMES[kb] = (kb.counts_, str(ended[0]))
    return kb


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
    counts: CountTable,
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
    answer the counts do not support.

    Parameters
    ----------
    trust
        Skip the consistency check (faster on large KBs one has written
        oneself).

    Raises
    ------
    RDFFormatError
        For a missing file, a parse error, or a graph that is not a semkg KB.
    KBIntegrityError
        For a KB whose stored values do not follow from its counts (a
        subclass of :class:`RDFFormatError`).
    """
    file = Path(path)
    if not file.is_file():
        raise RDFFormatError(f"{file}: no such file")
    fmt = format or guess_format(file)
    if fmt not in _OXIGRAPH_FORMATS:
        raise RDFFormatError(f"{file}: unknown RDF format {fmt!r}")
    quads: list[pyoxigraph.Quad] | None = None if trust else []
    try:
        index = _index_file(file, fmt, quads)
    except (SyntaxError, ValueError, OSError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first_line})") from err
    try:
        kb = _index_to_kb(index)
    except ParameterError as err:
        raise RDFFormatError(f"{file}: the recorded build parameters are refused ({err})") from err
    if quads is not None:
        from semkg.consistency import check_read  # imported late: it uses this module's writer

        build = index.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)[0]
        check_read(kb, quads, build=build, where=str(file)).raise_for_problems()
    return kb
