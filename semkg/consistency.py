"""Is a KB file what semkg would have written? The check behind reading a KB.

A KB file stores counts and recorded parameters *and* every number derived
from them (posteriors, masses, labels, log terms). Readers that recompute
(``query``, ``/objects``) and readers that return stored values
(``sparql``, ``/sparql``) only agree when the two sides are consistent, so
a KB is checked before it is believed:

1. the KB is re-derived from what the file states (counts, thresholds,
   prior, pseudo-counts, as :func:`semkg.rdf.read_kb` does);
2. the counts are checked: whole, non-negative and
   ``criterion <= involved <= episodes``, ``involved <= sum of criteria``;
3. semkg's own writer (:func:`semkg.rdf.kb_ntriples`) renders the
   re-derived KB, and every statement about the KB's resources must match
   the file: same nodes, same values (numbers to 1e-9 relative), nothing
   missing, nothing extra, no second node for a pair.

The statistics are not re-implemented here: whatever the writer emits is
what the file must hold. Only the build time, the software version and
the source records (``prov:used``) are compared by form, not by value.

Statements about other resources (an ontology header, the semkg TBox,
DUL) are not part of the KB and are not compared; a statement that uses
semkg's vocabulary or names a KB resource is.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TypeVar, cast

import numpy as np
import pyoxigraph

from semkg._rdfterms import FLOAT_TYPES as _FLOATS
from semkg._rdfterms import INTEGER_TYPES as _INTEGERS
from semkg._rdfterms import OWL as _OWL
from semkg._rdfterms import PROV as _PROV
from semkg._rdfterms import RDF as _RDF
from semkg._rdfterms import RDFS as _RDFS
from semkg._rdfterms import XSD as _XSD
from semkg.episodes import CountTable
from semkg.errors import KBIntegrityError
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.pairs import PairCounts

__all__ = [
    "ConsistencyReport",
    "Problem",
    "Term",
    "Triple",
    "check_counts",
    "check_kb",
    "check_read",
    "oxigraph_triples",
    "report_lines",
]

_Finding = TypeVar("_Finding")

#: One RDF term: ``("I", iri)``, ``("B", label)`` or
#: ``("L", lexical, datatype, language)``.
Term = tuple[str, ...]
#: ``(subject, predicate IRI, object)``; a blank subject is ``("B", label)``.
Triple = tuple[Term, str, Term]

#: Vocabulary namespaces: statements about their terms are TBox, not KB.
_VOCABULARIES = (SEMKG_IRI, _RDF, _RDFS, _OWL, _PROV, _XSD)
_SOFTWARE = "https://w3id.org/semkg/software/"
#: Build-record properties compared by form only (they describe the run).
_BY_FORM = {_PROV + "endedAtTime", _PROV + "wasAssociatedWith", _PROV + "used"}
_LIMIT = 20
_BASE = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:[^\s<>\"{}|\\^`]*[/#]$")
_REL = 1e-9


@dataclass(frozen=True)
class Problem:
    """One inconsistency: where (a node, or a pair), which property, and what."""

    where: str
    message: str
    path: str | None = None

    def __str__(self) -> str:
        return f"{self.where}{' ' + self.path if self.path else ''}: {self.message}"


def report_lines(
    source: str, findings: Sequence[_Finding], limit: int | None, text: Callable[[_Finding], str]
) -> list[str]:
    """One line per finding, its *text* prefixed by *source*; with *limit*, at
    most that many (only those are formatted), then one line saying how many
    more there are."""
    shown = findings if limit is None else findings[:limit]
    out = [f"{source}: {text(f)}" for f in shown]
    if limit is not None and len(findings) > limit:
        out.append(f"{source}: and {len(findings) - limit} more")
    return out


@dataclass(frozen=True)
class ConsistencyReport:
    """What the consistency check found in one KB.

    Attributes
    ----------
    source
        The file (or graph) name used in messages.
    problems
        One line per violation, without the source prefix.
    """

    source: str
    problems: tuple[Problem, ...]

    @property
    def consistent(self) -> bool:
        """True when nothing was found."""
        return not self.problems

    def lines(self, limit: int | None = _LIMIT) -> list[str]:
        """One line per problem, prefixed by the source; at most *limit*
        of them, then one line saying how many more there are."""
        return report_lines(self.source, self.problems, limit, str)

    def raise_for_problems(self) -> None:
        """Raise :class:`~semkg.errors.KBIntegrityError` naming the first
        problem and their number, unless the KB is consistent."""
        if self.problems:
            more = len(self.problems) - 1
            tail = f" (and {more} more problem(s); 'semkg validate' lists them)" if more else ""
            raise KBIntegrityError(
                f"{self.source}: not a consistent semkg KB: {self.problems[0]}{tail}"
            )


def oxigraph_triples(quads: Iterable[pyoxigraph.Quad | pyoxigraph.Triple]) -> Iterator[Triple]:
    """Oxigraph's parsed quads as plain :data:`Triple` tuples."""
    for quad in quads:
        yield (_term(quad.subject), quad.predicate.value, _term(quad.object))


