"""Judge a SPARQL query on exactly the text the engine will run.

Two parsers rarely agree on every corner of SPARQL's lexical rules: Oxigraph
ends a comment at a carriage return, rdflib only at a line feed; one parser
expands ``\\u`` escapes before parsing, another only inside strings; Oxigraph
reads ``1SERVICE`` as a number followed by the keyword. A check that reads the
query one way while the engine reads it another can be walked around.

:func:`guard_query` therefore does not *inspect* the query text: it rewrites
it, once, into a canonical text whose lexical structure no SPARQL parser can
read two ways, judges that text, and hands it back to be run instead of the
original:

* comments are removed;
* every string becomes a ``"..."`` literal whose only escapes are ``\\\\``,
  ``\\"``, ``\\n``, ``\\r``, ``\\b`` and ``\\f`` (its ``\\u`` escapes decoded);
* every IRI becomes ``<...>`` with its ``\\u`` escapes decoded (an escape that
  decodes to a character an IRI may not hold is refused);
* everything else is kept as written, but may hold no backslash (so no
  ``\\u`` escape and no escaped ``#``), no quote and no comment.

In that text the word ``SERVICE`` is looked for anywhere outside strings,
IRIs and variable names, in any letter case and after Unicode compatibility
folding, glued to other words or not: a query holding it is refused unless
federation is allowed. The same pass bounds the length, the bracket nesting
and the number of operators, because Oxigraph's parser and evaluator recurse
on them and a deep enough query overflows the native stack.

Examples
--------
>>> guard_query("SELECT * WHERE { ?s ?p ?o } # SERVICE in a comment").text
'SELECT * WHERE { ?s ?p ?o }  '
>>> guard_query('ASK { ?s ?p "\\\\u0053ERVICE" }').text
'ASK { ?s ?p "SERVICE" }'
>>> try:
...     guard_query("SELECT * WHERE { # x\\rSERVICE <http://127.0.0.1/> { ?s ?p ?o } }")
... except QueryRefused as refusal:
...     print(refusal.status)
403
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass

from semkg.errors import QueryError

__all__ = [
    "DEFAULT_MAX_QUERY_BYTES",
    "MAX_DEPTH",
    "MAX_OPERATORS",
    "GuardedQuery",
    "QueryRefused",
    "guard_query",
]

#: Longest query text accepted by default, in UTF-8 bytes.
DEFAULT_MAX_QUERY_BYTES = 256 * 1024
#: Deepest nesting of ``(``, ``{`` and ``[`` accepted.
MAX_DEPTH = 32
#: Most operators and pattern keywords accepted (each one is a level of the
#: engine's recursion when they chain, e.g. ``BIND`` after ``BIND``).
MAX_OPERATORS = 2000

_UPDATE_WORDS = {
    "LOAD": "LOAD",
    "CLEAR": "CLEAR",
    "DROP": "DROP",
    "CREATE": "CREATE",
    "ADD": "ADD",
    "MOVE": "MOVE",
    "COPY": "COPY",
    "WITH": "DELETE/INSERT",
}
_FORMS = ("SELECT", "ASK", "CONSTRUCT", "DESCRIBE")


class _Unreadable(Exception):
    """A lexical fault; the caller adds where it is."""


class QueryRefused(QueryError):
    """A query refused before it runs: an HTTP-like status and one line.

    ``status`` is 403 for what is never allowed (SERVICE, updates), 413 for a
    query over the length limit and 400 for a query that cannot be read.
    """

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass(frozen=True)
class GuardedQuery:
    """A query that passed :func:`guard_query`.

    Attributes
    ----------
    text
        The canonical text: run this, never the original.
    form
        ``SELECT``, ``ASK``, ``CONSTRUCT`` or ``DESCRIBE`` as the first
        keyword says (the engine's answer type is the authority).
    uses_service
        True when the text holds ``SERVICE`` (only when allowed).
    """

    text: str
    form: str | None
    uses_service: bool = False


# PN_CHARS_BASE, PN_CHARS_U and the VARNAME tail of SPARQL 1.1 (section 19.8).
_PN_BASE = (
    "A-Za-z\u00c0-\u00d6\u00d8-\u00f6\u00f8-\u02ff\u0370-\u037d\u037f-\u1fff"
    "\u200c-\u200d\u2070-\u218f\u2c00-\u2fef\u3001-\ud7ff\uf900-\ufdcf\ufdf0-\ufffd"
    "\U00010000-\U000effff"
)
_VARNAME = f"[{_PN_BASE}_0-9][{_PN_BASE}_0-9\u00b7\u0300-\u036f\u203f-\u2040]*"
_HEX4 = r"\\u[0-9A-Fa-f]{4}"
_HEX8 = r"\\U[0-9A-Fa-f]{8}"
_ESCAPE = rf"{_HEX4}|{_HEX8}|\\."
_TOKEN = re.compile(
    "|".join(
        [
            r"(?P<ws>[ \t\r\n]+)",
            r"(?P<comment>#[^\r\n]*)",
            rf'(?P<long2>"""(?:[^"\\]|{_ESCAPE}|"(?!""))*""")',
            rf"(?P<long1>'''(?:[^'\\]|{_ESCAPE}|'(?!''))*''')",
            rf'(?P<short2>"(?:[^"\\\r\n]|{_ESCAPE})*")',
            rf"(?P<short1>'(?:[^'\\\r\n]|{_ESCAPE})*')",
            rf'(?P<iri><(?:[^<>"{{}}|^`\\\x00-\x20]|{_HEX4}|{_HEX8})*>)',
            rf"(?P<var>[?$]{_VARNAME})",
            # Anything else, up to the next character that may start a token above.
            r"(?P<code>[^ \t\r\n#\"'<?$]+|[<?$])",
        ]
    ),
    re.DOTALL,
)
_ECHAR = {"t": "\t", "b": "\b", "n": "\n", "r": "\r", "f": "\f", '"': '"', "'": "'", "\\": "\\"}
_IRI_FORBIDDEN = re.compile(r'[<>"{}|^`\\\x00-\x20]')
_UNICODE_ESCAPE = re.compile(rf"{_HEX4}|{_HEX8}")
_BRACKETS = re.compile(r"[(){}\[\]]")
_OPERATOR = re.compile(
    r"&&|\|\||!=|<=|>=|\^\^|[!+\-*/|^=<>]"
    r"|(?<![A-Za-z0-9_])(?:UNION|OPTIONAL|MINUS|FILTER|BIND|EXISTS|GRAPH|SELECT|VALUES"
    r"|SERVICE|LATERAL)(?![A-Za-z0-9_])",
    re.IGNORECASE,
)
_WORD = re.compile(r"[A-Za-z]+")
# A variable may hold the word SERVICE only where nothing could read its '?'
# as a path modifier glued to a keyword, and only in an ASCII name.
_VAR_PRECEDERS = frozenset(" \t\r\n({,=!&|;.")
_ASCII_NAME = re.compile(r"[A-Za-z0-9_]+")


def _decode_escapes(body: str) -> str:
    """The characters of a string body with its escapes resolved."""
    out: list[str] = []
    index = 0
    while True:
        slash = body.find("\\", index)
        if slash < 0:
            out.append(body[index:])
            return "".join(out)
        out.append(body[index:slash])
        kind = body[slash + 1]
        if kind in ("u", "U"):
            width = 4 if kind == "u" else 8
            out.append(_code_point(body[slash + 2 : slash + 2 + width]))
            index = slash + 2 + width
        elif kind in _ECHAR:
            out.append(_ECHAR[kind])
            index = slash + 2
        else:
            raise _Unreadable(f"unknown escape \\{kind} in a string")


def _code_point(digits: str) -> str:
    if len(digits) not in (4, 8) or not all(c in "0123456789abcdefABCDEF" for c in digits):
        raise _Unreadable(f"bad \\u escape {digits!r}")
    value = int(digits, 16)
    if value > 0x10FFFF or 0xD800 <= value <= 0xDFFF:
        raise _Unreadable(f"\\u escape {digits} is not a character")
    return chr(value)


def _canonical_string(value: str) -> str:
    escaped = (
        value.replace("\\", "\\\\")
        .replace('"', '\\"')
        .replace("\n", "\\n")
        .replace("\r", "\\r")
        .replace("\b", "\\b")
        .replace("\f", "\\f")
    )
    return f'"{escaped}"'


def _canonical_iri(token: str) -> str:
    body = _UNICODE_ESCAPE.sub(lambda m: _code_point(m.group(0)[2:]), token[1:-1])
    if _IRI_FORBIDDEN.search(body):
        raise _Unreadable("a \\u escape in an IRI stands for a character IRIs may not hold")
    return f"<{body}>"


def _names_service(code: str) -> bool:
    """True when *code* spells SERVICE anywhere, however it is folded."""
    if "service" in code.casefold():
        return True
    folded = unicodedata.normalize("NFKC", code)
    return "SERVICE" in folded.upper() or "service" in folded.casefold()


def _position(text: str, offset: int) -> str:
    line = text.count("\n", 0, offset) + 1
    column = offset - (text.rfind("\n", 0, offset) + 1) + 1
    return f"line {line}, column {column}"


def _keywords(words: list[str]) -> list[str]:
    """The leading keywords after the prologue (``BASE``/``PREFIX`` lines)."""
    heads: list[str] = []
    skip_name = False
    for word in words:
        if skip_name:
            skip_name = False
            continue
        match = _WORD.match(word)
        head = match.group(0).upper() if match else ""
        if not heads and head == "PREFIX":
            skip_name = word.upper() == "PREFIX"
            continue
        if not heads and (head == "BASE" or word.endswith(":")):
            continue
        heads.append(head)
        if len(heads) == 2:
            break
    return heads


def _update_kind(heads: list[str]) -> str | None:
    """The name of the update the keywords start, None for a query."""
    first = heads[0] if heads else ""
    second = heads[1] if len(heads) > 1 else ""
    if first in ("INSERT", "DELETE"):
        return f"{first} {second}" if second in ("DATA", "WHERE") else "DELETE/INSERT"
    return _UPDATE_WORDS.get(first)


def guard_query(
    text: str,
    *,
    allow_service: bool = False,
    max_bytes: int = DEFAULT_MAX_QUERY_BYTES,
    max_depth: int = MAX_DEPTH,
    max_operators: int = MAX_OPERATORS,
) -> GuardedQuery:
    """The canonical text of a read-only query, or :class:`QueryRefused`.

    Parameters
    ----------
    text
        The query as the client sent it.
    allow_service
        Accept ``SERVICE`` (federated query); refused (403) by default.
    max_bytes
        Longest accepted query in UTF-8 bytes (413 above).
    max_depth
        Deepest accepted nesting of brackets (400 above).
    max_operators
        Most accepted operators and pattern keywords (400 above).

    Raises
    ------
    QueryRefused
        With ``status`` 400, 403 or 413 and a one-line reason.
    """
    size = len(text) if text.isascii() else len(text.encode("utf-8", "surrogatepass"))
    if size > max_bytes:
        raise QueryRefused(
            413, f"the query is {size} bytes long, more than the limit of {max_bytes} bytes"
        )
    if not text.strip():
        raise QueryRefused(400, "the query is empty")
    parts: list[str] = []
    code_words: list[str] = []
    service_at: int | None = None
    depth = deepest = operators = 0
    position = 0
    previous = " "
    while position < len(text):
        match = _TOKEN.match(text, position)
        if match is None:
            # Only an unterminated string can stop the scanner.
            raise QueryRefused(
                400,
                f"cannot parse the SPARQL query: unterminated string at "
                f"{_position(text, position)}",
            )
        kind, token = match.lastgroup, match.group(0)
        if kind == "ws":
            parts.append(token)
        elif kind == "comment":
            parts.append(" ")
        elif kind in ("long2", "long1", "short2", "short1", "iri"):
            try:
                if kind == "iri":
                    parts.append(_canonical_iri(token))
                else:
                    quote = 3 if kind.startswith("long") else 1
                    parts.append(_canonical_string(_decode_escapes(token[quote:-quote])))
            except _Unreadable as err:
                raise QueryRefused(
                    400, f"cannot parse the SPARQL query: {err} at {_position(text, position)}"
                ) from None
        elif kind == "var":
            # Exempt only names whose extent no engine can read differently.
            exempt = previous in _VAR_PRECEDERS and _ASCII_NAME.fullmatch(token[1:]) is not None
            if not exempt and service_at is None and _names_service(token):
                service_at = position
            parts.append(token)
        else:
            if "\\" in token:
                raise QueryRefused(
                    400,
                    "a backslash outside strings and IRIs is not accepted "
                    f"(\\u escapes belong in strings and IRIs) at {_position(text, position)}",
                )
            if service_at is None and _names_service(token):
                service_at = position
            for bracket in _BRACKETS.findall(token):
                depth += 1 if bracket in "({[" else -1
                deepest = max(deepest, depth)
            operators += len(_OPERATOR.findall(token))
            code_words.append(token)
            parts.append(token)
        previous = token[-1]
        position = match.end()
    if deepest > max_depth:
        raise QueryRefused(
            400, f"the query nests brackets {deepest} deep, more than the limit of {max_depth}"
        )
    if operators > max_operators:
        raise QueryRefused(
            400,
            f"the query has {operators} operators and pattern keywords, more than the "
            f"limit of {max_operators}",
        )
    heads = _keywords(code_words)
    update = _update_kind(heads)
    if update is not None:
        raise QueryRefused(403, f"SPARQL Update ({update}) is refused: this endpoint is read-only")
    if service_at is not None and not allow_service:
        raise QueryRefused(
            403,
            "SERVICE (federated query) is refused: only the knowledge base itself is "
            f"queried (the word SERVICE is accepted in strings, IRIs and variable names only; "
            f"found at {_position(text, service_at)})",
        )
    form = heads[0] if heads and heads[0] in _FORMS else None
    return GuardedQuery("".join(parts), form, service_at is not None)
