r"""The hierarchical (empirical-Bayes) prior on involvement rates.

A pair seen in few or no episodes should borrow strength from the rest of
the knowledge base instead of sitting at a flat prior's mean of 0.5. The
model treats each pair's involvement rate as drawn from a Beta distribution
whose mean depends on the action and on the object:

.. math::

    \theta_{ao} \sim \mathrm{Beta}(\kappa\,\mu_{ao},\ \kappa\,(1 - \mu_{ao})),
    \qquad \operatorname{logit} \mu_{ao} = c + u_a + v_o

with one intercept ``c``, an effect ``u_a`` per action, an effect ``v_o``
per object and one concentration ``kappa``. These hyper-parameters are
fitted by maximising the beta-binomial marginal likelihood of the observed
counts over every pair with at least one episode, with a weak Gaussian
penalty (standard deviation :data:`EFFECT_SCALE` on the logit scale) on the
effects, which keeps them finite for an action or object whose objects are
all (or never) involved. The fitted Beta is then each pair's prior: the
posterior is ``Beta(kappa mu + k, kappa (1 - mu) + n - k)``, conjugate as
before, so pooling episodes still only adds counts.

An object never seen with an action therefore gets a rate near what that
action does with objects in general and what the object does with actions
in general, with the spread the data shows between pairs.

Counts can also be given as the pairs with evidence only
(:func:`fit_hierarchical_prior_pairs`, for sparse knowledge bases): the fit
never builds an ``(A, O)`` array, and :meth:`HierarchicalPrior.pair_alpha`
and :meth:`HierarchicalPrior.pair_beta` give the prior of chosen pairs.

Examples
--------
>>> import numpy as np
>>> k = np.array([[9, 0, 1], [0, 8, 0]]); n = np.array([[10, 10, 10], [10, 10, 0]])
>>> prior = fit_hierarchical_prior(k, n)
>>> bool(prior.mean()[1, 2] < 0.5)      # never observed, yet not 0.5
True
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray
from scipy import special
from threadpoolctl import ThreadpoolController, threadpool_limits

__all__ = [
    "EFFECT_SCALE",
    "HierarchicalPrior",
    "fit_hierarchical_prior",
    "fit_hierarchical_prior_pairs",
]

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]

#: Standard deviation of the Gaussian penalty on action and object effects (logit scale).
EFFECT_SCALE = 2.0

# The concentration is searched on a log scale within these bounds: below,
# the Beta is a pair of spikes at 0 and 1; above, pairs cannot differ.
_LOG_KAPPA_BOUNDS = (np.log(0.05), np.log(1e4))

# Both Beta parameters stay strictly positive in floating point.
_MEAN_CLIP = 1e-12

# A count up to this many episodes enters the likelihood as a finite sum of
# logarithms (a running product, one multiplication per episode); a larger
# one through gammaln and digamma, which cost about as much as 20 products.
_PRODUCT_TERMS = 16

# The concentration's own terms are grouped by distinct n: up to this n they
# are running sums over 0..n-1, beyond it gammaln and digamma differences.
_KAPPA_SUM_TERMS = 4096

# Pairs go through the likelihood in blocks of this many, whose work arrays
# stay in the processor's cache: at 10^7 pairs, whole-array steps wait on memory.
_BLOCK = 1 << 15

# Newton's method from a given start: at most this many steps (each one
# evaluation of the likelihood and its Hessian) before L-BFGS takes over, and
# only while the Hessian's dense block of action x object effects is small.
_NEWTON_STEPS = 12
_NEWTON_HALVINGS = 4
# The multiples of the Hessian's diagonal a damped step adds, in turn.
_NEWTON_DAMPING = (1e-3, 1e-2, 1e-1, 1.0, 10.0)
_NEWTON_CELLS = 1 << 22
# A step's Schur complement costs about A^2 x O multiplications: beyond this
# many, L-BFGS's passes over the pairs are cheaper (measured on synthetic
# tables: even at 2.5e8, slower from 4e8 on; 1.7x slower at 4,000 x 1,000).
_NEWTON_WORK = 1 << 27

# The start shrinks each empirical effect by pairs / (pairs + 1 / (this x
# the penalty's precision)): 4 pairs at the default effect scale.
_START_SHRINKAGE = 1.0


@dataclass(frozen=True, eq=False)
class HierarchicalPrior:
    """Fitted hyper-parameters of the hierarchical Beta prior.

    Attributes
    ----------
    intercept
        ``c``, the logit of the typical involvement rate.
    action_effects, object_effects
        ``(A,)`` and ``(O,)`` logit offsets ``u_a`` and ``v_o``.
    concentration
        ``kappa``, the prior's number of pseudo-episodes.
    """

    intercept: float
    action_effects: FloatArray
    object_effects: FloatArray
    concentration: float

    def mean(self) -> FloatArray:
        """``(A, O)`` prior mean ``mu`` of every pair's rate."""
        logit = self.intercept + self.action_effects[:, None] + self.object_effects[None, :]
        return np.asarray(special.expit(logit), np.float64)

    def alpha(self) -> FloatArray:
        """``(A, O)`` first Beta parameter of every pair's prior."""
        return self.concentration * self.mean()

    def beta(self) -> FloatArray:
        """``(A, O)`` second Beta parameter of every pair's prior."""
        return self.concentration * (1.0 - self.mean())

    def pair_mean(
        self, action_index: NDArray[np.integer], object_index: NDArray[np.integer]
    ) -> FloatArray:
        """Prior mean ``mu`` of the pairs ``(action_index[i], object_index[i])``.

        Parameters
        ----------
        action_index, object_index
            Integer arrays of the same shape: positions in
            :attr:`action_effects` and :attr:`object_effects`.

        Returns
        -------
        numpy.ndarray
            One mean per pair, of that shape; the same numbers as
            :meth:`mean` at those positions.
        """
        logit = (
            self.intercept + self.action_effects[action_index] + self.object_effects[object_index]
        )
        return np.asarray(special.expit(logit), np.float64)

    def pair_alpha(
        self, action_index: NDArray[np.integer], object_index: NDArray[np.integer]
    ) -> FloatArray:
        """First Beta parameter of the given pairs (see :meth:`pair_mean`)."""
        return self.concentration * self.pair_mean(action_index, object_index)

    def pair_beta(
        self, action_index: NDArray[np.integer], object_index: NDArray[np.integer]
    ) -> FloatArray:
        """Second Beta parameter of the given pairs (see :meth:`pair_mean`)."""
        return self.concentration * (1.0 - self.pair_mean(action_index, object_index))

    def equals(self, other: HierarchicalPrior) -> bool:
        """True when both priors have exactly the same hyper-parameters."""
        return (
            self.intercept == other.intercept
            and self.concentration == other.concentration
            and np.array_equal(self.action_effects, other.action_effects)
            and np.array_equal(self.object_effects, other.object_effects)
        )


