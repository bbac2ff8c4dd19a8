"""Exports of a knowledge base for other reasoners and tools.

``owl``
    RDF/XML of the TBox (``ontology/semkg.ttl``) and the KB in one OWL 2 DL
    ontology, with the class axioms of the required pairs; loadable by
    Protégé and owlready2 (HermiT). ``align=True`` adds the DUL alignment,
    the local minimal DUL excerpt and SOMA classes for objects SOMA has.
``problog``
    A ProbLog program: one probabilistic fact per pair (the posterior mean,
    ``0.97::requires(cut_the_apple, knife).``), an annotated disjunction for
    the prior over actions, and rules whose queries give the two answers of
    the core (see :func:`problog_program`).
``ttl``, ``nt``, ``jsonld``, ``xml``
    The KB's RDF (:func:`semkg.rdf.write_kb`).
"""

from __future__ import annotations

import os
import re
from enum import Enum
from pathlib import Path

import numpy as np
import pyoxigraph

from semkg import __version__
from semkg._atomic import atomic_write
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG_IRI
from semkg.rdf import PREFIXES, kb_ntriples, write_kb
from semkg.resources import ontology_file
from semkg.stats import LABELS

__all__ = [
    "SOMA_OBJECTS",
    "ExportFormat",
    "export_kb",
    "owl_triples",
    "problog_atoms",
    "problog_program",
    "write_owl",
    "write_problog",
]


class ExportFormat(str, Enum):
    """Targets of ``semkg export --to``."""

    OWL = "owl"
    PROBLOG = "problog"
    TTL = "ttl"
    NT = "nt"
    JSONLD = "jsonld"
    XML = "xml"


_RDF_FORMATS = {
    ExportFormat.TTL: "turtle",
    ExportFormat.NT: "nt",
    ExportFormat.JSONLD: "json-ld",
    ExportFormat.XML: "xml",
}

_RDF_TYPE = pyoxigraph.NamedNode("http://www.w3.org/1999/02/22-rdf-syntax-ns#type")
_OWL = "http://www.w3.org/2002/07/owl#"
_SOMA = "http://www.ease-crc.org/ont/SOMA.owl#"

#: KB object names (lower case) that SOMA has a class for, and that class.
SOMA_OBJECTS: dict[str, str] = {"knife": _SOMA + "Knife"}


def _ontology_triples(name: str) -> list[pyoxigraph.Triple]:
    """The triples of a shipped Turtle file without its owl:Ontology header."""
    triples = list(pyoxigraph.parse(path=ontology_file(name), format=pyoxigraph.RdfFormat.TURTLE))
    headers = {
        t.subject
        for t in triples
        if t.predicate == _RDF_TYPE and t.object == pyoxigraph.NamedNode(_OWL + "Ontology")
    }
    return [t for t in triples if t.subject not in headers]


def owl_triples(
    kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE, align: bool = False
) -> list[pyoxigraph.Triple]:
    """The triples of the OWL export: one ontology header, TBox, KB.

    Parameters
    ----------
    align
        Also include ``align-dul.ttl``, the local ``dul-minimal.ttl`` and
        ``rdfs:subClassOf`` links from KB objects to the SOMA classes of
        :data:`SOMA_OBJECTS`.
    """
    ontology = pyoxigraph.NamedNode(base.rstrip("/#"))
    header = [
        pyoxigraph.Triple(ontology, _RDF_TYPE, pyoxigraph.NamedNode(_OWL + "Ontology")),
        pyoxigraph.Triple(
            ontology, pyoxigraph.NamedNode(_OWL + "versionInfo"), pyoxigraph.Literal(__version__)
        ),
        pyoxigraph.Triple(
            ontology,
            pyoxigraph.NamedNode("http://www.w3.org/2000/01/rdf-schema#comment"),
            pyoxigraph.Literal(
                "semkg knowledge base with the semkg TBox"
                + (", the DUL alignment and a minimal local DUL excerpt" if align else ""),
                language="en",
            ),
        ),
    ]
    triples = header + _ontology_triples("semkg.ttl")
    if align:
        triples += _ontology_triples("align-dul.ttl") + _ontology_triples("dul-minimal.ttl")
    kb_triples = pyoxigraph.parse(
        "\n".join(kb_ntriples(kb, base=base)), format=pyoxigraph.RdfFormat.N_TRIPLES
    )
    triples.extend(kb_triples)
    if align:
        label = pyoxigraph.NamedNode("http://www.w3.org/2000/01/rdf-schema#label")
        sub_class = pyoxigraph.NamedNode("http://www.w3.org/2000/01/rdf-schema#subClassOf")
        objects = {
            t.subject
            for t in triples
            if t.object == pyoxigraph.NamedNode(SEMKG_IRI + "Object") and t.predicate == sub_class
        }
        for t in list(triples):
            if t.subject in objects and t.predicate == label:
                soma = SOMA_OBJECTS.get(t.object.value.lower())  # type: ignore[union-attr]
                if soma:
                    triples.append(
                        pyoxigraph.Triple(t.subject, sub_class, pyoxigraph.NamedNode(soma))
                    )
    return triples


