"""Named SPARQL query files: the header, the parameters, and their binding.

A query file starts with a header of comment lines::

    # summary: The objects of one action ...
    # param ?actionLabel: label -- the action's name, e.g. "cut the apple"
    # param ?closedWorld: boolean = false -- optional, with a default
    # returns: ?object ?objectLabel ?level

A parameter type is one of :data:`PARAMETER_TYPES`; a ``+`` after it
(``label+``) takes one or more values. Parameters are bound as ``VALUES``
rows of correctly escaped RDF terms, never formatted into the text: every
``VALUES ?name { ... }`` block of the file gets the given rows (so the file
keeps runnable example rows and chooses where the binding happens, e.g. inside
a sub-SELECT); a parameter without such a block gets one as the first element
of the outermost ``WHERE`` group. The same bound text runs on rdflib,
Oxigraph and any SPARQL 1.1 endpoint, so all give the same answers.

Examples
--------
>>> query = QueryFile.parse('''# summary: labels
... # param ?name: string
... # returns: ?s
... SELECT ?s WHERE { ?s <http://example.org/label> ?name }''')
>>> print(query.bind(name='say "}" # hi').splitlines()[-1])
SELECT ?s WHERE { VALUES ?name { "say \\"}\\" # hi" } ?s <http://example.org/label> ?name }
"""

from __future__ import annotations

import functools
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from semkg._rdfterms import XSD as _XSD
from semkg.errors import QueryError
from semkg.resources import queries_dir

__all__ = [
    "PARAMETER_TYPES",
    "Parameter",
    "QueryFile",
    "find_query",
    "format_term",
    "list_queries",
    "for_engine",
    "page",
    "without_sparse_parts",
    "without_unindexed_parts",
]


#: Parameter types of the header and the RDF term each value becomes.
PARAMETER_TYPES: dict[str, str] = {
    "label": 'a name as in rdfs:label, bound as an English literal ("knife"@en)',
    "string": "a plain xsd:string literal",
    "iri": "an absolute IRI",
    "integer": "an xsd:integer",
    "double": "an xsd:double",
    "boolean": "true or false",
}

ParamValue = str | int | float | bool
_IRI_FORBIDDEN = re.compile(r'[\x00-\x20<>"{}|^`\\]')


def _escape(text: str) -> str:
    return (
        text.replace("\\", "\\\\")
        .replace('"', '\\"')
        .replace("\n", "\\n")
        .replace("\r", "\\r")
        .replace("\t", "\\t")
    )


def format_term(kind: str, value: ParamValue, *, name: str = "value") -> str:
    """One parameter value as a SPARQL term, escaped.

    Raises
    ------
    QueryError
        When the value does not fit the type (the message names *name*).

    Examples
    --------
    >>> format_term("label", 'a "b"')
    '"a \\\\"b\\\\""@en'
    >>> format_term("double", "0.8")
    '"0.8"^^<http://www.w3.org/2001/XMLSchema#double>'
    """
    try:
        if kind == "label":
            return f'"{_escape(str(value))}"@en'
        if kind == "string":
            return f'"{_escape(str(value))}"'
        if kind == "iri":
            text = str(value)
            if not re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", text) or _IRI_FORBIDDEN.search(text):
                raise ValueError("not an absolute IRI")
            return f"<{text}>"
        if kind == "integer":
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError("not an integer")
            return f'"{int(value)}"^^<{_XSD}integer>'
        if kind == "double":
            if isinstance(value, bool):
                raise ValueError("not a number")
            number = float(value)
            lexical = repr(number) if math.isfinite(number) else ("INF" if number > 0 else "-INF")
            if math.isnan(number):
                lexical = "NaN"
            return f'"{lexical}"^^<{_XSD}double>'
        if kind == "boolean":
            if isinstance(value, bool):
                return "true" if value else "false"
            text = str(value).strip().lower()
            if text in ("true", "1", "yes"):
                return "true"
            if text in ("false", "0", "no"):
                return "false"
            raise ValueError("not a boolean")
    except ValueError as err:
        raise QueryError(f"parameter {name}: {value!r} is not a valid {kind} ({err})") from None
    raise QueryError(f"parameter {name}: unknown type {kind!r}")