def _term(node: object) -> Term:
    if isinstance(node, pyoxigraph.NamedNode):
        return ("I", node.value)
    if isinstance(node, pyoxigraph.BlankNode):
        return ("B", node.value)
    if isinstance(node, pyoxigraph.Literal):
        return ("L", node.value, node.datatype.value, node.language or "")
    return ("I", str(node))  # RDF-star triple terms: never equal to what semkg writes


def check_counts(counts: CountTable | PairCounts) -> list[Problem]:
    """Count problems of a re-derived KB, one line per pair at fault (a
    sparse KB's stored pairs: every other pair has no episodes).

    Examples
    --------
    >>> import numpy as np
    >>> one = np.array([[1]])
    >>> table = CountTable(("cut",), ("knife",), one * 3, one * 4, one, one, one * 4)
    >>> str(check_counts(table)[0])
    "action 'cut', object 'knife': graspedEpisodes 4 is above episodes 3"
    """
    problems: list[Problem] = []
    criteria = {
        "graspedEpisodes": counts.in_hand,
        "movedEpisodes": counts.moved,
        "stateChangedEpisodes": counts.state_changed,
    }
    stacked = np.stack(list(criteria.values()))
    bad = (
        (stacked > counts.episodes).any(axis=0)
        | (counts.involved > counts.episodes)
        | (counts.involved < stacked.max(axis=0))
        | (counts.involved > stacked.sum(axis=0))
    )
    places = np.argwhere(bad)
    if isinstance(counts, PairCounts):
        rows, cols = counts.action[places[:, 0]].tolist(), counts.object[places[:, 0]].tolist()
    else:
        rows, cols = places[:, 0].tolist(), places[:, 1].tolist()
    for place, i, j in zip(places.tolist(), rows, cols, strict=True):
        at = tuple(place)
        where = f"action {counts.actions[i]!r}, object {counts.objects[j]!r}"
        n, k = int(counts.episodes[at]), int(counts.involved[at])
        for name, values in criteria.items():
            if values[at] > n:
                value = int(values[at])
                problems.append(Problem(where, f"{name} {value} is above episodes {n}"))
        if k > n:
            problems.append(Problem(where, f"involvedEpisodes {k} is above episodes {n}"))
        column = [int(values[at]) for values in criteria.values()]
        largest, total = max(column), sum(column)
        if k < largest:
            problems.append(
                Problem(
                    where, f"involvedEpisodes {k} is below the largest criterion count {largest}"
                )
            )
        if k > total:
            problems.append(
                Problem(
                    where, f"involvedEpisodes {k} is above the sum of the criterion counts {total}"
                )
            )
    return problems