@dataclass(frozen=True)
class _Side:
    r"""One side of the beta-binomial likelihood, over the pairs it concerns.

    A pair contributes :math:`\log\Gamma(x + m) - \log\Gamma(x)` with
    ``x = a, m = k`` on one side and ``x = b, m = n - k`` on the other; a
    pair with ``m == 0`` contributes nothing to that side and is left out of
    it. The side's pairs are in decreasing order of ``m``, with first those
    whose ``m`` is above :data:`_PRODUCT_TERMS` (or not a whole number),
    in their given order within the same ``m``.

    Attributes
    ----------
    is_a
        True for the ``a, k`` side, False for the ``b, n - k`` side.
    rows, cols
        Action and object position of each of the side's pairs.
    large
        ``m`` of the first ``large.size`` pairs, summed with gammaln.
    ends
        ``ends[i - 1]``: number of pairs with ``m > i``, for ``i = 1, 2, ...``
        while that is above ``large.size``.
    """

    is_a: bool
    rows: IndexArray
    cols: IndexArray
    large: FloatArray
    ends: tuple[int, ...]

    @property
    def size(self) -> int:
        """Number of the side's pairs."""
        return self.rows.size


def _side(is_a: bool, rows: IndexArray, cols: IndexArray, m: FloatArray) -> _Side:
    """The :class:`_Side` of counts ``m`` (0 for pairs not on it)."""
    on = np.flatnonzero(m > 0)
    m, rows, cols = m[on], rows[on], cols[on]
    # Whole counts up to _PRODUCT_TERMS as themselves, the others above.
    product = (m == np.floor(m)) & (m <= _PRODUCT_TERMS)
    key = np.where(product, m, _PRODUCT_TERMS + 1.0).astype(np.intp)
    # A stable sort of small integers: a radix sort, linear in the pairs.
    order = np.argsort((_PRODUCT_TERMS + 1 - key).astype(np.int16), kind="stable")
    m = m[order]
    # above[i]: number of pairs with key > i.
    above = m.size - np.cumsum(np.bincount(key, minlength=_PRODUCT_TERMS + 2))
    large = int(above[_PRODUCT_TERMS])
    ends = tuple(int(end) for end in above[1:_PRODUCT_TERMS] if end > large)
    return _Side(
        is_a,
        np.ascontiguousarray(rows[order], np.intp),
        np.ascontiguousarray(cols[order], np.intp),
        np.ascontiguousarray(m[:large]),
        ends,
    )


class _Work:
    """Work space for one block of pairs, allocated once per fit: the
    search evaluates the likelihood hundreds of times."""

    def __init__(self, size: int) -> None:
        self.mu, self.x, self.weight, self.deriv, self.prod, self.step = (
            np.empty(size) for _ in range(6)
        )


