r"""Involvement types: which combination of the three criteria an object met.

An object in an episode has one of eight *involvement types*, the
three-digit code of the episodes table (in hand, moved, state changed):
``"000"`` (not involved), ``"100"`` (held only), ``"110"`` (picked up and
carried), ``"001"`` (its state changed), and so on. A knife when cutting
is ``"110"`` or ``"100"``, the apple ``"001"``: the types tell actions
apart where mere involvement does not.

Model
-----
Per pair, the probability of each type is the involvement rate's posterior
predictive ``p`` (see :mod:`semkg.hierarchy`) split over the seven
involved types by a Dirichlet-multinomial:

.. math::

    P(t \mid a, o) = p_{ao}\,\frac{n_{aot} + \gamma\, m_{ao}(t)}{k_{ao} + \gamma}
    \quad (t \ne 000), \qquad P(000 \mid a, o) = 1 - p_{ao},

with ``n_aot`` the episodes of type ``t`` and ``k_ao`` the involved ones. The
base distribution ``m_ao`` is the average of the action's and the object's
pooled type distributions (each smoothed towards the whole KB's), so a pair
with few involved episodes takes the types its action and its object
usually show. The concentration ``gamma`` is fitted by maximising the
Dirichlet-multinomial marginal likelihood of the observed type counts.

From a count table (no per-episode data) the joint types are unknown; the
split then assumes the three criteria independent given involvement, with
rates ``(k_c + 1/2) / (k_any + 1)``.

Examples
--------
>>> type_code((True, True, False)), parse_type("001")
('110', 1)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg.errors import ParameterError

__all__ = [
    "TYPE_CODES",
    "TypeModel",
    "base_distribution",
    "fit_type_model",
    "parse_observed",
    "parse_type",
    "sum_types",
    "type_code",
    "type_probabilities",
]

FloatArray = NDArray[np.float64]

#: The eight type codes, in index order: index = 4 in_hand + 2 moved + state_changed.
TYPE_CODES: tuple[str, ...] = tuple(f"{t:03b}" for t in range(8))

_FLAG_NAMES = ("in_hand", "moved", "state_changed")
# The concentration's search bounds; a fit from a start returns a bound exactly.
_LOG_GAMMA_BOUNDS = (np.log(1e-2), np.log(1e4))

# Where Newton's method on the concentration starts without a fit to similar counts.
_COLD_START = 1.0


def type_code(flags: tuple[bool, bool, bool]) -> str:
    """The three-digit code of (in hand, moved, state changed) flags."""
    return "".join("1" if f else "0" for f in flags)


def parse_type(value: str | Mapping[str, object] | tuple[bool, bool, bool]) -> int:
    """The type index of ``"110"``, ``{"in_hand": True, ...}`` or a flag triple.

    Raises
    ------
    ParameterError
        For anything else, naming the value.
    """
    if isinstance(value, str):
        text = value.strip()
        if len(text) == 3 and set(text) <= {"0", "1"}:
            return int(text, 2)
        raise ParameterError(
            f"involvement type must be three digits 0/1 (in hand, moved, state changed), "
            f"found {value!r}"
        )
    if isinstance(value, Mapping):
        unknown = set(value) - set(_FLAG_NAMES)
        if unknown:
            raise ParameterError(
                f"involvement flags take {', '.join(_FLAG_NAMES)}, found {sorted(unknown)!r}"
            )
        flags = []
        for name in _FLAG_NAMES:
            flag = value.get(name, False)
            if not isinstance(flag, (bool, np.bool_)) and flag not in (0, 1):
                raise ParameterError(
                    f"involvement flag {name} must be true or false, found {flag!r}"
                )
            flags.append(bool(flag))
        return 4 * flags[0] + 2 * flags[1] + flags[2]
    if isinstance(value, tuple) and len(value) == 3:
        return 4 * bool(value[0]) + 2 * bool(value[1]) + bool(value[2])
    raise ParameterError(f"not an involvement type: {value!r}")


def parse_observed(items: Sequence[str]) -> list[str] | dict[str, str | None]:
    """Command-line or URL observations: ``["knife:110", "apple:001", "board"]``.

    A trailing ``:`` and three 0/1 digits gives the involvement type; other
    items are names (a name may itself contain ``:``). Without any type the
    names are returned as a list, else a mapping with ``None`` for the
    untyped ones.

    Examples
    --------
    >>> parse_observed(["knife:110", "board"])
    {'knife': '110', 'board': None}
    >>> parse_observed(["pen", "paper"])
    ['pen', 'paper']
    """
    typed: dict[str, str | None] = {}
    for item in items:
        name, sep, code = item.rpartition(":")
        if sep and len(code) == 3 and set(code) <= {"0", "1"} and name:
            typed[name] = code
        else:
            typed[item] = None
    if all(v is None for v in typed.values()):
        return list(typed)
    return typed


@dataclass(frozen=True, eq=False)
class TypeModel:
    """How an involved pair splits over the seven involved types.

    Attributes
    ----------
    base
        ``(A, O, 8)`` base distribution ``m_ao`` (zero at type ``000``).
    concentration
        ``gamma``. (From count tables, where the types were not observed
        jointly, there is no model and the independence split is used.)
    """

    base: FloatArray
    concentration: float


def sum_types(type_counts: NDArray[Any], types: Sequence[int] = range(8)) -> NDArray[Any]:
    """``(A, O)`` sum of the given type columns of ``(..., 8)`` counts.

    The columns are added one after the other: for whole counts, the very
    numbers ``type_counts[..., types].sum(axis=-1)`` gives (any order sums
    whole numbers exactly), several times faster than a reduction over an
    axis of eight.
    """
    columns = list(types)
    out = np.array(type_counts[..., columns[0]], copy=True)
    for t in columns[1:]:
        out += type_counts[..., t]
    return out


def _smoothed(pooled: FloatArray, overall: FloatArray) -> FloatArray:
    """Pooled type counts of each action or object as a distribution, smoothed
    towards *overall* with one pseudo-episode."""
    smoothed: FloatArray = (pooled + overall) / (pooled.sum(axis=-1, keepdims=True) + 1.0)
    return smoothed


@dataclass(frozen=True, eq=False)
class _BaseFactors:
    """The base distribution ``m_ao`` as its two halves: ``(m_a + m_o) / 2``.

    Each pair's numbers are computed from the halves where they are needed
    (the same sum and halving of the same two numbers: the same values
    wherever they are made), so a fit that reads few pairs never makes the
    ``(A, O, 8)`` table.

    Attributes
    ----------
    by_action, by_object
        ``(A, 8)`` and ``(O, 8)`` smoothed pooled type distributions.
    """

    by_action: FloatArray
    by_object: FloatArray

    def full(self) -> FloatArray:
        """``(A, O, 8)`` the whole base distribution."""
        out = np.add(self.by_action[:, None, :], self.by_object[None])
        out *= 0.5
        return np.asarray(out, np.float64)

    def pairs(self, rows: NDArray[np.intp], cols: NDArray[np.intp]) -> FloatArray:
        """``(len(rows), 8)`` the base distribution of the pairs ``(rows[i], cols[i])``."""
        out = np.add(self.by_action[rows], self.by_object[cols])
        out *= 0.5
        return np.asarray(out, np.float64)

    def columns(self, obj: NDArray[np.intp], kind: NDArray[np.intp]) -> FloatArray:
        """``(A, len(obj))`` base probability of type ``kind[i]`` for object ``obj[i]``."""
        out = np.add(self.by_action[:, kind], self.by_object[obj, kind])
        out *= 0.5
        return np.asarray(out, np.float64)


def _base_factors(type_counts: NDArray[np.integer] | FloatArray) -> _BaseFactors:
    """The :class:`_BaseFactors` of :func:`base_distribution`.

    Whole counts are pooled as integers (exact in any order, so the same
    numbers as pooling them as floats) without a float copy of the table.
    """
    if np.issubdtype(np.asarray(type_counts).dtype, np.integer):
        whole = np.asarray(type_counts, np.int64)
        # einsum sums over the objects several times faster than sum(axis=1).
        by_action = np.einsum("aot->at", whole).astype(np.float64)
        by_object = whole.sum(axis=0).astype(np.float64)
        by_action[:, 0] = 0.0
        by_object[:, 0] = 0.0
        total = by_object.sum(axis=0)
    else:
        counts = np.array(type_counts, np.float64)
        counts[..., 0] = 0.0
        by_action = counts.sum(axis=1)
        by_object = counts.sum(axis=0)
        total = counts.sum(axis=(0, 1))
    overall = (total + 1.0) / (total.sum() + 7.0)
    overall[0] = 0.0
    return _BaseFactors(_smoothed(by_action, overall), _smoothed(by_object, overall))


def base_distribution(type_counts: NDArray[np.integer] | FloatArray) -> FloatArray:
    """``(A, O, 8)`` base distribution ``m_ao``: the mean of the action's and
    the object's pooled type distributions, each smoothed towards the KB's."""
    return _base_factors(type_counts).full()


def fit_type_model(
    type_counts: NDArray[np.integer] | FloatArray, *, start: float | None = None
) -> TypeModel:
    """Fit the base distributions and concentration to ``(A, O, 8)`` type counts.

    Parameters
    ----------
    type_counts
        Episodes per pair and involvement type.
    start
        A concentration fitted to similar counts (a cross-validation fold
        of them), where Newton's method on ``log gamma`` starts (default:
        1): it reaches the maximum in a few steps, to about 1e-10; a
        maximum at a bound of the search is that bound (1e-2 or 1e4)
        exactly. Where Newton's method cannot decide, a bounded search of
        the likelihood does (to within 1e-6 in ``log gamma``).
    """
    factors, gamma = _fit_type_factors(type_counts, start=start)
    return TypeModel(factors.full(), gamma)


def _fit_type_factors(
    type_counts: NDArray[np.integer] | FloatArray,
    *,
    start: float | None = None,
    involved: NDArray[np.integer] | None = None,
) -> tuple[_BaseFactors, float]:
    """:func:`fit_type_model` as the base distribution's halves and the
    concentration (the base of the pairs with involved episodes only is made).

    *involved* is ``sum_types(type_counts, range(1, 8))`` of whole counts,
    when already made.
    """
    factors = _base_factors(type_counts)
    counts: NDArray[Any]
    total: NDArray[Any]
    if np.issubdtype(np.asarray(type_counts).dtype, np.integer):
        # Whole counts: summed as integers, the float reduction's numbers.
        counts = np.asarray(type_counts)
        total = sum_types(counts, range(1, 8)) if involved is None else involved
    else:
        counts = np.array(type_counts, np.float64)
        counts[..., 0] = 0.0
        total = counts.sum(axis=-1)
    rows, cols = np.nonzero(total > 0)
    if rows.size == 0:
        return factors, 1.0
    n = counts[rows, cols, 1:].astype(np.float64)
    m = factors.pairs(rows, cols)[:, 1:]
    k = total[rows, cols].astype(np.float64)
    # A type a pair never showed adds gammaln(g m) - gammaln(g m), exactly 0:
    # only the types shown are computed, the sums are the same numbers.
    shown = n > 0
    n_shown, m_shown = n[shown], m[shown]
    # Newton's method first, from the start given or from 1; where it cannot
    # decide, the bounded search of the likelihood itself.
    gamma = _newton_concentration(k, n_shown, m_shown, _COLD_START if start is None else start)
    if gamma is not None:
        return factors, gamma
    terms = np.zeros(n.shape)

    def negative_loglik(log_gamma: float) -> float:
        g = np.exp(log_gamma)
        value = special.gammaln(g) - special.gammaln(k + g)
        terms[shown] = special.gammaln(n_shown + g * m_shown) - special.gammaln(g * m_shown)
        value = value + terms.sum(axis=1)
        return float(-value.sum())

    from scipy import optimize  # only when fitting: keeps it off the query path

    result = optimize.minimize_scalar(
        negative_loglik, bounds=_LOG_GAMMA_BOUNDS, method="bounded", options={"xatol": 1e-6}
    )
    return factors, float(np.exp(result.x))


def _newton_concentration(
    k: FloatArray, n_shown: FloatArray, m_shown: FloatArray, start: float, steps: int = 12
) -> float | None:
    """The Dirichlet-multinomial concentration by Newton's method on ``log gamma``
    from *start*, or a bound where the likelihood rises towards it from
    *start* on; ``None`` where Newton's model has no maximum or a step
    leaves the bounds (the bounded search then decides)."""
    low, high = _LOG_GAMMA_BOUNDS
    if not start > 0:
        return None
    # The pairs' terms depend on k alone: once per distinct k.
    distinct, times = np.unique(k, return_counts=True)
    weights = times.astype(np.float64)

    def slope(log_gamma: float) -> float:
        """Derivative of the log likelihood along log gamma."""
        g = float(np.exp(log_gamma))
        x = g * m_shown
        first = float(
            weights @ (special.digamma(g) - special.digamma(distinct + g))
            + m_shown @ (special.digamma(n_shown + x) - special.digamma(x))
        )
        return g * first

    def curvature(log_gamma: float, slope_here: float) -> float:
        """Second derivative of the log likelihood along log gamma."""
        g = float(np.exp(log_gamma))
        x = g * m_shown
        second = float(
            weights @ (special.polygamma(1, g) - special.polygamma(1, distinct + g))
            + (m_shown * m_shown) @ (special.polygamma(1, n_shown + x) - special.polygamma(1, x))
        )
        return slope_here + g * g * second

    log_gamma = float(np.clip(np.log(start), low, high))
    here = slope(log_gamma)
    # Falling from the lower bound through the start, or rising through the
    # start to the upper bound: the maximum is that bound.
    if here < 0.0 and slope(low) < 0.0:
        return 1e-2
    if here > 0.0 and slope(high) > 0.0:
        return 1e4
    for _ in range(steps):
        bend = curvature(log_gamma, here)
        if not bend < 0.0:
            return None
        step = -here / bend
        log_gamma += step
        if not low <= log_gamma <= high:
            return None
        if abs(step) < 1e-10:
            return float(np.exp(log_gamma))
        here = slope(log_gamma)
    return None


def type_probabilities(
    involvement: FloatArray,
    involved: NDArray[np.integer],
    type_counts: NDArray[np.integer] | None,
    model: TypeModel | None,
    criteria: NDArray[np.integer] | None = None,
) -> FloatArray:
    """``(A, O, 8)`` predictive probability of each involvement type.

    Parameters
    ----------
    involvement
        ``(A, O)`` predictive involvement probability ``p``.
    involved
        ``(A, O)`` involved episodes ``k``.
    type_counts, model
        ``(A, O, 8)`` observed type counts and the fitted :class:`TypeModel`;
        both ``None`` for a count table, which then needs *criteria*.
    criteria
        ``(A, O, 3)`` criterion counts, for the independence split.
    """
    if type_counts is not None and model is not None:
        # In place on a fresh copy: the numbers of (counts + gamma base) / (k + gamma)
        # times p, with two (A, O, 8) temporaries fewer.
        result = np.array(type_counts, np.float64)
        result[..., 0] = 0.0
        gamma = model.concentration
        result += gamma * model.base
        result /= involved[..., None] + gamma
        result *= involvement[..., None]
        result[..., 0] = 1.0 - involvement
        return result
    if criteria is None:
        raise ParameterError("type probabilities need type counts or criterion counts")
    rates = (np.asarray(criteria, np.float64) + 0.5) / (involved[..., None] + 1.0)
    bits = np.array([[(t >> (2 - c)) & 1 for c in range(3)] for t in range(8)], bool)
    split = np.ones(involvement.shape + (8,))
    for c in range(3):
        r = rates[..., c : c + 1]
        split = split * np.where(bits[:, c], r, 1.0 - r)
    split[..., 0] = 0.0
    split = split / split.sum(axis=-1, keepdims=True)
    result = involvement[..., None] * split
    result[..., 0] = 1.0 - involvement
    return np.asarray(result, np.float64)


@dataclass(frozen=True, eq=False)
class _TypeTable:
    """:func:`type_probabilities` of a fitted type model, computed whole or a
    few columns at a time.

    A column is the same arithmetic on the same numbers as the whole
    table's (every step is elementwise), so a scorer that reads the types
    of few objects reads the numbers of the whole table without making it.

    Attributes
    ----------
    involvement, involved, type_counts
        As :func:`type_probabilities` takes them.
    factors, concentration
        The type model: its base distribution's halves and ``gamma``.
    """

    involvement: FloatArray
    involved: NDArray[np.integer]
    type_counts: NDArray[np.integer]
    factors: _BaseFactors
    concentration: float

    def __call__(self) -> FloatArray:
        """``(A, O, 8)`` the whole table."""
        model = TypeModel(self.factors.full(), self.concentration)
        return type_probabilities(self.involvement, self.involved, self.type_counts, model)

    def columns(self, flat: NDArray[np.intp]) -> FloatArray:
        """``(A, len(flat))`` the table's columns ``flat = 8 object + type``
        (of its ``(A, O * 8)`` view)."""
        obj, kind = np.divmod(np.asarray(flat, np.intp), 8)
        none = kind == 0
        counts = self.type_counts[:, obj, kind].astype(np.float64)
        counts[:, none] = 0.0
        gamma = self.concentration
        split = (counts + gamma * self.factors.columns(obj, kind)) / (self.involved[:, obj] + gamma)
        result = self.involvement[:, obj] * split
        result[:, none] = 1.0 - self.involvement[:, obj[none]]
        return np.asarray(result, np.float64)