def check_kb(
    kb: KnowledgeBase,
    stored: Iterable[Triple],
    *,
    base: str,
    where: str,
    lines: list[str] | None = None,
) -> ConsistencyReport:
    """Compare a KB file's statements with what semkg writes for *kb*.

    Parameters
    ----------
    kb
        The KB re-derived from the file (:func:`semkg.rdf.read_kb` with
        ``trust=True``).
    stored
        Every triple of the file.
    base
        The KB's IRI namespace (read from its build record's IRI).
    where
        Name of the file, for messages.
    lines
        The writer's N-Triples lines for *kb* (the part to compare), when
        the caller has them already.
    """
    from semkg.rdf import kb_ntriples  # the writer; imported here to avoid a cycle

    problems = check_counts(kb.pair_counts_ if kb.layout_ == "sparse" else kb.counts_)
    text = "\n".join(kb_ntriples(kb, base=base) if lines is None else lines)
    expected = list(oxigraph_triples(pyoxigraph.parse(text, format=pyoxigraph.RdfFormat.N_TRIPLES)))
    names = _Names(base)
    problems.extend(_compare(_canonical(expected, base), _canonical(list(stored), base), names))
    return ConsistencyReport(source=where, problems=tuple(problems))


def kb_base(build: str) -> str:
    """The KB's IRI namespace, from its build record's IRI (``BASE + "build"``).

    Raises
    ------
    KBIntegrityError
        When the build record is not named that way.
    """
    base = build[: -len("build")] if build.endswith("build") else ""
    if not _BASE.match(base):
        raise KBIntegrityError(
            f"the build record {build} is not named BASE + 'build' with an absolute IRI "
            "BASE ending in '/' or '#'"
        )
    return base


def check_read(
    kb: KnowledgeBase,
    quads: Iterable[pyoxigraph.Quad | pyoxigraph.Triple],
    *,
    build: str,
    where: str,
) -> ConsistencyReport:
    """:func:`check_kb` on a file's parsed quads, the base taken from *build*.

    A file semkg wrote holds exactly the writer's N-Triples lines, so they
    are compared as text first; only when that fails (another writer's
    number forms, a TBox beside the KB, or a real problem) are the
    statements compared term by term.
    """
    try:
        base = kb_base(build)
    except KBIntegrityError as err:
        return ConsistencyReport(source=where, problems=(Problem(build, str(err)),))
    quads = list(quads)
    report = _check_quads(kb, quads, base=base, build=build, where=where)
    if report.problems and kb.layout_ == "sparse":
        report = _explain_sparse(report, quads, base)
    tbox = any(
        isinstance(q.subject, pyoxigraph.NamedNode) and q.subject.value.startswith(SEMKG_IRI)
        for q in quads
    )
    if report.problems and tbox:
        # An OWL export carries the TBox and axiom annotations semkg's KB
        # files do not: say so first, it explains the rest.
        hint = Problem(
            "the file",
            "holds the semkg TBox, so it is an OWL export rather than a KB file; read the KB "
            "it was exported from, or read it with --trust / trust=True",
        )
        return ConsistencyReport(source=where, problems=(hint, *report.problems))
    return report


_TOTALS = ("semkg:totalLogNotInvolved", "semkg:totalLogOneMinusMean")
_RELEVANT_FOR = SEMKG_IRI + "relevantFor"