def _side_terms(
    side: _Side,
    c: float,
    u: FloatArray,
    v: FloatArray,
    kappa: float,
    d_u: FloatArray,
    d_v: FloatArray,
    work: _Work,
    first: FloatArray | None = None,
    means: FloatArray | None = None,
) -> tuple[float, float]:
    r"""One side's part of the log likelihood and of its gradient.

    Returns the sum over the side's pairs of
    :math:`\log\Gamma(x + m) - \log\Gamma(x)` and of ``x D`` with
    :math:`D = \psi(x + m) - \psi(x)` (its part of the derivative along
    ``log kappa``), and adds each pair's ``+-kappa mu (1 - mu) D`` (along
    its logit) into ``d_u`` and ``d_v``. The pairs go in blocks that stay
    in the processor's cache through every step. When *first* is given,
    each pair's ``D`` is written into it (in the side's order), for the
    Hessian of :meth:`_Likelihood.newton_step`, and into *means* each
    pair's ``mu``, which that Hessian reads too.
    """
    value = x_deriv = 0.0
    large = side.large.size
    for start in range(0, side.size, _BLOCK):
        stop = min(start + _BLOCK, side.size)
        size = stop - start
        rows, cols = side.rows[start:stop], side.cols[start:stop]
        mu, x, weight = work.mu[:size], work.x[:size], work.weight[:size]
        deriv, prod, step = work.deriv[:size], work.prod[:size], work.step[:size]
        # mu = expit(c + u_a + v_o) = 1 / (1 + exp(-eta)), in place.
        np.take(u, rows, out=mu)
        mu += np.take(v, cols, out=x)
        mu += c
        _clipped_expit(mu)
        if means is not None:
            means[start:stop] = mu
        # x = kappa mu (a) or kappa (1 - mu) (b); weight = kappa mu (1 - mu).
        np.subtract(1.0, mu, out=weight)
        if side.is_a:
            np.multiply(mu, kappa, out=x)
            weight *= x
        else:
            np.multiply(weight, kappa, out=x)
            np.multiply(mu, x, out=weight)
        # The pairs with m above _PRODUCT_TERMS: the special functions, per
        # pair before summing (their values are large and close to each other).
        head = min(max(large - start, 0), size)
        if head:
            counts = side.large[start : start + head]
            shifted = np.add(x[:head], counts, out=step[:head])
            lgamma = special.gammaln(shifted)
            lgamma -= special.gammaln(x[:head])
            value += float(lgamma.sum())
            special.digamma(shifted, out=deriv[:head])
            deriv[:head] -= special.digamma(x[:head])
        # A whole m: Gamma(x + m) / Gamma(x) = x (x + 1) ... (x + m - 1) =: P
        # and psi(x + m) - psi(x) = sum 1 / (x + i) = P' / P. Step i takes the
        # pairs with m > i, a prefix in this order; every term is positive,
        # so neither rounds worse than a few units in the last place.
        if head < size:
            tail, p, d = x[head:], prod[head:], deriv[head:]
            np.copyto(p, tail)
            d.fill(1.0)
            for i, end in enumerate(side.ends, start=1):
                e = min(end - start, size) - head
                if e <= 0:
                    break
                t, de, pe = step[:e], d[:e], p[:e]
                np.add(tail[:e], float(i), out=t)
                np.multiply(de, t, out=de)
                de += pe
                pe *= t
            np.divide(d, p, out=d)
            value += float(np.log(p, out=p).sum())
        x_deriv += float(x @ deriv)
        if first is not None:
            first[start:stop] = deriv
        deriv *= weight
        if not side.is_a:
            np.negative(deriv, out=deriv)
        np.add.at(d_u, rows, deriv)
        np.add.at(d_v, cols, deriv)
    return value, x_deriv


def _clipped_expit(eta: FloatArray) -> None:
    """``mu = 1 / (1 + exp(-eta))`` in place, kept inside the clip the
    likelihood and its Hessian both use (no temporary array)."""
    np.negative(eta, out=eta)
    np.exp(eta, out=eta)
    eta += 1.0
    np.divide(1.0, eta, out=eta)
    np.clip(eta, _MEAN_CLIP, 1.0 - _MEAN_CLIP, out=eta)


def _trigamma(z: FloatArray) -> FloatArray:
    """psi'(z) for ``z > 0``, to about 10 significant digits (for Newton's
    Hessian, which needs no more): the recurrence up to ``z >= 8``, then
    the asymptotic series."""
    z = np.asarray(z, np.float64)
    small = z < 8.0
    near = None
    if np.any(small):
        # The recurrence's terms for every z, then picked: whole-array passes
        # cost less than gathering the small arguments and scattering back.
        near = np.zeros(z.shape)
        term = np.empty(z.shape)
        for i in range(8):
            np.add(z, float(i), out=term)
            np.multiply(term, term, out=term)
            np.divide(1.0, term, out=term)
            near += term
        z = np.where(small, z + 8.0, z)
    r = 1.0 / z
    r2 = r * r
    total = r + 0.5 * r2 + r * r2 * (1.0 / 6.0 - r2 * (1.0 / 30.0 - r2 * (1.0 / 42.0 - r2 / 30.0)))
    if near is not None:
        total = np.where(small, near + total, total)
    return total


def _side_second(side: _Side, x: FloatArray) -> FloatArray:
    """Each of the side's pairs' psi'(x + m) - psi'(x), the derivative of its
    ``D`` (see :func:`_side_terms`): a sum of ``-1 / (x + i)^2`` for a whole
    ``m`` up to :data:`_PRODUCT_TERMS`, trigamma functions above."""
    second = np.empty(side.size)
    large = side.large.size
    if large:
        head = x[:large]
        second[:large] = _trigamma(head + side.large) - _trigamma(head)
    if large < side.size:
        tail = x[large:]
        acc = 1.0 / (tail * tail)
        for i, end in enumerate(side.ends, start=1):
            shifted = tail[: end - large] + float(i)
            acc[: end - large] += 1.0 / (shifted * shifted)
        np.negative(acc, out=second[large:])
    return second