@dataclass(frozen=True)
class Parameter:
    """One ``# param`` line of a query header."""

    name: str
    type: str
    many: bool = False
    default: str | None = None
    description: str = ""

    @property
    def required(self) -> bool:
        """True when the caller must give a value."""
        return self.default is None

    def header(self) -> str:
        """The parameter as its header line declares it."""
        text = f"?{self.name}: {self.type}{'+' if self.many else ''}"
        if self.default is not None:
            text += f" = {self.default}"
        return text + (f" -- {self.description}" if self.description else "")


_PARAM = re.compile(
    r"^\?(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*:\s*(?P<type>[a-z]+)(?P<many>\+)?"
    r"(?:\s*=\s*(?P<default>[^\s]+))?(?:\s*--\s*(?P<description>.*))?$"
)

# Tokens of the SPARQL text that may hold braces or '#' without meaning them.
_SKIP = re.compile(
    r'"""(?:[^"\\]|\\.|"(?!""))*"""'
    r"|'''(?:[^'\\]|\\.|'(?!''))*'''"
    r'|"(?:[^"\\\n\r]|\\.)*"'
    r"|'(?:[^'\\\n\r]|\\.)*'"
    r'|<[^<>"{}|^`\\\x00-\x20]*>'
    r"|#[^\n\r]*",
    re.DOTALL,
)


@functools.lru_cache(maxsize=64)
def _structure(text: str) -> tuple[tuple[int, str], ...]:
    """Offsets of braces and of the words VALUES / WHERE, outside strings,
    IRIs and comments, with ``?var`` tokens (kept for the last texts: a named
    query is bound from the same few texts again and again)."""
    tokens: list[tuple[int, str]] = []
    position = 0
    word = re.compile(r"[{}]|\b(?:VALUES|WHERE)\b|[?$][A-Za-z_][A-Za-z0-9_]*", re.IGNORECASE)
    while position < len(text):
        skip = _SKIP.search(text, position)
        end = skip.start() if skip else len(text)
        for match in word.finditer(text, position, end):
            tokens.append((match.start(), match.group(0)))
        if not skip:
            break
        position = skip.end()
    return tuple(tokens)