def _explain_sparse(
    report: ConsistencyReport, quads: list[pyoxigraph.Quad | pyoxigraph.Triple], base: str
) -> ConsistencyReport:
    """Say first what breaks a file holding only the pairs with evidence
    (``semkg:pairStorage semkg:EvidencePairs``): a node with neither an
    episode nor pseudo-counts, and an action whose totals over every
    object do not follow from its nodes (a pair with evidence lost its node)."""
    involvement = SEMKG_IRI + "Involvement"
    episodes, pseudo = SEMKG_IRI + "episodes", (SEMKG_IRI + "pseudoAlpha", SEMKG_IRI + "pseudoBeta")
    nodes: set[str] = set()
    empty: set[str] = set()
    with_pseudo: set[str] = set()
    for quad in quads:
        subject, predicate, obj = quad.subject, quad.predicate.value, quad.object
        if not isinstance(subject, pyoxigraph.NamedNode):
            continue
        if predicate == _RDF + "type" and obj == pyoxigraph.NamedNode(involvement):
            nodes.add(subject.value)
        elif predicate == episodes and isinstance(obj, pyoxigraph.Literal) and obj.value == "0":
            empty.add(subject.value)
        elif predicate in pseudo:
            with_pseudo.add(subject.value)
    names = _Names(base)
    first = [
        Problem(
            names.iri(node),
            "a node without evidence (no episode, no pseudo-counts) in a KB file that holds "
            "only the pairs with evidence (semkg:pairStorage semkg:EvidencePairs)",
        )
        for node in sorted((empty & nodes) - with_pseudo)
    ]
    seen: set[str] = set()
    for problem in report.problems:
        if problem.path in _TOTALS and problem.where not in seen:
            seen.add(problem.where)
            first.append(
                Problem(
                    problem.where,
                    "the action's totals over every object do not follow from its involvement "
                    "nodes and the prior: is a node of a pair with evidence missing? (this file "
                    "holds only the pairs with evidence, semkg:EvidencePairs)",
                )
            )
    return ConsistencyReport(source=report.source, problems=(*first, *report.problems))


def _check_quads(
    kb: KnowledgeBase,
    quads: list[pyoxigraph.Quad | pyoxigraph.Triple],
    *,
    base: str,
    build: str,
    where: str,
) -> ConsistencyReport:
    from semkg.rdf import kb_ntriples  # the writer; imported here to avoid a cycle

    lines = list(kb_ntriples(kb, base=base))
    if not any(q.predicate.value == _RELEVANT_FOR for q in quads):
        # A file written before semkg stated semkg:relevantFor: the statement
        # only repeats semkg:action on the relevant nodes (an index for
        # queries, which answer such files too), so its absence as a whole is
        # no inconsistency; a file that states it must state it exactly.
        relevant = f"> <{_RELEVANT_FOR}> <"
        lines = [line for line in lines if relevant not in line]
    # Oxigraph writes the file's triples back as N-Triples in one native
    # call, and the two sorted line lists are compared; lines with blank
    # nodes and the build record's (few) lines are compared term by term.
    try:
        # A list mixing quads and triples serialises too; the stub wants one kind.
        mixed = cast("list[pyoxigraph.Quad]", quads)
        stored_text = pyoxigraph.serialize(mixed, format=pyoxigraph.RdfFormat.N_TRIPLES)
    except (ValueError, OSError):
        stored_text = None
    if stored_text is None:
        return check_kb(kb, oxigraph_triples(quads), base=base, where=where, lines=lines)
    stored_lines = stored_text.decode("utf-8").split("\n")
    build_prefix = f"<{build}> "

    def partition(texts: list[str]) -> tuple[list[str], list[str]]:
        plain: list[str] = []
        rest: list[str] = []
        for text in texts:
            if "_:" in text or text.startswith(build_prefix):
                rest.append(text)
            elif text:
                plain.append(text)
        plain.sort()
        return plain, rest

    expected_plain, expected_rest = partition(lines)
    stored_plain, stored_rest = partition(stored_lines)
    if expected_plain != stored_plain:
        return check_kb(kb, oxigraph_triples(quads), base=base, where=where, lines=lines)
    rest = pyoxigraph.parse("\n".join(stored_rest), format=pyoxigraph.RdfFormat.N_TRIPLES)
    return check_kb(kb, oxigraph_triples(rest), base=base, where=where, lines=expected_rest)


def _in_kb(term: Term, base: str) -> bool:
    return term[0] == "I" and term[1].startswith(base)


def _is_vocabulary(term: Term) -> bool:
    return term[0] == "I" and term[1].startswith(_VOCABULARIES)