class _Likelihood:
    """The penalised beta-binomial log marginal likelihood of pairs' counts
    and its gradient, as a function of ``x = (c, u, v, log kappa)``.

    Parameters
    ----------
    action, object_
        Each pair's action and object positions (1-D).
    involved, episodes
        Each pair's ``k`` and ``n``, ``n > 0``.
    shape
        ``(A, O)``.
    effect_scale
        Standard deviation of the Gaussian penalty on the effects.
    """

    def __init__(
        self,
        action: IndexArray,
        object_: IndexArray,
        involved: FloatArray,
        episodes: FloatArray,
        shape: tuple[int, int],
        effect_scale: float,
    ) -> None:
        self.shape = shape
        self.inv_var = 1.0 / effect_scale**2
        k, n = involved, episodes
        self.sides = (
            _side(True, action, object_, k),
            _side(False, action, object_, n - k),
        )
        # The concentration's terms: log Gamma(n + kappa) - log Gamma(kappa)
        # and its derivative, once per distinct n.
        whole = (n == np.floor(n)) & (n <= _KAPPA_SUM_TERMS)
        times = np.bincount(n[whole].astype(np.intp))
        self.n_summed = np.flatnonzero(times).astype(np.intp)
        self.n_summed_times = times[self.n_summed].astype(np.float64)
        distinct, times = np.unique(n[~whole], return_counts=True)
        self.n_other = distinct
        self.n_other_times = times.astype(np.float64)
        self.n_steps = np.arange(int(self.n_summed.max()) if self.n_summed.size else 0, dtype=float)
        self.size = n.size
        # Each side's pairs as cells of the (A, O) table, for Newton's Hessian.
        self._cells = tuple(side.rows * shape[1] + side.cols for side in self.sides)
        # The last undamped Newton system (see chord_step).
        self._system: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None
        self._work = _Work(min(_BLOCK, max(side.size for side in self.sides)))
        # Each side's mu at the point of the last evaluation that gave the
        # firsts (see __call__), where Newton's Hessian is taken next.
        self._means = tuple(np.empty(side.size) for side in self.sides)
        self._kappa_last: tuple[float, tuple[float, float]] | None = None

    def _kappa_terms(self, kappa: float) -> tuple[float, float]:
        """Sum over pairs of log Gamma(n + kappa) - log Gamma(kappa) and of
        its derivative psi(n + kappa) - psi(kappa) (kept for the last kappa:
        Newton's Hessian is taken where the likelihood was just evaluated)."""
        if self._kappa_last is not None and self._kappa_last[0] == kappa:
            return self._kappa_last[1]
        value = derivative = 0.0
        if self.n_summed.size:
            shifted = kappa + self.n_steps
            logs = np.cumsum(np.log(shifted))
            inverses = np.cumsum(1.0 / shifted)
            at = self.n_summed - 1
            value += float(self.n_summed_times @ logs[at])
            derivative += float(self.n_summed_times @ inverses[at])
        if self.n_other.size:
            shifted = self.n_other + kappa
            value += float(self.n_other_times @ (special.gammaln(shifted) - special.gammaln(kappa)))
            derivative += float(
                self.n_other_times @ (special.digamma(shifted) - special.digamma(kappa))
            )
        self._kappa_last = (kappa, (value, derivative))
        return value, derivative

    def _kappa_curvature(self, kappa: float) -> float:
        """Sum over pairs of psi'(n + kappa) - psi'(kappa) (the second
        derivative of :meth:`_kappa_terms`' first sum)."""
        total = 0.0
        if self.n_summed.size:
            squares = np.cumsum(1.0 / (kappa + self.n_steps) ** 2)
            total -= float(self.n_summed_times @ squares[self.n_summed - 1])
        if self.n_other.size:
            total += float(
                self.n_other_times @ (_trigamma(self.n_other + kappa) - _trigamma(np.array(kappa)))
            )
        return total

    def newton_step(
        self, x: FloatArray, grad: FloatArray, firsts: tuple[FloatArray, FloatArray]
    ) -> tuple[FloatArray, float, bool] | None:
        """Newton's step towards the maximum from ``x`` and its decrement.

        *grad* and *firsts* are what :meth:`__call__` gave at ``x``, its
        last call with *firsts* (which also kept each pair's ``mu``). The
        Hessian is exact but for the trigamma function's last digits
        (:func:`_trigamma`); its ``(A, O)`` block between action and object
        effects is dense, the objects' own block diagonal, so the step
        solves a system of the actions only (a Schur complement). Returns
        ``(step, grad @ step, damped)``: where the Hessian is not negative
        definite (far from a maximum), *damped* and the step of the Hessian
        with a multiple of its diagonal's size added (Levenberg-Marquardt);
        ``None`` where even the largest of those is not.
        """
        n_actions, n_objects = self.shape
        kappa = float(np.exp(float(x[-1])))
        # Second derivatives of -loglik along (eta per pair, log kappa), summed
        # per (action, object) cell: the action and object sums are its margins.
        cells = n_actions * n_objects
        eta_eta_cells = np.zeros(cells)
        eta_kappa_cells = np.zeros(cells)
        h_kk = 0.0
        with np.errstate(over="ignore"):
            for side, first, flat, mu in zip(
                self.sides, firsts, self._cells, self._means, strict=True
            ):
                # mu as the evaluation at x computed it (kept, not recomputed).
                other = 1.0 - mu
                weight = kappa * mu * other
                own = kappa * (mu if side.is_a else other)
                second = _side_second(side, own)
                # d x / d eta = +-w, d^2 x / d eta^2 = +-w (1 - 2 mu); d x / d log kappa = x.
                curve = first * (other - mu)
                eta_kappa = second * own
                eta_kappa += first
                h_kk -= float(eta_kappa @ own)
                eta_kappa *= weight
                if side.is_a:
                    eta_eta = second * weight
                    eta_eta += curve
                else:
                    eta_eta = second * weight
                    eta_eta -= curve
                    np.negative(eta_kappa, out=eta_kappa)
                eta_eta *= weight
                eta_eta_cells -= np.bincount(flat, eta_eta, cells)
                eta_kappa_cells -= np.bincount(flat, eta_kappa, cells)
        h_uv = eta_eta_cells.reshape(n_actions, n_objects)
        h_uu, h_vv = h_uv.sum(axis=1), h_uv.sum(axis=0)
        kappa_cells = eta_kappa_cells.reshape(n_actions, n_objects)
        h_uk, h_vk = kappa_cells.sum(axis=1), kappa_cells.sum(axis=0)
        _, kappa_derivative = self._kappa_terms(kappa)
        h_kk += kappa * kappa_derivative + kappa * kappa * self._kappa_curvature(kappa)
        # The negative Hessian N over (c, u, log kappa | v), N_vv diagonal.
        r = n_actions + 2
        n_rr = np.zeros((r, r))
        n_rr[0, 0] = h_uu.sum()
        n_rr[0, 1:-1] = n_rr[1:-1, 0] = h_uu
        n_rr[0, -1] = n_rr[-1, 0] = h_uk.sum()
        n_rr[1:-1, -1] = n_rr[-1, 1:-1] = h_uk
        n_rr[-1, -1] = h_kk
        n_rr[np.arange(1, r - 1), np.arange(1, r - 1)] += h_uu + self.inv_var
        n_rv = np.empty((r, n_objects))
        n_rv[0] = h_vv
        n_rv[1:-1] = h_uv
        n_rv[-1] = h_vk
        n_vv = h_vv + self.inv_var
        diagonal = np.arange(r)
        # Where N is not positive definite (far from the maximum), a
        # Levenberg-Marquardt step: N with its diagonal's size added, more
        # and more, until it is.
        size_r, size_v = np.abs(n_rr[diagonal, diagonal]) + 1.0, np.abs(n_vv) + self.inv_var
        for damping in (0.0, *_NEWTON_DAMPING):
            damped_vv = n_vv + damping * size_v
            if not np.all(damped_vv > 0):
                continue
            scaled = n_rv / damped_vv
            schur = n_rr - scaled @ n_rv.T
            schur[diagonal, diagonal] += damping * size_r
            try:
                np.linalg.cholesky(schur)  # only to know it is positive definite
            except np.linalg.LinAlgError:
                continue
            system = (schur, scaled, n_rv, damped_vv)
            self._system = system if damping == 0.0 else None
            step = self._solve(system, grad)
            return step, float(grad @ step), damping > 0.0
        self._system = None
        return None

    def _solve(
        self, system: tuple[FloatArray, FloatArray, FloatArray, FloatArray], grad: FloatArray
    ) -> FloatArray:
        """The step ``N^-1 grad`` of a system :meth:`newton_step` made."""
        schur, scaled, n_rv, n_vv = system
        n_actions = self.shape[0]
        g_r = np.concatenate([[grad[0]], grad[1 : 1 + n_actions], [grad[-1]]])
        g_v = grad[1 + n_actions : -1]
        step_r = np.linalg.solve(schur, g_r - scaled @ g_v)
        step = np.empty_like(grad)
        step[0] = step_r[0]
        step[1 : 1 + n_actions] = step_r[1:-1]
        step[1 + n_actions : -1] = (g_v - n_rv.T @ step_r) / n_vv
        step[-1] = step_r[-1]
        return step

    def chord_step(self, grad: FloatArray) -> tuple[FloatArray, float] | None:
        """The step and its rise with the Hessian of the last undamped
        :meth:`newton_step` (a chord step), for *grad* at a point near that
        step's; ``None`` without one. Near the maximum the Hessian changes
        little from step to step: the last step costs a solve, not a Hessian."""
        if self._system is None:
            return None
        step = self._solve(self._system, grad)
        return step, float(grad @ step)

    def __call__(
        self, x: FloatArray, firsts: tuple[FloatArray, FloatArray] | None = None
    ) -> tuple[float, FloatArray]:
        """The penalised log likelihood at ``x`` and its gradient (and, into
        *firsts*, each side's per-pair ``D``, see :func:`_side_terms`)."""
        n_actions, n_objects = self.shape
        c, log_kappa = float(x[0]), float(x[-1])
        u, v = x[1 : 1 + n_actions], x[1 + n_actions : -1]
        kappa = float(np.exp(log_kappa))
        grad = np.zeros_like(x)
        d_u, d_v = grad[1 : 1 + n_actions], grad[1 + n_actions : -1]
        value = d_log_kappa = 0.0
        # exp(-eta) overflows to inf for a far-off trial point: mu is then 0, as it should.
        with np.errstate(over="ignore"):
            for i, side in enumerate(self.sides):
                first = means = None
                if firsts is not None:
                    first, means = firsts[i], self._means[i]
                side_value, side_log_kappa = _side_terms(
                    side, c, u, v, kappa, d_u, d_v, self._work, first, means
                )
                value += side_value
                d_log_kappa += side_log_kappa
        kappa_value, kappa_derivative = self._kappa_terms(kappa)
        value -= kappa_value
        value -= 0.5 * self.inv_var * (float(u @ u) + float(v @ v))
        # d loglik / d log kappa = sum a D_a + b D_b - kappa (psi(n + kappa) - psi(kappa)).
        grad[-1] = d_log_kappa - kappa * kappa_derivative
        grad[0] = d_u.sum()
        d_u -= self.inv_var * u
        d_v -= self.inv_var * v
        return value, grad