@dataclass(frozen=True)
class QueryFile:
    """A parsed query file: header fields and the SPARQL text."""

    name: str
    text: str
    summary: str
    parameters: tuple[Parameter, ...]
    returns: tuple[str, ...]
    path: Path | None = None

    @classmethod
    def parse(cls, text: str, *, name: str = "query", path: Path | None = None) -> QueryFile:
        """Parse the header of a query text.

        Files without a header are accepted as queries without parameters.

        Raises
        ------
        QueryError
            For a malformed ``# param`` line or an unknown type, naming the
            line.
        """
        summary = ""
        returns: tuple[str, ...] = ()
        parameters: list[Parameter] = []
        where = str(path) if path else name
        for number, line in enumerate(text.splitlines(), start=1):
            stripped = line.strip()
            if not stripped:
                continue
            if not stripped.startswith("#"):
                break
            body = stripped.lstrip("#").strip()
            key, _, value = body.partition(":")
            key = key.strip().lower()
            if key == "summary":
                summary = value.strip()
            elif key == "returns":
                returns = tuple(v.lstrip("?") for v in value.split())
            elif key.startswith("param"):
                match = _PARAM.match(body[len("param") :].strip())
                if not match or match["type"] not in PARAMETER_TYPES:
                    raise QueryError(
                        f"{where}, line {number}: bad parameter line {stripped!r}; expected "
                        f"'# param ?name: TYPE[+] [= default] [-- description]' with TYPE one of "
                        f"{', '.join(PARAMETER_TYPES)}"
                    )
                parameters.append(
                    Parameter(
                        name=match["name"],
                        type=match["type"],
                        many=bool(match["many"]),
                        default=match["default"],
                        description=(match["description"] or "").strip(),
                    )
                )
        names = [p.name for p in parameters]
        if len(set(names)) != len(names):
            raise QueryError(f"{where}: a parameter is declared twice")
        return cls(name, text, summary, tuple(parameters), returns, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> QueryFile:
        """Read and parse a ``.rq`` file."""
        file = Path(path)
        try:
            text = file.read_text(encoding="utf-8")
        except OSError as err:
            raise QueryError(f"{file}: cannot read query file ({err.strerror})") from err
        except UnicodeDecodeError as err:
            line = file.read_bytes().count(b"\n", 0, err.start) + 1
            raise QueryError(
                f"{file}:{line}: not UTF-8 text (byte {err.object[err.start]:#04x}); "
                "save the query as UTF-8"
            ) from None
        return cls.parse(text, name=file.stem, path=file)

    def parameter(self, name: str) -> Parameter:
        """The declared parameter *name*."""
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        known = ", ".join(p.name for p in self.parameters) or "none"
        raise QueryError(f"query {self.name}: unknown parameter {name!r} (parameters: {known})")

    def terms(
        self, values: Mapping[str, ParamValue | Sequence[ParamValue]]
    ) -> dict[str, list[str]]:
        """The escaped terms of every parameter, defaults filled in.

        Raises
        ------
        QueryError
            For unknown or missing parameters, several values for a
            single-valued one, or a value that does not fit its type.
        """
        given = {name.lstrip("?"): value for name, value in values.items()}
        for name in given:
            self.parameter(name)
        bound: dict[str, list[str]] = {}
        for p in self.parameters:
            if p.name in given:
                value = given[p.name]
                items: list[ParamValue] = (
                    list(value) if isinstance(value, (list, tuple)) else [value]  # type: ignore[list-item]
                )
            elif p.default is not None:
                items = [p.default]
            else:
                raise QueryError(f"query {self.name}: missing parameter {p.name!r} ({p.header()})")
            if not items:
                raise QueryError(f"query {self.name}: parameter {p.name!r} needs a value")
            if len(items) > 1 and not p.many:
                raise QueryError(
                    f"query {self.name}: parameter {p.name!r} takes one value, got {len(items)}"
                )
            terms = [format_term(p.type, item, name=p.name) for item in items]
            bound[p.name] = list(dict.fromkeys(terms))
        return bound

    def bind(self, **values: ParamValue | Sequence[ParamValue]) -> str:
        """The query text with every parameter bound as ``VALUES`` rows.

        A part between ``# if ?name begin`` and ``# if ?name end`` of a
        boolean parameter bound ``false`` is left out: such a part holds
        ``FILTER (?name)`` and finds nothing then, so the rows are those
        of the whole text, without the engine planning the part (rdflib
        would read every pattern of it before the filter).
        """
        bound = self.terms(values)
        text = self.text
        for p in self.parameters:
            if p.type == "boolean" and bound.get(p.name) == ["false"]:
                text = _without_switched_part(text, p.name)
        return _bind_values(text, bound, self.name)

    @functools.cached_property
    def has_sparse_parts(self) -> bool:
        """True when the file marks parts that only a sparse KB file needs."""
        return _SPARSE_PART.search(self.text) is not None

    @functools.cached_property
    def has_engine_parts(self) -> bool:
        """True when the file marks parts for Oxigraph or for other engines
        (see :func:`for_engine`)."""
        return _ENGINE_PART.search(self.text) is not None

    @functools.cached_property
    def has_unindexed_parts(self) -> bool:
        """True when the file marks parts that only a KB file without
        ``semkg:relevantFor`` (written before semkg wrote it) needs."""
        return _UNINDEXED_PART.search(self.text) is not None

    def page(self, text: str, *, limit: int | None = None, offset: int = 0) -> str:
        """*text* (this query, bound) answering one page; see :func:`page`."""
        return page(text, limit=limit, offset=offset, name=self.name)


#: A part of a query file only a sparse KB file needs: the lines from
#: ``# sparse begin`` to ``# sparse end``, both comments (so the whole file
#: is one valid query that answers dense and sparse files alike).
_SPARSE_PART = re.compile(
    r"^[ \t]*# sparse begin\b[^\n]*\n.*?^[ \t]*# sparse end\b[^\n]*(?:\n|$)",
    re.MULTILINE | re.DOTALL,
)


@functools.lru_cache(maxsize=64)
def _without_switched_part(text: str, name: str) -> str:
    """*text* without its lines from ``# if ?name begin`` to ``# if ?name end``."""
    begin, end = (rf"^[ \t]*# if \?{re.escape(name)} {word}\b[^\n]*" for word in ("begin", "end"))
    return re.sub(rf"{begin}\n.*?{end}(?:\n|$)", "", text, flags=re.MULTILINE | re.DOTALL)


#: A part only a KB file without ``semkg:relevantFor`` needs: from
#: ``# unindexed begin`` to ``# unindexed end``.
_UNINDEXED_PART = re.compile(
    r"^[ \t]*# unindexed begin\b[^\n]*\n.*?^[ \t]*# unindexed end\b[^\n]*(?:\n|$)",
    re.MULTILINE | re.DOTALL,
)


def without_unindexed_parts(text: str) -> str:
    """*text* without its ``# unindexed begin`` ... ``# unindexed end`` parts.

    Such a part answers a KB file written before semkg stated
    ``semkg:relevantFor`` on the relevant involvement nodes, by reading every
    node of the action; on any other file it finds nothing (it starts from a
    ``FILTER NOT EXISTS`` on that property), so leaving it out gives the same
    rows and spares the engine the part.
    """
    return _UNINDEXED_PART.sub("", text)


#: A part of a query file for one kind of engine: ``# oxigraph begin`` ...
#: ``# oxigraph end``, or ``# not oxigraph begin`` ... ``# not oxigraph end``.
_ENGINE_PART = re.compile(
    r"^[ \t]*# ((?:not )?)oxigraph begin\b[^\n]*\n.*?^[ \t]*# \1oxigraph end\b[^\n]*(?:\n|$)",
    re.MULTILINE | re.DOTALL,
)


def for_engine(text: str, *, oxigraph: bool) -> str:
    """*text* with only the engine parts for Oxigraph (*oxigraph*) or for
    any other engine.

    The two parts of a pair read the same values two ways, and the whole
    file (both kept) gives the same rows: Oxigraph answers faster from one
    scan of a property joined on its subject than from a lookup per subject
    (its in-memory store walks all of a subject's triples for a lookup),
    while rdflib joins two sub-``SELECT``s pair by pair and answers faster
    by lookups.

    Examples
    --------
    >>> text = ("SELECT * WHERE {\\n  # oxigraph begin\\n  { SELECT ?s ?o WHERE { ?s ?p ?o } }\\n"
    ...         "  # oxigraph end\\n  # not oxigraph begin\\n  ?s ?p ?o .\\n"
    ...         "  # not oxigraph end\\n}")
    >>> print(for_engine(text, oxigraph=False))
    SELECT * WHERE {
      # not oxigraph begin
      ?s ?p ?o .
      # not oxigraph end
    }
    """

    def keep(part: re.Match[str]) -> str:
        for_oxigraph = not part.group(1)
        return part.group(0) if for_oxigraph == oxigraph else ""

    return _ENGINE_PART.sub(keep, text)


def without_sparse_parts(text: str) -> str:
    """*text* without its ``# sparse begin`` ... ``# sparse end`` parts.

    A named query answers the pairs a sparse KB file holds no node for in
    such parts, with semkg's extension functions; on a dense file they find
    nothing, so leaving them out gives the same rows, spares the engine
    planning them, and lets a store without the functions (which may
    refuse a query naming them) answer.

    Examples
    --------
    >>> print(without_sparse_parts("SELECT * WHERE {\\n  ?s ?p ?o\\n  # sparse begin\\n"
    ...                            "  UNION { ?s ?q ?o }\\n  # sparse end\\n}"))
    SELECT * WHERE {
      ?s ?p ?o
    }
    """
    return _SPARSE_PART.sub("", text)


_PAGE_WORDS = re.compile(r"\b(LIMIT|OFFSET|VALUES)\b", re.IGNORECASE)


def page(text: str, *, limit: int | None = None, offset: int = 0, name: str = "query") -> str:
    """A query text answering *limit* rows from row *offset* of its answer.

    The page is the query's own solution modifier (``LIMIT`` / ``OFFSET``
    after its ``ORDER BY``), so it is a page of the ordered answer on any
    engine; a trailing ``VALUES`` block stays last, as the grammar wants.

    Raises
    ------
    QueryError
        For a limit below 1, a negative offset, or a query that has a
        ``LIMIT`` or ``OFFSET`` of its own.

    Examples
    --------
    >>> print(page("SELECT ?s WHERE { ?s ?p ?o } ORDER BY ?s", limit=10, offset=20))
    SELECT ?s WHERE { ?s ?p ?o } ORDER BY ?s
    LIMIT 10 OFFSET 20
    """
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise QueryError(f"query {name}: limit must be an integer of at least 1, found {limit!r}")
    if isinstance(offset, bool) or not isinstance(offset, int) or offset < 0:
        raise QueryError(f"query {name}: offset must be an integer of at least 0, found {offset!r}")
    if limit is None and offset == 0:
        return text
    end = _outer_group_end(text)
    if end is None:
        raise QueryError(f"query {name}: no WHERE group to page")
    insert = len(text)
    tail = _SKIP.sub(lambda m: " " * len(m.group(0)), text[end:])
    for match in _PAGE_WORDS.finditer(tail):
        if match.group(1).upper() != "VALUES":
            raise QueryError(
                f"query {name}: the query has its own {match.group(1).upper()}; "
                "page it there instead of with limit/offset"
            )
        insert = min(insert, end + match.start())
    clause = (f"LIMIT {limit} " if limit is not None else "") + (
        f"OFFSET {offset}" if offset else ""
    )
    head = text[:insert].rstrip()
    # A new line: the last line of the text may be a comment.
    return f"{head}\n{clause.strip()}\n{text[insert:]}".rstrip() + (
        "\n" if text.endswith("\n") else ""
    )


def _bind_values(text: str, bound: Mapping[str, list[str]], name: str) -> str:
    if not bound:
        return text
    tokens = _structure(text)
    edits: list[tuple[int, int, str]] = []
    placed: set[str] = set()
    for index, (_offset, token) in enumerate(tokens):
        if token.upper() != "VALUES" or index + 2 >= len(tokens):
            continue
        variable, brace = tokens[index + 1], tokens[index + 2]
        if not variable[1].startswith(("?", "$")) or brace[1] != "{":
            continue
        var = variable[1][1:]
        if var not in bound:
            continue
        depth, end = 0, None
        for close_offset, close in tokens[index + 2 :]:
            depth += {"{": 1, "}": -1}.get(close, 0)
            if depth == 0:
                end = close_offset
                break
        if end is None:
            raise QueryError(f"query {name}: unbalanced braces after VALUES ?{var}")
        edits.append((brace[0] + 1, end, " " + " ".join(bound[var]) + " "))
        placed.add(var)
    missing = [var for var in bound if var not in placed]
    if missing:
        anchor = _outer_group(tokens)
        if anchor is None:
            raise QueryError(f"query {name}: no WHERE group to bind parameters in")
        block = " ".join(f"VALUES ?{var} {{ {' '.join(bound[var])} }}" for var in missing)
        edits.append((anchor + 1, anchor + 1, f" {block}"))
    for start, end, replacement in sorted(edits, reverse=True):
        text = text[:start] + replacement + text[end:]
    return text


def _outer_group(tokens: Iterable[tuple[int, str]]) -> int | None:
    """Offset of the opening brace of the outermost WHERE group."""
    depth = 0
    first_brace: int | None = None
    after_where = False
    for offset, token in tokens:
        if token == "{":
            if depth == 0:
                if after_where:
                    return offset
                if first_brace is None:
                    first_brace = offset
            depth += 1
        elif token == "}":
            depth -= 1
        elif token.upper() == "WHERE" and depth == 0:
            after_where = True
    return first_brace


def _outer_group_end(text: str) -> int | None:
    """Offset just after the closing brace of the outermost WHERE group."""
    tokens = _structure(text)
    start = _outer_group(tokens)
    if start is None:
        return None
    depth = 0
    for offset, token in tokens:
        if offset < start:
            continue
        depth += {"{": 1, "}": -1}.get(token, 0)
        if depth == 0:
            return offset + 1
    return None


def list_queries() -> list[str]:
    """Names of the shipped queries (``queries/*.rq``), sorted."""
    return sorted(p.stem for p in queries_dir().glob("*.rq"))


def find_query(name_or_path: str | os.PathLike[str]) -> QueryFile:
    """A shipped query by name (``objects_for_action``) or any ``.rq`` file.

    Raises
    ------
    QueryError
        For an unknown name, listing the shipped ones.
    """
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".rq" or os.sep in text or "/" in text:
        if candidate.is_file():
            return QueryFile.load(candidate)
        shipped = queries_dir() / candidate.name
        if candidate.suffix == ".rq" and not candidate.parent.parts and shipped.is_file():
            return QueryFile.load(shipped)
        raise QueryError(f"{candidate}: no such query file")
    shipped = queries_dir() / f"{text.replace('-', '_')}.rq"
    try:
        stat = shipped.stat()
    except OSError:
        stat = None
    if stat is not None and shipped.is_file():
        return _shipped(str(shipped), stat.st_mtime_ns, stat.st_size)
    raise QueryError(f"unknown query {text!r}; shipped queries: {', '.join(list_queries())}")


@functools.lru_cache(maxsize=32)
def _shipped(path: str, mtime_ns: int, size: int) -> QueryFile:
    """A shipped query file, parsed once per version of it on disk (its time
    and size are part of the key): a named query answers robots in a loop."""
    return QueryFile.load(Path(path))
