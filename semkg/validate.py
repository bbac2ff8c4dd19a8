"""Validation of knowledge bases: consistency and the SHACL shapes.

:func:`validate_file` runs every check semkg has on a KB file: that it is a
semkg KB at all, that its stored values follow from its own counts and
recorded parameters (:mod:`semkg.consistency`, what reading a KB checks
too), and the SHACL shapes of ``ontology/shapes.ttl``. Every KB semkg
writes passes; a hand-edited or foreign KB that does not gets one line per
problem naming the node, the property and the value.

Examples
--------
>>> import semkg
>>> from semkg.validate import validate_graph
>>> kb = semkg.KnowledgeBase().fit(semkg.thesis_episodes())
>>> validate_graph(semkg.kb_to_graph(kb)).conforms
True
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pyoxigraph
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import RDF, SH
from rdflib.term import Node

from semkg._extras import raise_missing

try:
    from pyshacl import validate as shacl_validate
except ImportError as err:
    raise_missing(err, "semkg.validate (SHACL shapes)", "shacl")

from semkg._rdfterms import OXIGRAPH_FORMATS, rdf_file
from semkg.consistency import check_read, report_lines
from semkg.errors import RDFFormatError, ValidationError, first_line
from semkg.namespace import SEMKG_IRI
from semkg.rdf import PREFIXES, guess_format
from semkg.rdf._reader import read_kb_to_check
from semkg.resources import ontology_file

__all__ = [
    "ValidationReport",
    "Violation",
    "consistency_violations",
    "shapes_graph",
    "validate_file",
    "validate_graph",
]


@dataclass(frozen=True)
class Violation:
    """One SHACL result: which node, which property, which value, and why."""

    focus_node: str
    path: str | None
    value: str | None
    message: str
    severity: str

    def to_dict(self) -> dict[str, str | None]:
        """A JSON-ready record."""
        return {
            "focus_node": self.focus_node,
            "path": self.path,
            "value": self.value,
            "message": self.message,
            "severity": self.severity,
        }

    def line(self) -> str:
        """The violation as one readable line."""
        where = self.focus_node + (f" {self.path}" if self.path else "")
        value = f" (value {self.value})" if self.value is not None else ""
        return f"{self.severity}: " + (f"{where}: " if where else "") + f"{self.message}{value}"


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of validating one graph or file."""

    source: str
    conforms: bool
    violations: tuple[Violation, ...]

    def lines(self, limit: int | None = None) -> list[str]:
        """One line per violation, prefixed by the source; with *limit*, at
        most that many, then one line saying how many more there are."""
        return report_lines(self.source, self.violations, limit, Violation.line)

    def raise_for_violations(self) -> None:
        """Raise :class:`ValidationError` unless the graph conforms."""
        if not self.conforms:
            first = self.violations[0].line() if self.violations else "does not conform"
            raise ValidationError(
                f"{self.source}: {len(self.violations)} violation(s); first: {first}"
            )


@lru_cache(maxsize=1)
def _shapes() -> Graph:
    graph = Graph(bind_namespaces="none")
    graph.parse(ontology_file("shapes.ttl"), format="turtle")
    return graph


def shapes_graph() -> Graph:
    """A copy of the shipped SHACL shapes graph."""
    copy = Graph(bind_namespaces="none")
    for triple in _shapes():
        copy.add(triple)
    return copy


_TYPE = pyoxigraph.NamedNode(str(RDF.type))
_BUILD = pyoxigraph.NamedNode(SEMKG_IRI + "KnowledgeBaseBuild")
_SHORT = {**PREFIXES, "kb": "https://w3id.org/semkg/kb/"}


def _short(node: Node | None) -> str | None:
    if node is None:
        return None
    if isinstance(node, URIRef):
        text = str(node)
        for prefix, namespace in _SHORT.items():
            if text.startswith(namespace) and len(text) > len(namespace):
                return f"{prefix}:{text[len(namespace) :]}"
        return f"<{text}>"
    if isinstance(node, Literal) and node.datatype is not None:
        return f'"{node}"^^{_short(node.datatype)}'
    return node.n3()