def fit_hierarchical_prior(
    involved: NDArray[np.integer] | FloatArray,
    episodes: NDArray[np.integer] | FloatArray,
    *,
    effect_scale: float = EFFECT_SCALE,
    start: HierarchicalPrior | None = None,
    tolerance: float = 1e-11,
) -> HierarchicalPrior:
    """Fit the hierarchical prior to ``(A, O)`` involvement counts.

    Parameters
    ----------
    involved, episodes
        ``k`` and ``n`` per pair; pairs with ``n == 0`` carry no evidence
        and only receive the fitted prior.
    effect_scale
        Standard deviation of the Gaussian penalty on the effects.
    start
        Hyper-parameters to start the search from (a fit on similar counts,
        as in cross-validation); the maximum found is the same, sooner.
    tolerance
        Relative change of the objective at which the search stops.

    Returns
    -------
    HierarchicalPrior
        The maximum penalised marginal likelihood hyper-parameters. With no
        pair observed at all, the flat ``Beta(1, 1)`` (``c = 0``,
        ``kappa = 2``, no effects).

    See Also
    --------
    fit_hierarchical_prior_pairs : the same fit from the observed pairs only.
    """
    k_all = np.asarray(involved, np.float64)
    n_all = np.asarray(episodes, np.float64)
    rows, cols = np.nonzero(n_all > 0)
    return fit_hierarchical_prior_pairs(
        rows,
        cols,
        k_all[rows, cols],
        n_all[rows, cols],
        (n_all.shape[0], n_all.shape[1]),
        effect_scale=effect_scale,
        start=start,
        tolerance=tolerance,
    )


