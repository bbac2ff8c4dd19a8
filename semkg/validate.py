"""SHACL validation of knowledge bases against ``ontology/shapes.ttl``.

Every KB semkg writes conforms; a hand-edited or foreign KB that does not
gets a report naming each offending node, the property and the value.

Examples
--------
>>> import semkg
>>> from semkg.validate import validate_graph
>>> kb = semkg.KnowledgeBase().fit(semkg.thesis_episodes())
>>> validate_graph(semkg.kb_to_graph(kb)).conforms
True
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from pyshacl import validate as shacl_validate
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import RDF, SH
from rdflib.term import Node

from semkg.errors import RDFFormatError, ValidationError
from semkg.rdf import PREFIXES, guess_format
from semkg.resources import ontology_file

__all__ = ["ValidationReport", "Violation", "shapes_graph", "validate_file", "validate_graph"]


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
        return f"{self.severity}: {where}: {self.message}{value}"


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of validating one graph or file."""

    source: str
    conforms: bool
    violations: tuple[Violation, ...]

    def lines(self) -> list[str]:
        """One line per violation, prefixed by the source."""
        return [f"{self.source}: {v.line()}" for v in self.violations]

    def raise_for_violations(self) -> None:
        """Raise :class:`ValidationError` unless the graph conforms."""
        if not self.conforms:
            first = self.violations[0].line() if self.violations else "does not conform"
            raise ValidationError(
                f"{self.source}: {len(self.violations)} SHACL violation(s); first: {first}"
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
    conforms, results, _ = shacl_validate(
        graph, shacl_graph=_shapes(), inference="none", advanced=True, allow_warnings=True
    )
    violations = []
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
    return ValidationReport(source=source, conforms=bool(conforms), violations=tuple(violations))


def validate_file(path: str | os.PathLike[str], *, format: str | None = None) -> ValidationReport:
    """Parse an RDF file (any serialisation) and validate it.

    Raises
    ------
    RDFFormatError
        For a missing file or one that does not parse.
    """
    file = Path(path)
    if not file.is_file():
        raise RDFFormatError(f"{file}: no such file")
    graph = Graph(bind_namespaces="none")
    try:
        graph.parse(file, format=format or guess_format(file))
    except Exception as err:  # rdflib raises many unrelated types on bad input
        text = str(err).strip()
        first = text.splitlines()[0] if text else type(err).__name__
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first})") from err
    return validate_graph(graph, source=str(file))