def _canonical(triples: list[Triple], base: str) -> dict[tuple[Term, str], list[Term]]:
    """The triples that concern the KB, grouped by (subject, predicate).

    A blank node that a KB resource points to (the restriction of a class
    axiom) is replaced by the set of its own statements, so two files agree
    whatever their blank-node labels.
    """
    outgoing: dict[Term, list[tuple[str, Term]]] = {}
    for s, p, o in triples:
        if s[0] == "B":
            outgoing.setdefault(s, []).append((p, o))

    def blank(term: Term) -> Term:
        if term[0] != "B":
            return term
        # Nested blank nodes keep their labels: semkg writes none.
        body = sorted(f"{p}\x01{chr(0).join(o)}" for p, o in outgoing.get(term, []))
        return ("B*", *body)

    referenced: set[Term] = set()
    groups: dict[tuple[Term, str], list[Term]] = {}
    for s, p, o in triples:
        if s[0] == "B":
            continue
        concerns = _in_kb(s, base) or (
            not _is_vocabulary(s)
            and (
                p.startswith(SEMKG_IRI)
                or _in_kb(o, base)
                or (o[0] == "I" and o[1].startswith(SEMKG_IRI))
            )
        )
        if not concerns:
            continue
        if (
            _in_kb(s, base)
            and p == _RDFS + "subClassOf"
            and o[0] == "I"
            and not _in_kb(o, base)
            and not _is_vocabulary(o)
        ):
            continue  # an alignment to another ontology (e.g. SOMA in the OWL export)
        if o[0] == "B":
            referenced.add(o)
        groups.setdefault((s, p), []).append(blank(o))
    # Unreferenced blank nodes that speak about the KB are statements of their own.
    for node, body in outgoing.items():
        if node in referenced:
            continue
        if any(_in_kb(o, base) or p.startswith(SEMKG_IRI) for p, o in body):
            groups.setdefault((blank(node), "*"), []).append(("L", "blank node", "", ""))
    return groups


def _number(term: Term) -> float | None:
    if term[0] != "L":
        return None
    if term[2] in _FLOATS:
        text = term[1].strip()
        try:
            return float({"INF": "inf", "-INF": "-inf"}.get(text, text))
        except ValueError:
            return None
    if term[2] in _INTEGERS:
        try:
            return float(int(term[1]))
        except (ValueError, OverflowError):
            return None
    return None


def _same(a: Term, b: Term) -> bool:
    if a == b:
        return True
    if a[0] != "L" or b[0] != "L" or a[2] != b[2]:
        return False
    x, y = _number(a), _number(b)
    if x is None or y is None:
        if a[2] == _XSD + "boolean":
            return (a[1].strip() in ("true", "1")) == (b[1].strip() in ("true", "1"))
        return False
    if a[2] in _INTEGERS:
        return int(a[1]) == int(b[1])
    if math.isnan(x) or math.isnan(y):
        return False
    return x == y or math.isclose(x, y, rel_tol=_REL, abs_tol=1e-300)


class _Names:
    """Short names for messages: ``kb:Knife``, ``semkg:alpha``, ``"31.0"``."""

    def __init__(self, base: str) -> None:
        self.prefixes = [
            ("kb", base),
            ("semkg", SEMKG_IRI),
            ("rdf", _RDF),
            ("rdfs", _RDFS),
            ("owl", _OWL),
            ("prov", _PROV),
            ("xsd", _XSD),
        ]

    def iri(self, iri: str) -> str:
        for prefix, namespace in self.prefixes:
            if iri.startswith(namespace) and len(iri) > len(namespace):
                return f"{prefix}:{iri[len(namespace) :]}"
        return f"<{iri}>"

    def term(self, term: Term) -> str:
        if term[0] == "I":
            return self.iri(term[1])
        if term[0] == "B*":
            parts = []
            for entry in term[1:]:
                predicate, _, value = entry.partition("\x01")
                if predicate != _RDF + "type":
                    parts.append(f"{self.iri(predicate)} {self.term(tuple(value.split(chr(0))))}")
            return "[" + "; ".join(parts) + "]"
        if term[0] == "B":
            return f"_:{term[1]}"
        text = term[1] if len(term[1]) <= 60 else term[1][:57] + "..."
        if term[3]:
            return f'"{text}"@{term[3]}'
        if term[2] in _FLOATS | _INTEGERS or term[2] == _XSD + "boolean":
            return f'"{text}"'
        return f'"{text}"^^{self.iri(term[2])}'


