"""What writer and reader agree on: class IRIs, compact count texts, prefixes,
and the build time of KBs read from RDF."""

from __future__ import annotations

import re
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

from rdflib import URIRef

from semkg import _rdfterms
from semkg.episodes import CountTable
from semkg.errors import ParameterError, RDFFormatError
from semkg.involvement_types import TYPE_CODES
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.pairs import PairCounts

__all__ = [
    "PREFIXES",
    "ClassIris",
    "IriMinter",
    "build_time",
    "check_base",
    "class_iris",
    "format_size_counts",
    "format_type_counts",
    "parse_size_counts",
    "parse_type_counts",
    "remember_build_time",
]

#: Prefixes bound in every serialisation semkg writes.
PREFIXES: dict[str, str] = {
    "semkg": SEMKG_IRI,
    "rdf": _rdfterms.RDF,
    "rdfs": _rdfterms.RDFS,
    "owl": _rdfterms.OWL,
    "xsd": _rdfterms.XSD,
    "prov": _rdfterms.PROV,
}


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


def check_base(base: str) -> str:
    """*base* itself when it is an absolute IRI ending in ``/`` or ``#``.

    Raises
    ------
    ParameterError
        Otherwise, quoting the value.
    """
    if not re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:[^\s<>\"{}|\\^`]*[/#]$", base):
        raise ParameterError(
            f"KB base must be an absolute IRI ending in '/' or '#', found {base!r}"
        )
    return base


@dataclass(frozen=True)
class ClassIris:
    """The class IRIs of one KB, minted in a fixed order so that a KB gets
    the same IRIs in every file: actions, objects, then the taxonomy's
    classes that no episode observed (sorted).

    Attributes
    ----------
    actions, objects
        The IRIs in the KB's action and object order.
    unobserved
        ``{name: IRI}`` of the taxonomy classes that are not objects of the KB.
    by_name
        ``{name: IRI}`` of every object and unobserved taxonomy class.
    """

    actions: tuple[str, ...]
    objects: tuple[str, ...]
    unobserved: dict[str, str]
    by_name: dict[str, str]


def class_iris(kb: KnowledgeBase, base: str) -> ClassIris:
    """Mint the IRIs of a fitted KB's classes (see :class:`ClassIris`)."""
    minter = IriMinter(base)
    actions = tuple(str(minter.mint(a)) for a in kb.actions)
    objects = tuple(str(minter.mint(o)) for o in kb.objects)
    taxonomy = kb.taxonomy_
    observed = set(kb.objects)
    unobserved = (
        {c: str(minter.mint(c)) for c in taxonomy.classes if c not in observed}
        if taxonomy is not None
        else {}
    )
    by_name = {**dict(zip(kb.objects, objects, strict=True)), **unobserved}
    return ClassIris(actions, objects, unobserved, by_name)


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


#: prov:endedAtTime of the KBs read from RDF, valid while a KB holds the counts
#: read with it: writing such a KB again (an export) keeps its build's time.
_BUILD_TIMES: weakref.WeakKeyDictionary[KnowledgeBase, tuple[CountTable | PairCounts, str]] = (
    weakref.WeakKeyDictionary()
)


def build_time(kb: KnowledgeBase) -> str | None:
    """When the build of a KB read from RDF ended (None for a KB fitted since)."""
    entry = _BUILD_TIMES.get(kb)
    return entry[1] if entry is not None and entry[0] is _held_counts(kb) else None


def remember_build_time(kb: KnowledgeBase, ended: str) -> None:
    """Record the build time a KB was read with (see :func:`build_time`)."""
    _BUILD_TIMES[kb] = (_held_counts(kb), ended)


def _held_counts(kb: KnowledgeBase) -> CountTable | PairCounts:
    """The counts object a fit keeps (a sparse KB's stored pairs, never its dense view)."""
    return kb.pair_counts_ if kb.layout_ == "sparse" else kb.counts_
