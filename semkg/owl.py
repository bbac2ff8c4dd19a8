"""The OWL export: the semkg TBox and a KB in one OWL 2 DL ontology (RDF/XML).

What a reasoner sees (see ``docs/design.md`` for what it can conclude):

- action and object classes (``kb:CutTheApple ⊑ semkg:Action``), and for
  every required pair ``kb:CutTheApple ⊑ ∃semkg:requiresObject.kb:Knife``,
  the axiom annotated with ``semkg:posteriorProbability`` (its posterior
  probability of being required);
- every involvement node as an individual: ``semkg:level`` and
  ``semkg:roleHint`` (object properties to named individuals), and class
  assertions ``∀semkg:concernsAction.kb:CutTheApple`` and
  ``∀semkg:concernsObject.kb:Knife`` (typing, no claim that an event
  exists: an existential would make every node an anonymous dul:Action,
  which Pellet cannot handle with DUL); its numbers are data property values.

With ``align=True`` also the DUL alignment (``ontology/align-dul.ttl``) and
the curated SOMA links (:mod:`semkg.alignment`): objects under SOMA classes,
actions ``⊑ ∃dul:executesTask.<SOMA task>``, and for required pairs with a
role hint ``⊑ ∃semkg:requiresObject.(kb:Knife ⊓ ∃dul:isClassifiedBy.soma:Instrument)``.
No individual of the export is typed, or implied by an existential, under
DUL's Action, Situation, Description or Concept: with one such individual
Pellet 2.3.1 does not finish a consistency check of the real DUL, which it
does in 2 s without (see ``benchmarks/bench_reasoners.py``).

*imports* adds ``owl:imports`` of the real DUL / SOMA by IRI (instead of the
local DUL excerpt) and :func:`write_owl` then writes ``catalog-v001.xml``
beside the export, mapping those IRIs to local files (Protégé reads it).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from xml.sax.saxutils import quoteattr

import pyoxigraph

from semkg import __version__
from semkg._atomic import atomic_write
from semkg._rdfterms import OWL as _OWL
from semkg._rdfterms import PROV as _PROV
from semkg._rdfterms import RDF as _RDF
from semkg._rdfterms import RDFS as _RDFS
from semkg._rdfterms import XSD as _XSD
from semkg.alignment import DUL, SOMA, soma_links
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG_IRI
from semkg.rdf import PREFIXES, class_iris, ntriples_stream
from semkg.resources import ontology_file
from semkg.roles import ROLES, Role, role_hints
from semkg.stats import Label

__all__ = [
    "CATALOG_NAME",
    "IMPORTS",
    "SOMA_FILES",
    "catalog_xml",
    "owl_triples",
    "write_owl",
]

#: What ``imports`` may name: the ontology IRI KnowRob's SOMA files use.
IMPORTS: dict[str, str] = {
    "dul": "http://www.ease-crc.org/ont/DUL.owl",
    "soma": "http://www.ease-crc.org/ont/SOMA.owl",
    "soma-home": "http://www.ease-crc.org/ont/SOMA-HOME.owl",
}

#: Ontology IRIs of DUL and SOMA's modules and their file names in SOMA's
#: ``owl/`` folder (the catalog maps every one, so imports of imports resolve).
SOMA_FILES: dict[str, str] = {
    "http://www.ease-crc.org/ont/DUL.owl": "DUL.owl",
    "http://www.ease-crc.org/ont/SOMA.owl": "SOMA.owl",
    **{
        f"http://www.ease-crc.org/ont/SOMA-{m}.owl": f"SOMA-{m}.owl"
        for m in ("ACT", "AGENT", "Allen", "ELAN", "HOME", "IO", "NEEM", "OBJ", "PROC")
        + ("SAY", "STATE", "WF")
    },
    # SOMA-HOME imports SOMA-ALL.owl; the file's own header says SOMA-All.owl.
    "http://www.ease-crc.org/ont/SOMA-ALL.owl": "SOMA-ALL.owl",
    "http://www.ease-crc.org/ont/SOMA-All.owl": "SOMA-ALL.owl",
}

#: File name Protégé looks for beside an ontology.
CATALOG_NAME = "catalog-v001.xml"


def _n(iri: str) -> pyoxigraph.NamedNode:
    return pyoxigraph.NamedNode(iri)


_TYPE = _n(_RDF + "type")
_SUB_CLASS = _n(_RDFS + "subClassOf")
_LABEL = _n(_RDFS + "label")
_CLASS = _n(_OWL + "Class")
_RESTRICTION = _n(_OWL + "Restriction")
_ON_PROPERTY = _n(_OWL + "onProperty")
_SOME = _n(_OWL + "someValuesFrom")


def _ontology_triples(name: str) -> list[pyoxigraph.Triple]:
    """The triples of a shipped Turtle file without its owl:Ontology header."""
    triples = list(pyoxigraph.parse(path=ontology_file(name), format=pyoxigraph.RdfFormat.TURTLE))
    headers = {
        t.subject for t in triples if t.predicate == _TYPE and t.object == _n(_OWL + "Ontology")
    }
    return [t for t in triples if t.subject not in headers]


class _Builder:
    """Appends triples, minting blank nodes for restrictions and axioms."""

    def __init__(self) -> None:
        self.triples: list[pyoxigraph.Triple] = []

    def add(self, s: pyoxigraph.NamedNode | pyoxigraph.BlankNode, p: str, o: object) -> None:
        self.triples.append(pyoxigraph.Triple(s, _n(p), o))  # type: ignore[arg-type]

    def some(
        self, prop: str, filler: pyoxigraph.NamedNode | pyoxigraph.BlankNode, *, only: bool = False
    ) -> pyoxigraph.BlankNode:
        """``prop some filler`` (``prop only filler`` with *only*)."""
        r = pyoxigraph.BlankNode()
        self.add(r, _RDF + "type", _RESTRICTION)
        self.add(r, _OWL + "onProperty", _n(prop))
        self.add(r, _OWL + ("allValuesFrom" if only else "someValuesFrom"), filler)
        return r

    def intersection(
        self, members: Sequence[pyoxigraph.NamedNode | pyoxigraph.BlankNode]
    ) -> pyoxigraph.BlankNode:
        c = pyoxigraph.BlankNode()
        self.add(c, _RDF + "type", _CLASS)
        self.add(c, _OWL + "intersectionOf", self.rdf_list(members))
        return c

    def rdf_list(self, items: Sequence[object]) -> pyoxigraph.BlankNode | pyoxigraph.NamedNode:
        head: pyoxigraph.BlankNode | pyoxigraph.NamedNode = _n(_RDF + "nil")
        for item in reversed(items):
            cell = pyoxigraph.BlankNode()
            self.add(cell, _RDF + "first", item)
            self.add(cell, _RDF + "rest", head)
            head = cell
        return head

    def annotate(
        self, source: pyoxigraph.NamedNode, prop: str, target: object, note: str, value: float
    ) -> None:
        """An owl:Axiom annotation of the axiom ``source prop target``."""
        ax = pyoxigraph.BlankNode()
        self.add(ax, _RDF + "type", _n(_OWL + "Axiom"))
        self.add(ax, _OWL + "annotatedSource", source)
        self.add(ax, _OWL + "annotatedProperty", _n(prop))
        self.add(ax, _OWL + "annotatedTarget", target)
        self.add(ax, note, pyoxigraph.Literal(repr(float(value)), datatype=_n(_XSD + "double")))


def _check_imports(imports: Sequence[str]) -> list[str]:
    unknown = [name for name in imports if name not in IMPORTS]
    if unknown:
        raise ParameterError(f"unknown import {unknown[0]!r}; expected one of {', '.join(IMPORTS)}")
    return list(dict.fromkeys(imports))


def owl_triples(
    kb: KnowledgeBase,
    *,
    base: str = DEFAULT_KB_BASE,
    align: bool = False,
    imports: Sequence[str] = (),
) -> list[pyoxigraph.Triple]:
    """The triples of the OWL export: one ontology header, TBox, KB.

    Parameters
    ----------
    align
        Also include ``align-dul.ttl`` and the SOMA links of
        :func:`semkg.alignment.soma_links`; without *imports* also the local
        ``dul-minimal.ttl`` excerpt, so that the export reasons on its own.
    imports
        Names of :data:`IMPORTS` to ``owl:imports`` by IRI (implies *align*).

    Raises
    ------
    ParameterError
        For an unknown import name.
    """
    chosen = _check_imports(imports)
    align = align or bool(chosen)
    b = _Builder()
    ontology = _n(base.rstrip("/#"))
    b.add(ontology, _RDF + "type", _n(_OWL + "Ontology"))
    b.add(ontology, _OWL + "versionInfo", pyoxigraph.Literal(__version__))
    what = "semkg knowledge base with the semkg TBox"
    if align:
        what += ", the DUL/SOMA alignment and " + (
            "imports of " + ", ".join(IMPORTS[c] for c in chosen)
            if chosen
            else "a minimal local DUL excerpt"
        )
    b.add(ontology, _RDFS + "comment", pyoxigraph.Literal(what, language="en"))
    for name in chosen:
        b.add(ontology, _OWL + "imports", _n(IMPORTS[name]))
    b.triples += _ontology_triples("semkg.ttl")
    if align:
        b.triples += _ontology_triples("align-dul.ttl")
        if not chosen:
            b.triples += _ontology_triples("dul-minimal.ttl")

    kb_triples = list(
        pyoxigraph.parse(ntriples_stream(kb, base=base), format=pyoxigraph.RdfFormat.N_TRIPLES)
    )
    b.triples += kb_triples
    _export_record(b, base)
    _involvement_view(b, kb, kb_triples, base)
    if align:
        _soma_view(b, kb, base)
    return b.triples


def _export_record(b: _Builder, base: str) -> None:
    """The export as a PROV activity of its own (the build's record is kept)."""
    export = _n(base + "export")
    now = datetime.now(timezone.utc).replace(microsecond=0).isoformat()
    b.add(export, _RDF + "type", _n(_PROV + "Activity"))
    b.add(export, _RDFS + "label", pyoxigraph.Literal("semkg export to OWL", language="en"))
    b.add(export, _PROV + "used", _n(base + "knowledgeBase"))
    b.add(export, _PROV + "endedAtTime", pyoxigraph.Literal(now, datatype=_n(_XSD + "dateTime")))
    b.add(export, _PROV + "wasAssociatedWith", _n(f"https://w3id.org/semkg/software/{__version__}"))


def _iris(kb: KnowledgeBase, base: str) -> tuple[list[str], list[str]]:
    """The action and object class IRIs exactly as the KB's RDF has them."""
    iris = class_iris(kb, base)
    return list(iris.actions), list(iris.objects)


def _node(base: str, action: str, obj: str) -> pyoxigraph.NamedNode:
    return _n(f"{base}Involvement_{action[len(base) :]}_{obj[len(base) :]}")


def _involvement_view(
    b: _Builder, kb: KnowledgeBase, kb_triples: list[pyoxigraph.Triple], base: str
) -> None:
    """Class assertions on involvement nodes; probabilities on required axioms."""
    actions, objects = _iris(kb, base)
    for a in actions:
        for o in objects:
            node = _node(base, a, o)
            b.add(node, _RDF + "type", b.some(SEMKG_IRI + "concernsAction", _n(a), only=True))
            b.add(node, _RDF + "type", b.some(SEMKG_IRI + "concernsObject", _n(o), only=True))
    # The required-pair restrictions kb_ntriples wrote: blank node -> filler.
    requires = _n(SEMKG_IRI + "requiresObject")
    on_requires = {
        t.subject for t in kb_triples if t.predicate == _ON_PROPERTY and t.object == requires
    }
    filler = {
        t.subject: t.object for t in kb_triples if t.predicate == _SOME and t.subject in on_requires
    }
    index_a = {a: i for i, a in enumerate(actions)}
    index_o = {o: j for j, o in enumerate(objects)}
    p_required = kb.masses_[..., 0]
    for t in kb_triples:
        if t.predicate == _SUB_CLASS and t.object in filler:
            i, j = index_a[t.subject.value], index_o[filler[t.object].value]  # type: ignore[union-attr, index]
            b.annotate(
                t.subject,  # type: ignore[arg-type]
                _RDFS + "subClassOf",
                t.object,
                SEMKG_IRI + "posteriorProbability",
                float(p_required[i, j]),
            )


def _soma_view(b: _Builder, kb: KnowledgeBase, base: str) -> None:
    """Objects under SOMA classes, actions executing SOMA tasks, roles of required pairs."""
    links = soma_links()
    actions, objects = _iris(kb, base)
    declared: set[str] = set()

    def declare(iri: str) -> pyoxigraph.NamedNode:
        if iri not in declared:
            declared.add(iri)
            b.add(_n(iri), _RDF + "type", _CLASS)
        return _n(iri)

    for name, iri in zip(kb.counts_.objects, objects, strict=False):
        soma = links.object_class(name)
        if soma:
            b.add(_n(iri), _RDFS + "subClassOf", declare(soma))
    for name, iri in zip(kb.counts_.actions, actions, strict=False):
        task = links.task(name)
        if task:
            b.add(_n(iri), _RDFS + "subClassOf", b.some(DUL + "executesTask", declare(task)))
    hints = role_hints(kb).codes.tolist()
    labels = kb.labels_.tolist()
    for i, a in enumerate(actions):
        for j, o in enumerate(objects):
            role = ROLES[hints[i][j]]
            soma_role = links.role(role.value) if role is not Role.NONE else None
            if soma_role is None or labels[i][j] != Label.REQUIRED.code:
                continue
            classified = b.some(DUL + "isClassifiedBy", declare(soma_role))
            b.add(
                _n(a),
                _RDFS + "subClassOf",
                b.some(SEMKG_IRI + "requiresObject", b.intersection([_n(o), classified])),
            )


def catalog_xml(mapping: dict[str, str]) -> str:
    """An OASIS XML catalog (Protégé's ``catalog-v001.xml``): IRI -> file URI."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8" standalone="no"?>',
        '<catalog prefer="public" xmlns="urn:oasis:names:tc:entity:xmlns:xml:catalog">',
    ]
    for number, (iri, uri) in enumerate(mapping.items(), start=1):
        lines.append(
            f"    <uri id={quoteattr(f'semkg import {number}')} name={quoteattr(iri)}"
            f" uri={quoteattr(uri)}/>"
        )
    lines.append("</catalog>")
    return "\n".join(lines) + "\n"


def _catalog_mapping(target: Path, ontology_dir: str | os.PathLike[str] | None) -> dict[str, str]:
    """Every DUL/SOMA ontology IRI -> a URI relative to the catalog's folder."""
    if ontology_dir is None:
        return dict(SOMA_FILES)
    folder = Path(ontology_dir)
    needed = ("DUL.owl", "SOMA.owl")
    missing = [name for name in needed if not (folder / name).is_file()]
    if missing:
        raise ParameterError(
            f"{folder}: no {missing[0]} there (the folder of DUL.owl and SOMA*.owl)"
        )
    relative = Path(os.path.relpath(folder.resolve(), target.resolve().parent))
    return {iri: (relative / name).as_posix() for iri, name in SOMA_FILES.items()}


def write_owl(
    kb: KnowledgeBase,
    path: str | os.PathLike[str],
    *,
    base: str = DEFAULT_KB_BASE,
    align: bool = False,
    imports: Sequence[str] = (),
    ontology_dir: str | os.PathLike[str] | None = None,
) -> Path:
    """Write the OWL export (RDF/XML), atomically.

    With *imports*, also write ``catalog-v001.xml`` beside it, mapping DUL's
    and SOMA's ontology IRIs to the files of *ontology_dir* (a folder like
    SOMA's ``owl/``; without it, to file names beside the export).

    Raises
    ------
    ParameterError
        For an unknown import, or an *ontology_dir* without DUL.owl / SOMA.owl.
    """
    target = Path(path)
    chosen = _check_imports(imports)
    mapping = _catalog_mapping(target, ontology_dir) if chosen else {}
    triples = owl_triples(kb, base=base, align=align, imports=chosen)
    prefixes = {**PREFIXES, "kb": base}
    if align or chosen:
        prefixes.update(dul=DUL, soma=SOMA)
    if chosen:
        with atomic_write(target.parent / CATALOG_NAME) as handle:
            handle.write(catalog_xml(mapping))
    with atomic_write(target, binary=True) as handle:
        pyoxigraph.serialize(
            triples, handle, format=pyoxigraph.RdfFormat.RDF_XML, prefixes=prefixes
        )
    return target