def fit_hierarchical_prior_pairs(
    action: NDArray[np.integer],
    object: NDArray[np.integer],
    involved: NDArray[np.integer] | FloatArray,
    episodes: NDArray[np.integer] | FloatArray,
    shape: tuple[int, int],
    *,
    effect_scale: float = EFFECT_SCALE,
    start: HierarchicalPrior | None = None,
    tolerance: float = 1e-11,
) -> HierarchicalPrior:
    """Fit the hierarchical prior to the counts of the pairs with evidence.

    Parameters
    ----------
    action, object
        1-D positions of each pair's action (``0 <= action < A``) and object
        (``0 <= object < O``); each pair at most once.
    involved, episodes
        1-D ``k`` and ``n`` of each pair, ``0 <= k <= n``. Pairs with
        ``n == 0`` carry no evidence and are ignored, as are pairs not given.
    shape
        ``(A, O)``, the number of actions and objects.
    effect_scale
        Standard deviation of the Gaussian penalty on the effects.
    start
        Hyper-parameters to start the search from (a fit on similar counts,
        as in cross-validation); the maximum found is the same, sooner.
    tolerance
        Relative change of the objective at which the search stops.

    Returns
    -------
    HierarchicalPrior
        The same fit as :func:`fit_hierarchical_prior` on the dense
        ``(A, O)`` counts these pairs make.

    Raises
    ------
    ValueError
        When the arrays differ in length, a position is out of range, a
        count is negative or ``k > n``, or ``start`` is of another shape.

    Notes
    -----
    The search is Newton's method with the exact Hessian (up to ``A x O``
    cells of 4 million and ``A^2 x O`` of 1.3e8, e.g. 365 actions x 1,000
    objects; beyond, the dense solve costs more than L-BFGS's passes over
    the pairs): a step solves a system of the actions only, as
    each object effect's own curvature is a number (a Schur complement);
    from the empirical start it takes 6-8 steps, from a fit on similar
    counts 3-4, and it stops far closer to the maximum than *tolerance*.
    Where it cannot go on (a Hessian that is not negative definite, far
    from the maximum), L-BFGS searches on, moving each effect in units of
    its own curvature and keeping the effects centred, where the maximum
    has them. Each evaluation costs one pass over the pairs: a count of up
    to 16 episodes enters as a finite sum of logarithms (the same number as
    the Beta functions give, to rounding), larger ones through gammaln and
    digamma, and the concentration's terms once per distinct ``n``.
    """
    n_actions, n_objects = int(shape[0]), int(shape[1])
    rows = np.asarray(action).ravel()
    cols = np.asarray(object).ravel()
    k = np.asarray(involved, np.float64).ravel()
    n = np.asarray(episodes, np.float64).ravel()
    if not rows.size == cols.size == k.size == n.size:
        raise ValueError(
            f"action, object, involved and episodes must have one entry per pair, "
            f"found {rows.size}, {cols.size}, {k.size} and {n.size}"
        )
    if rows.size and (
        rows.min() < 0 or rows.max() >= n_actions or cols.min() < 0 or cols.max() >= n_objects
    ):
        raise ValueError(f"pair positions must lie within the shape {(n_actions, n_objects)}")
    if np.any(k < 0) or np.any(k > n):
        raise ValueError("counts must satisfy 0 <= involved <= episodes")
    observed = n > 0
    if not observed.all():
        rows, cols, k, n = rows[observed], cols[observed], k[observed], n[observed]
    if rows.size == 0:
        return HierarchicalPrior(0.0, np.zeros(n_actions), np.zeros(n_objects), 2.0)
    likelihood = _Likelihood(
        rows.astype(np.intp, copy=False),
        cols.astype(np.intp, copy=False),
        k,
        n,
        (n_actions, n_objects),
        effect_scale,
    )
    size = rows.size
    shape = (n_actions, n_objects)
    inv_var = 1.0 / effect_scale**2
    if start is not None:
        if start.action_effects.shape != (n_actions,) or start.object_effects.shape != (n_objects,):
            raise ValueError(
                f"start has {start.action_effects.size} actions and "
                f"{start.object_effects.size} objects, the counts {n_actions} and {n_objects}"
            )
        x0 = np.concatenate(
            [
                [start.intercept],
                start.action_effects,
                start.object_effects,
                [np.log(start.concentration)],
            ]
        )
    else:
        x0 = _empirical_start(rows, cols, k, n, shape, inv_var)
    x0 = _centred(x0, n_actions)
    x0[-1] = np.clip(x0[-1], *_LOG_KAPPA_BOUNDS)
    if n_actions * n_objects <= _NEWTON_CELLS and n_actions**2 * n_objects <= _NEWTON_WORK:
        # Newton's method gets there in a few steps (from a fit on similar
        # counts, three or four), where L-BFGS spends most of its own
        # learning the curvature that the Hessian gives.
        with _numpy_blas().limit(limits=1, user_api="blas"):  # small systems: see below
            found, converged = _newton(likelihood, x0, tolerance)
        if converged:
            return _prior_of(_centred(found, n_actions), n_actions)
    scale = _search_scale(rows, cols, n, x0, shape, inv_var)
    effects = slice(1, 1 + n_actions), slice(1 + n_actions, -1)

    def to_parameters(y: FloatArray) -> FloatArray:
        x = y * scale
        for part in effects:
            x[part] -= x[part].mean()
        return x

    def objective(y: FloatArray) -> tuple[float, FloatArray]:
        value, grad = likelihood(to_parameters(y))
        # Minimise the negative, scaled per pair so tolerances do not depend on size.
        grad /= -size
        for part in effects:
            grad[part] -= grad[part].mean()
        grad *= scale
        return -value / size, grad

    low, high = _LOG_KAPPA_BOUNDS
    bounds = [(None, None)] * (n_actions + n_objects + 1) + [(low / scale[-1], high / scale[-1])]
    # L-BFGS-B makes many tiny BLAS calls: with a threaded BLAS on a busy
    # machine each costs a thread hand-off, 10-100x the work itself.
    from scipy import optimize  # only when fitting: keeps it off the query path

    # 20 stored steps instead of 10: fewer iterations (each one evaluates
    # every pair) for a little more work per step on the hyper-parameters.
    with threadpool_limits(limits=1, user_api="blas"):
        result = optimize.minimize(
            objective,
            x0 / scale,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": 1000, "ftol": tolerance, "gtol": 1e-7, "maxcor": 20},
        )
    return _prior_of(to_parameters(np.asarray(result.x, np.float64)), n_actions)


