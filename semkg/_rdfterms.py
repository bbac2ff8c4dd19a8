"""RDF terms every semkg module shares: namespaces, XSD datatypes, formats, literals.

One copy of what the writer, the reader, the consistency check, the OWL
export and the SPARQL backends all need, without importing rdflib (slow to
import; the command line starts without it).

Examples
--------
>>> literal_value("27", XSD + "nonNegativeInteger")
27
>>> nt_double(0.5), nt_string('say "hi"', "en")
('"0.5"^^<http://www.w3.org/2001/XMLSchema#double>', '"say \\\\"hi\\\\""@en')
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pyoxigraph

from semkg.errors import RDFFormatError

__all__ = [
    "FLOAT_TYPES",
    "INTEGER_TYPES",
    "OWL",
    "OXIGRAPH_FORMATS",
    "PROV",
    "RDF",
    "RDFS",
    "RDF_FORMATS",
    "XSD",
    "LiteralValue",
    "guess_format",
    "literal_value",
    "nt_boolean",
    "nt_count",
    "nt_double",
    "nt_iri",
    "nt_string",
    "oxigraph_format",
    "rdf_file",
]

RDF = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
RDFS = "http://www.w3.org/2000/01/rdf-schema#"
OWL = "http://www.w3.org/2002/07/owl#"
XSD = "http://www.w3.org/2001/XMLSchema#"
PROV = "http://www.w3.org/ns/prov#"

#: XSD datatypes read as Python ``int``.
INTEGER_TYPES: frozenset[str] = frozenset(
    XSD + name
    for name in (
        "integer",
        "nonNegativeInteger",
        "positiveInteger",
        "nonPositiveInteger",
        "negativeInteger",
        "long",
        "int",
        "short",
        "byte",
        "unsignedLong",
        "unsignedInt",
        "unsignedShort",
        "unsignedByte",
    )
)
#: XSD datatypes read as Python ``float``.
FLOAT_TYPES: frozenset[str] = frozenset(XSD + name for name in ("double", "float", "decimal"))

LiteralValue = str | int | float | bool


def literal_value(lexical: str, datatype: str | None) -> LiteralValue:
    """The Python value of a literal: numbers and booleans converted, the
    rest (and malformed numbers) kept as their lexical form.

    Examples
    --------
    >>> literal_value("INF", XSD + "double"), literal_value("1", XSD + "boolean")
    (inf, True)
    >>> literal_value("twelve", XSD + "integer")
    'twelve'
    """
    if datatype is None:
        return lexical
    try:
        if datatype in INTEGER_TYPES:
            return int(lexical)
        if datatype in FLOAT_TYPES:
            # float() reads XSD's INF, -INF and NaN spellings as they are.
            return float(lexical)
    except ValueError:
        return lexical
    if datatype == XSD + "boolean":
        return lexical.strip() in ("true", "1")
    return lexical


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

#: Oxigraph's format for each rdflib format name semkg reads and writes.
OXIGRAPH_FORMATS: dict[str, pyoxigraph.RdfFormat] = {
    "turtle": pyoxigraph.RdfFormat.TURTLE,
    "nt": pyoxigraph.RdfFormat.N_TRIPLES,
    "json-ld": pyoxigraph.RdfFormat.JSON_LD,
    "xml": pyoxigraph.RdfFormat.RDF_XML,
}


def guess_format(path: str | os.PathLike[str]) -> str:
    """The rdflib format name for a file suffix (Turtle when unknown)."""
    return RDF_FORMATS.get(Path(path).suffix.lower(), "turtle")


def rdf_file(path: str | os.PathLike[str], format: str | None = None) -> tuple[Path, str]:
    """An RDF file to read and its rdflib format name (*format*, or guessed).

    Raises
    ------
    RDFFormatError
        When there is no such file.
    """
    file = Path(path)
    if not file.is_file():
        raise RDFFormatError(f"{file}: no such file")
    return file, format or guess_format(file)


def oxigraph_format(path: str | os.PathLike[str]) -> pyoxigraph.RdfFormat:
    """Oxigraph's format for a KB file, by suffix (Turtle when unknown)."""
    return OXIGRAPH_FORMATS[guess_format(path)]


# N-Triples text of terms, formatted directly: the writer's hot loop.
_DOUBLE = f"^^<{XSD}double>"
_NNI = f"^^<{XSD}nonNegativeInteger>"
_TRUE = f'"true"^^<{XSD}boolean>'
_FALSE = f'"false"^^<{XSD}boolean>'


def nt_iri(iri: str) -> str:
    """``<iri>``."""
    return f"<{iri}>"


def nt_double(value: float) -> str:
    """An ``xsd:double`` literal whose text reads back as exactly *value*.

    ``repr`` is the shortest such text (rdflib's own Turtle writer would
    round to 7 digits); infinities use XSD's ``INF`` and ``-INF``.
    """
    number = float(value)
    if math.isfinite(number):
        return f'"{number!r}"{_DOUBLE}'
    return f'"{"INF" if number > 0 else "-INF"}"{_DOUBLE}'


def nt_count(value: int) -> str:
    """An ``xsd:nonNegativeInteger`` literal."""
    return f'"{int(value)}"{_NNI}'


def nt_boolean(value: bool) -> str:
    """An ``xsd:boolean`` literal."""
    return _TRUE if value else _FALSE


def nt_string(text: str, lang: str | None = None) -> str:
    """A string literal, escaped for N-Triples, with an optional language tag."""
    escaped = (
        text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\r", "\\r")
    )
    return f'"{escaped}"' + (f"@{lang}" if lang else "")
