"""Exports of a knowledge base for other reasoners and tools.

``owl``
    RDF/XML of the TBox (``ontology/semkg.ttl``) and the KB in one OWL 2 DL
    ontology, with the class axioms of the required pairs; loadable by
    Protégé and owlready2 (HermiT, Pellet). ``align=True`` adds the DUL
    alignment and the curated SOMA links; ``imports`` imports DUL or SOMA by
    IRI with a catalog (see :mod:`semkg.owl`).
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
from collections.abc import Sequence
from enum import Enum
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg._atomic import atomic_write
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.namespace import DEFAULT_KB_BASE
from semkg.owl import owl_triples, write_owl
from semkg.rdf import write_kb
from semkg.stats import LABELS

__all__ = [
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
    # ProbLog reads no exponents: the shortest exact digits, written out positionally.
    return str(np.format_float_positional(float(value), unique=True, trim="0"))


def _quote(text: str) -> str:
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def problog_program(kb: KnowledgeBase) -> str:
    """The KB as a ProbLog program.

    ``P::requires(A, O).`` holds the posterior mean of the involvement rate
    (objects for an action: ``query(requires(cut_the_apple, O)).``);
    ``level(A, O, L)`` the decision labels; ``name(Atom, 'label')`` maps
    atoms back to the KB's names.

    Actions for objects, exactly as :meth:`KnowledgeBase.actions_for`
    computes it from names (see :mod:`semkg.recognition`), including its
    calibrated temperature ``T``: the tempered posterior
    ``P(a)^(1/T) prod p^(1/T) ...`` is the posterior of a program whose
    facts carry the tempered probabilities (each object's scaled so that the
    largest over the actions is 1, which leaves the posterior unchanged),
    one block per world:

    - open world: ``evidence(observed_open(pen)).`` ``evidence(observed_open(paper)).``
      ``query(recognise_open(A)).``
    - closed world: ``evidence(observed_closed(o)).`` for every given object,
      ``evidence(untouched_closed(o)).`` for every other, ``evidence(sized_closed(m)).``
      for their number ``m`` (the size term, when the KB has per-episode
      data; ``sized_closed_other`` for an ``m`` no episode showed),
      ``query(recognise_closed(A)).``

    ``action(A)`` and ``observed(O)`` are the untempered generative model
    (``P(a)``, and ``involves(A, O)``: the probability that an episode of
    A involves O), for users who want plain ProbLog semantics.
    """
    check_is_fitted(kb)
    actions = problog_atoms(kb.actions)
    objects = problog_atoms(kb.objects)
    trained = np.isfinite(kb.action_log_prior_)
    temperatures = kb.temperatures_
    lines = [
        "% semkg knowledge base as a ProbLog program.",
        (
            f"% rule: {kb.decision_rule.value}; prior: {kb.prior_name}; "
            f"episodes: {kb.n_episodes_}; action prior: {kb.action_prior}; "
            f"temperatures (names): open {temperatures.names_open!r}, "
            f"closed {temperatures.names_closed!r}"
        ),
        "% requires(A, O): posterior mean of the involvement rate of object O in action A.",
        "% Queries: objects for an action   query(requires(cut_the_apple, O)).",
        "%          actions for objects      evidence(observed_open(pen)). "
        "query(recognise_open(A)).",
        "",
        "% Prior over actions (exactly one action happens), and the objects it involves.",
        _choice("action", actions, kb.action_log_prior_, trained, 1.0),
        "observed(O) :- action(A), involves(A, O).",
        "required_object(A, O) :- level(A, O, required).",
        "optional_object(A, O) :- level(A, O, optional).",
        "",
        "% Calibrated recognition, open and closed world (tempered probabilities).",
        _choice("recognise_open", actions, kb.action_log_prior_, trained, temperatures.names_open),
        "observed_open(O) :- recognise_open(A), involves_open(A, O).",
        _choice(
            "recognise_closed", actions, kb.action_log_prior_, trained, temperatures.names_closed
        ),
        "observed_closed(O) :- recognise_closed(A), involves_closed(A, O).",
        "untouched_closed(O) :- recognise_closed(A), not_involved_closed(A, O).",
        *_size_rules(kb, actions, trained),
        "",
    ]
    mean = kb.mean_.tolist()
    labels = kb.labels_.tolist()
    log_involved = np.log(kb.involvement_probability_)
    log_not = np.log1p(-kb.involvement_probability_)
    tables = (
        ("requires", np.asarray(mean)),
        ("involves", kb.involvement_probability_),
        ("involves_open", _tempered(log_involved, temperatures.names_open, trained)),
        ("involves_closed", _tempered(log_involved, temperatures.names_closed, trained)),
        ("not_involved_closed", _tempered(log_not, temperatures.names_closed, trained)),
    )
    for predicate, table in tables:
        values = table.tolist()
        for i, a in enumerate(actions):
            for j, o in enumerate(objects):
                lines.append(f"{_probability(values[i][j])}::{predicate}({a}, {o}).")
        lines.append("")
    for i, a in enumerate(actions):
        for j, o in enumerate(objects):
            lines.append(f"level({a}, {o}, {LABELS[labels[i][j]].value}).")
    lines.append("")
    for atom, name in [
        *zip(actions, kb.actions, strict=False),
        *zip(objects, kb.objects, strict=False),
    ]:
        lines.append(f"name({atom}, {_quote(name)}).")
    return "\n".join(lines) + "\n"


def _size_rules(kb: KnowledgeBase, actions: list[str], trained: NDArray[np.bool_]) -> list[str]:
    """The closed world's size term (see :class:`semkg.recognition.SizeModel`):
    ``evidence(sized_closed(M)).`` for M given objects, or
    ``evidence(sized_closed_other).`` when no episode involved that many."""
    sizes = kb.size_model_
    if sizes is None:
        return []
    temperature = kb.temperatures_.names_closed
    lines = [
        "sized_closed(M) :- recognise_closed(A), size_closed(A, M).",
        "sized_closed_other :- recognise_closed(A), size_other_closed(A).",
    ]
    table = _tempered(sizes.correction, temperature, trained).tolist()
    for i, a in enumerate(actions):
        for m, value in enumerate(table[i]):
            lines.append(f"{_probability(value)}::size_closed({a}, {m}).")
    other = _tempered(sizes.beyond[:, None], temperature, trained)[:, 0].tolist()
    for a, value in zip(actions, other, strict=False):
        lines.append(f"{_probability(value)}::size_other_closed({a}).")
    return lines


def _tempered(
    log_p: NDArray[np.float64], temperature: float, trained: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """``p^(1/T)`` scaled per object so that its largest value over the actions
    with episodes is 1: a factor common to all actions cancels from the
    posterior, and the evidence keeps a probability ProbLog can represent."""
    tempered = log_p / temperature
    largest = np.max(np.where(trained[:, None], tempered, -np.inf), axis=0, keepdims=True)
    return np.asarray(np.exp(tempered - largest), np.float64)


def _choice(
    predicate: str,
    atoms: list[str],
    log_prior: NDArray[np.float64],
    trained: NDArray[np.bool_],
    temperature: float,
) -> str:
    """An annotated disjunction over the actions with probabilities
    proportional to ``P(a)^(1/T)`` (actions without episodes left out)."""
    tempered = np.where(trained, log_prior / temperature, -np.inf)
    probability = np.exp(tempered - special.logsumexp(tempered))
    choices = [
        f"{_probability(p)}::{predicate}({a})"
        for a, p, keep in zip(atoms, probability.tolist(), trained.tolist(), strict=False)
        if keep
    ]
    return "; ".join(choices) + "."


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
    imports: Sequence[str] = (),
    ontology_dir: str | os.PathLike[str] | None = None,
) -> Path:
    """Export a KB to one of :class:`ExportFormat`.

    *align*, *imports* and *ontology_dir* are those of
    :func:`semkg.owl.write_owl` (target ``owl`` only).

    Raises
    ------
    ParameterError
        For an unknown target or import.
    """
    try:
        target = ExportFormat(to)
    except ValueError:
        raise ParameterError(
            f"unknown export target {to!r}; "
            f"expected one of {', '.join(f.value for f in ExportFormat)}"
        ) from None
    if target is ExportFormat.OWL:
        return write_owl(
            kb, path, base=base, align=align, imports=imports, ontology_dir=ontology_dir
        )
    if target is ExportFormat.PROBLOG:
        return write_problog(kb, path)
    return write_kb(kb, path, format=_RDF_FORMATS[target], base=base)