def _compare(
    expected: dict[tuple[Term, str], list[Term]],
    stored: dict[tuple[Term, str], list[Term]],
    names: _Names,
) -> list[Problem]:
    problems: list[Problem] = []
    later: list[Problem] = []
    expected_subjects = Counter(s for s, _ in expected)
    stored_subjects = Counter(s for s, _ in stored)
    for subject in stored_subjects.keys() - expected_subjects.keys():
        problems.append(
            Problem(
                names.term(subject),
                f"unexpected node ({stored_subjects[subject]} propert(ies) that semkg "
                "does not write for this KB)",
            )
        )
    for subject in expected_subjects.keys() - stored_subjects.keys():
        problems.append(Problem(names.term(subject), "missing node"))
    keys = [k for k in dict.fromkeys([*expected, *stored]) if k[0] in expected_subjects]
    keys = [k for k in keys if k[0] in stored_subjects]
    # A property semkg writes that the file never uses at all: the file comes
    # from another semkg version (or was stripped); one line says so.
    stored_predicates = {p for _, p in stored}
    absent = {p for _, p in expected if p not in stored_predicates and p not in _BY_FORM}
    for predicate in sorted(absent):
        count = sum(1 for _, p in expected if p == predicate)
        problems.append(
            Problem(
                names.iri(predicate),
                f"semkg writes {count} value(s) of this property for this KB but the file "
                "has none (a KB from another semkg version? rebuild it, or read it with "
                "--trust / trust=True)",
            )
        )
    keys = [k for k in keys if k[1] not in absent]
    for key in keys:
        subject, predicate = key
        want, have = expected.get(key, []), stored.get(key, [])
        if len(want) == 1 and len(have) == 1 and want[0] == have[0]:
            continue  # the common case, without building a message
        where, path = names.term(subject), names.iri(predicate)
        if predicate in _BY_FORM:
            problems.extend(_by_form(where, path, predicate, have))
            continue
        if len(want) == 1 and len(have) == 1:
            if not _same(want[0], have[0]):
                problems.append(
                    Problem(
                        where,
                        f"stored {names.term(have[0])}, but the counts and recorded "
                        f"parameters give {names.term(want[0])}",
                        path,
                    )
                )
            continue
        missing = list(want)
        extra: list[Term] = []
        for value in have:
            match = next((m for m in missing if _same(m, value)), None)
            if match is None:
                extra.append(value)
            else:
                missing.remove(match)
        for value in missing:
            later.append(Problem(where, f"missing value {names.term(value)}", path))
        for value in extra:
            later.append(Problem(where, f"unexpected value {names.term(value)}", path))
    # Wrong values first: they say what was edited; a missing or extra
    # class axiom is usually their consequence.
    return problems + later


def _by_form(where: str, path: str, predicate: str, have: list[Term]) -> list[Problem]:
    if predicate == _PROV + "used":
        return [
            Problem(where, f"expected an IRI, found {v[1]!r}", path) for v in have if v[0] != "I"
        ]
    if len(have) != 1:
        return [Problem(where, f"expected one value, found {len(have)}", path)]
    value = have[0]
    if predicate == _PROV + "endedAtTime":
        if value[0] != "L" or value[2] != _XSD + "dateTime":
            return [Problem(where, f"expected an xsd:dateTime, found {value[1]!r}", path)]
        return []
    if value[0] != "I" or not value[1].startswith(_SOFTWARE):
        return [Problem(where, f"expected a semkg software IRI, found {value[1]!r}", path)]
    return []