def validate_graph(graph: Graph, *, source: str = "graph") -> ValidationReport:
    """Validate an rdflib graph against the shipped shapes.

    Parameters
    ----------
    graph
        The KB graph (data graph). No inference is run: the shapes check
        what is written.
    source
        Name used in report lines (a file name).
    """
    violations = []
    # pySHACL cannot order NaN: such literals are reported here and left out.
    nan = [(s, p, o) for s, p, o in graph if isinstance(o, Literal) and _is_nan(o)]
    if nan:
        kept = Graph(bind_namespaces="none")
        for triple in graph:
            kept.add(triple)
        for s, p, o in nan:
            kept.remove((s, p, o))
            violations.append(
                Violation(_short(s) or "?", _short(p), _short(o), "a number is NaN", "Violation")
            )
        graph = kept
    try:
        conforms, results, _ = shacl_validate(
            graph, shacl_graph=_shapes(), inference="none", advanced=True, allow_warnings=True
        )
    except Exception as err:  # pySHACL fails in many ways on odd literals
        raise ValidationError(
            f"{source}: the SHACL shapes cannot be evaluated on this graph "
            f"({type(err).__name__}: {str(err)[:120]})"
        ) from err
    for result in results.subjects(RDF.type, SH.ValidationResult):
        message = results.value(result, SH.resultMessage)
        severity = results.value(result, SH.resultSeverity)
        violations.append(
            Violation(
                focus_node=_short(results.value(result, SH.focusNode)) or "?",
                path=_short(results.value(result, SH.resultPath)),
                value=_short(results.value(result, SH.value)),
                message=str(message) if message is not None else "constraint violated",
                severity=str(severity).rsplit("#", 1)[-1] if severity is not None else "Violation",
            )
        )
    violations.sort(key=lambda v: (v.focus_node, v.path or "", v.message))
    return ValidationReport(
        source=source, conforms=bool(conforms) and not nan, violations=tuple(violations)
    )


def _is_nan(literal: Literal) -> bool:
    value = literal.toPython()
    return isinstance(value, float) and math.isnan(value)


def consistency_violations(
    path: str | os.PathLike[str], *, format: str | None = None
) -> list[Violation]:
    """What reading the KB file would refuse, one :class:`Violation` each.

    A file that is not a semkg KB at all (no build record, an incomplete
    involvement node, a count that is no whole number) gives one violation;
    a KB whose stored values do not follow from its counts gives one per
    value (see :mod:`semkg.consistency`).

    Raises
    ------
    RDFFormatError
        For a missing file or one that does not parse.
    """
    file = Path(path)
    fmt = format or guess_format(file)
    try:
        kb = read_kb_to_check(file, format=fmt)
    except RDFFormatError as err:
        text = str(err)
        if "cannot parse as RDF" in text or text.endswith("no such file"):
            raise
        prefix = f"{file}: "
        message = text[len(prefix) :] if text.startswith(prefix) else text
        return [Violation("", None, None, message, "Violation")]
    quads = list(pyoxigraph.parse(path=str(file), format=OXIGRAPH_FORMATS[fmt]))
    builds = [
        q.subject.value if isinstance(q.subject, pyoxigraph.NamedNode) else str(q.subject)
        for q in quads
        if q.predicate == _TYPE and q.object == _BUILD
    ]
    report = check_read(kb, quads, build=builds[0], where=str(file))
    return [
        Violation(problem.where, problem.path, None, problem.message, "Violation")
        for problem in report.problems
    ]


def validate_file(
    path: str | os.PathLike[str], *, format: str | None = None, shapes: bool = True
) -> ValidationReport:
    """Parse an RDF file (any serialisation) and run every check on it.

    Parameters
    ----------
    shapes
        Also run the SHACL shapes (pySHACL; the slow part on large KBs).

    Raises
    ------
    RDFFormatError
        For a missing file or one that does not parse.
    """
    file, fmt = rdf_file(path, format)
    graph = Graph(bind_namespaces="none")
    try:
        graph.parse(file, format=fmt)
    except Exception as err:  # rdflib raises many unrelated types on bad input
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first_line(err)})") from err
    found = consistency_violations(file, format=fmt)
    if shapes:
        shacl = validate_graph(graph, source=str(file))
        found.extend(shacl.violations)
    return ValidationReport(source=str(file), conforms=not found, violations=tuple(found))