@cache
def _numpy_blas() -> ThreadpoolController:
    """The thread pools of the numerical libraries loaded with numpy, found
    once (finding them costs more than a small fit's linear algebra); Newton's
    steps use numpy's BLAS only."""
    return ThreadpoolController()


def _prior_of(x: FloatArray, n_actions: int) -> HierarchicalPrior:
    """The prior of the parameters ``x = (c, u, v, log kappa)``."""
    return HierarchicalPrior(
        float(x[0]),
        x[1 : 1 + n_actions].copy(),
        x[1 + n_actions : -1].copy(),
        float(np.exp(np.clip(x[-1], *_LOG_KAPPA_BOUNDS))),
    )


def _newton(likelihood: _Likelihood, x0: FloatArray, tolerance: float) -> tuple[FloatArray, bool]:
    """The maximum of *likelihood* by Newton's method from ``x0``, and True;
    or, where it does not get there surely (a step that does not rise even
    halved, too many steps, a step towards a concentration out of bounds),
    the highest point it reached, and False: L-BFGS then searches from the
    start as it would have. Far from the maximum the steps are damped (see
    :meth:`_Likelihood.newton_step`).

    The search stops once the step's predicted rise per pair is below
    *tolerance* (relative to the objective, as L-BFGS's stopping rule reads
    it) and takes that last step: near the maximum the rise left after a
    step is about the square of the step's own, so the result lies far
    closer to the maximum than *tolerance* asks. That last step is first
    tried with the previous step's Hessian (:meth:`_Likelihood.chord_step`),
    which near the maximum predicts the same rise to a few digits.
    """
    size = float(likelihood.size)
    firsts = (np.empty(likelihood.sides[0].size), np.empty(likelihood.sides[1].size))
    x = np.array(x0, np.float64)
    value, grad = likelihood(x, firsts)
    low, high = _LOG_KAPPA_BOUNDS
    stop = tolerance * max(abs(value) / size, 1.0)
    full_step = False
    for _ in range(_NEWTON_STEPS):
        if full_step:
            # Near the maximum, the last Hessian gives the last step as well.
            chord = likelihood.chord_step(grad)
            if chord is not None and 0.0 <= 0.5 * chord[1] / size <= stop:
                last = x + chord[0]
                if low <= last[-1] <= high:
                    return last, True
        found = likelihood.newton_step(x, grad, firsts)
        if found is None:
            return x, False
        step, rise, damped = found
        if not np.isfinite(rise) or rise < 0.0:
            return x, False
        if not damped and 0.5 * rise / size <= stop:
            last = x + step
            return (last, True) if low <= last[-1] <= high else (x, False)
        # Far from the maximum a whole step may overshoot: halve it until it rises.
        full_step = not damped
        for _ in range(_NEWTON_HALVINGS + 1):
            trial = x + step
            if not low <= trial[-1] <= high:
                # Towards a concentration out of bounds (the likelihood's flat
                # binomial or spiked limit): L-BFGS searches within them.
                return x, False
            trial_value, trial_grad = likelihood(trial, firsts)
            if trial_value > value:
                break
            step *= 0.5
            full_step = False
        else:
            return x, False
        x, value, grad = trial, trial_value, trial_grad
        stop = tolerance * max(abs(value) / size, 1.0)
    return x, False