def write_owl(
    kb: KnowledgeBase,
    path: str | os.PathLike[str],
    *,
    base: str = DEFAULT_KB_BASE,
    align: bool = False,
) -> Path:
    """Write the OWL export (RDF/XML), atomically."""
    target = Path(path)
    triples = owl_triples(kb, base=base, align=align)
    prefixes = {**PREFIXES, "kb": base}
    if align:
        prefixes.update(dul="http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#", soma=_SOMA)
    with atomic_write(target, binary=True) as handle:
        pyoxigraph.serialize(
            triples, handle, format=pyoxigraph.RdfFormat.RDF_XML, prefixes=prefixes
        )
    return target


def _atom(label: str) -> str:
    words = re.findall(r"[A-Za-z0-9]+", label)
    atom = "_".join(w.lower() for w in words) or "unnamed"
    return atom if atom[0].isalpha() else f"n_{atom}"


def problog_atoms(names: tuple[str, ...]) -> list[str]:
    """ProbLog atoms (snake case, numbered on clashes) for names, in order.

    Examples
    --------
    >>> problog_atoms(("cut the apple", "Cut the Apple", "turn on the TV"))
    ['cut_the_apple', 'cut_the_apple_2', 'turn_on_the_tv']
    """
    atoms: list[str] = []
    taken: set[str] = set()
    for name in names:
        stem = _atom(name)
        atom, suffix = stem, 1
        while atom in taken:
            suffix += 1
            atom = f"{stem}_{suffix}"
        taken.add(atom)
        atoms.append(atom)
    return atoms


def _probability(value: float) -> str:
    text = repr(float(value))
    return text if "e" not in text else f"{float(value):.20f}".rstrip("0")


def _quote(text: str) -> str:
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def problog_program(kb: KnowledgeBase) -> str:
    """The KB as a ProbLog program.

    ``P::requires(A, O).`` holds the posterior mean of the involvement rate
    (the predictive probability that an episode of A involves O);
    ``P::action(A)`` the prior over actions; ``observed(O)`` is true when the
    action that happens involves O. Hence, exactly as in
    :meth:`KnowledgeBase.actions_for`:

    - objects for an action: ``query(requires(cut_the_apple, O)).``
    - actions for objects (open world): ``evidence(observed(pen)).``
      ``evidence(observed(paper)).`` ``query(action(A)).``; for the closed
      world also ``evidence(observed(o), false).`` for every other object.

    ``level(A, O, L)`` gives the decision labels and ``name(Atom, 'label')``
    maps atoms back to the KB's names.
    """
    kb._check_fitted()
    actions = problog_atoms(kb.actions)
    objects = problog_atoms(kb.objects)
    if kb.action_prior == "episodes":
        weights = kb.counts_.episodes_per_action().astype(np.float64)
        prior = weights / weights.sum()
    else:
        prior = np.full(len(actions), 1.0 / len(actions))
    lines = [
        "% semkg knowledge base as a ProbLog program.",
        (
            f"% rule: {kb.rule_.value}; prior: {kb.prior_.alpha!r},{kb.prior_.beta!r}; "
            f"episodes: {kb.n_episodes_}; action prior: {kb.action_prior}"
        ),
        "% requires(A, O): posterior mean of the involvement rate of object O in action A.",
        "% Queries: objects for an action   query(requires(cut_the_apple, O)).",
        "%          actions for objects      evidence(observed(pen)). query(action(A)).",
        "",
        "% Prior over actions (exactly one action happens).",
        (
            "; ".join(f"{_probability(p)}::action({a})" for a, p in zip(actions, prior.tolist()))
            + "."
        ),
        "",
        "% The objects the happening action involves.",
        "observed(O) :- action(A), requires(A, O).",
        "required_object(A, O) :- level(A, O, required).",
        "optional_object(A, O) :- level(A, O, optional).",
        "",
    ]
    mean = kb.mean_.tolist()
    labels = kb.labels_.tolist()
    for i, a in enumerate(actions):
        for j, o in enumerate(objects):
            lines.append(f"{_probability(mean[i][j])}::requires({a}, {o}).")
    lines.append("")
    for i, a in enumerate(actions):
        for j, o in enumerate(objects):
            lines.append(f"level({a}, {o}, {LABELS[labels[i][j]].value}).")
    lines.append("")
    for atom, name in [*zip(actions, kb.actions), *zip(objects, kb.objects)]:
        lines.append(f"name({atom}, {_quote(name)}).")
    return "\n".join(lines) + "\n"


def write_problog(kb: KnowledgeBase, path: str | os.PathLike[str]) -> Path:
    """Write :func:`problog_program` to a file, atomically."""
    target = Path(path)
    with atomic_write(target) as handle:
        handle.write(problog_program(kb))
    return target


def export_kb(
    kb: KnowledgeBase,
    path: str | os.PathLike[str],
    *,
    to: ExportFormat | str,
    base: str = DEFAULT_KB_BASE,
    align: bool = False,
) -> Path:
    """Export a KB to one of :class:`ExportFormat`.

    Raises
    ------
    ParameterError
        For an unknown target.
    """
    try:
        target = ExportFormat(to)
    except ValueError:
        raise ParameterError(
            f"unknown export target {to!r}; expected one of {', '.join(f.value for f in ExportFormat)}"
        ) from None
    if target is ExportFormat.OWL:
        return write_owl(kb, path, base=base, align=align)
    if target is ExportFormat.PROBLOG:
        return write_problog(kb, path)
    return write_kb(kb, path, format=_RDF_FORMATS[target], base=base)