def _centred(x: FloatArray, n_actions: int) -> FloatArray:
    """``x`` with the mean action and object effects moved into the intercept.

    Every ``mu`` stays the same and the penalty only falls. The maximum has
    effects of mean zero (the intercept's and the effects' gradients vanish
    together only there), so the search keeps them centred: ``c`` and a
    shift of all ``u`` (or all ``v``) then no longer trade off, a valley
    the optimiser would otherwise crawl along.
    """
    x = np.array(x, np.float64)
    for part in slice(1, 1 + n_actions), slice(1 + n_actions, -1):
        if x[part].size:
            shift = x[part].mean()
            x[part] -= shift
            x[0] += shift
    return x


def _empirical_start(
    rows: NDArray[np.integer],
    cols: NDArray[np.integer],
    k: FloatArray,
    n: FloatArray,
    shape: tuple[int, int],
    inv_var: float,
) -> FloatArray:
    """A start near the maximum: the pooled rate's logit, each action's and
    then each object's pooled logit offset shrunk by its number of pairs,
    and ``kappa = 2``."""
    n_actions, n_objects = shape
    rate = (k.sum() + 0.5) / (n.sum() + 1.0)
    c = float(special.logit(rate))
    x = np.zeros(n_actions + n_objects + 2)
    x[0] = c
    x[-1] = np.log(2.0)

    def offsets(index: NDArray[np.integer], size: int) -> tuple[FloatArray, FloatArray]:
        # One pseudo-episode at the pooled rate keeps an empty margin finite.
        pooled = (np.bincount(index, k, size) + rate) / (np.bincount(index, n, size) + 1.0)
        pairs = np.bincount(index, minlength=size).astype(np.float64)
        return np.asarray(special.logit(pooled), np.float64) - c, pairs

    # Shrunk towards zero as the penalty would be against a few pairs of evidence.
    shrink = 1.0 / (inv_var * _START_SHRINKAGE)
    u, pairs = offsets(rows, n_actions)
    u *= pairs / (pairs + shrink)
    v, pairs = offsets(cols, n_objects)
    # The object's offset net of its actions' offsets, which its pairs share.
    v -= np.bincount(cols, u[rows], n_objects) / np.maximum(pairs, 1.0)
    v *= pairs / (pairs + shrink)
    x[1 : 1 + n_actions] = u
    x[1 + n_actions : -1] = v
    return x


def _search_scale(
    rows: NDArray[np.integer],
    cols: NDArray[np.integer],
    n: FloatArray,
    x0: FloatArray,
    shape: tuple[int, int],
    inv_var: float,
) -> FloatArray:
    """Per hyper-parameter step scale of the search: one over the square
    root of the (per pair) curvature of the objective along it at ``x0``.

    L-BFGS starts from a multiple of the identity for the curvature; an
    action with few pairs curves its effect thousands of times less than a
    common one, and the search would need hundreds of steps to learn that.
    The curvature per pair is the beta-binomial's Fisher information on the
    logit scale, ``n mu (1 - mu) (1 + kappa) / (n + kappa)``; that of log
    kappa is left at one.
    """
    n_actions, n_objects = shape
    kappa = float(np.exp(x0[-1]))
    mu = special.expit(x0[0] + x0[1 : 1 + n_actions][rows] + x0[1 + n_actions : -1][cols])
    information = n * mu * (1.0 - mu) * ((1.0 + kappa) / (n + kappa))
    size = float(rows.size)
    curvature = np.ones_like(x0)
    curvature[0] = information.sum() / size
    curvature[1 : 1 + n_actions] = (np.bincount(rows, information, n_actions) + inv_var) / size
    curvature[1 + n_actions : -1] = (np.bincount(cols, information, n_objects) + inv_var) / size
    return np.asarray(1.0 / np.sqrt(np.maximum(curvature, 1e-300)), np.float64)
