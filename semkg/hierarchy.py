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

import numpy as np
from numpy.typing import NDArray
from scipy import special
from threadpoolctl import threadpool_limits

__all__ = ["EFFECT_SCALE", "HierarchicalPrior", "fit_hierarchical_prior"]

FloatArray = NDArray[np.float64]

#: Standard deviation of the Gaussian penalty on action and object effects (logit scale).
EFFECT_SCALE = 2.0

# The concentration is searched on a log scale within these bounds: below,
# the Beta is a pair of spikes at 0 and 1; above, pairs cannot differ.
_LOG_KAPPA_BOUNDS = (np.log(0.05), np.log(1e4))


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

    def equals(self, other: HierarchicalPrior) -> bool:
        """True when both priors have exactly the same hyper-parameters."""
        return (
            self.intercept == other.intercept
            and self.concentration == other.concentration
            and np.array_equal(self.action_effects, other.action_effects)
            and np.array_equal(self.object_effects, other.object_effects)
        )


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
    """
    k_all = np.asarray(involved, np.float64)
    n_all = np.asarray(episodes, np.float64)
    n_actions, n_objects = n_all.shape
    rows, cols = np.nonzero(n_all > 0)
    if rows.size == 0:
        return HierarchicalPrior(0.0, np.zeros(n_actions), np.zeros(n_objects), 2.0)
    k, n = k_all[rows, cols], n_all[rows, cols]
    # The marginal likelihood depends on the counts only through distinct
    # (k, n) per cell, but the means differ per cell: evaluate per cell.
    inv_var = 1.0 / effect_scale**2

    def unpack(x: FloatArray) -> tuple[float, FloatArray, FloatArray, float]:
        return float(x[0]), x[1 : 1 + n_actions], x[1 + n_actions : -1], float(x[-1])

    def objective(x: FloatArray) -> tuple[float, FloatArray]:
        c, u, v, log_kappa = unpack(x)
        kappa = np.exp(log_kappa)
        mu = special.expit(c + u[rows] + v[cols])
        # Keep both Beta parameters strictly positive in floating point.
        mu = np.clip(mu, 1e-12, 1.0 - 1e-12)
        a, b = kappa * mu, kappa * (1.0 - mu)
        loglik = special.betaln(k + a, n - k + b) - special.betaln(a, b)
        total = special.digamma(n + kappa) - special.digamma(kappa)
        d_a = special.digamma(k + a) - special.digamma(a) - total
        d_b = special.digamma(n - k + b) - special.digamma(b) - total
        d_eta = kappa * mu * (1.0 - mu) * (d_a - d_b)
        d_log_kappa = a * d_a + b * d_b
        value = loglik.sum() - 0.5 * inv_var * (u @ u + v @ v)
        grad = np.empty_like(x)
        grad[0] = d_eta.sum()
        grad[1 : 1 + n_actions] = np.bincount(rows, d_eta, n_actions) - inv_var * u
        grad[1 + n_actions : -1] = np.bincount(cols, d_eta, n_objects) - inv_var * v
        grad[-1] = d_log_kappa.sum()
        # Minimise the negative, scaled per pair so tolerances do not depend on size.
        return -value / rows.size, -grad / rows.size

    rate = (k.sum() + 0.5) / (n.sum() + 1.0)
    if start is not None:
        x0 = np.concatenate(
            [
                [start.intercept],
                start.action_effects,
                start.object_effects,
                [np.log(start.concentration)],
            ]
        )
    else:
        x0 = np.zeros(n_actions + n_objects + 2)
        x0[0] = special.logit(rate)
        x0[-1] = np.log(2.0)
    bounds = [(None, None)] * (n_actions + n_objects + 1) + [_LOG_KAPPA_BOUNDS]
    # L-BFGS-B makes many tiny BLAS calls: with a threaded BLAS on a busy
    # machine each costs a thread hand-off, 10-100x the work itself.
    from scipy import optimize  # only when fitting: keeps it off the query path

    with threadpool_limits(limits=1, user_api="blas"):
        result = optimize.minimize(
            objective,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": 1000, "ftol": tolerance, "gtol": 1e-7},
        )
    c, u, v, log_kappa = unpack(np.asarray(result.x, np.float64))
    return HierarchicalPrior(c, u.copy(), v.copy(), float(np.exp(log_kappa)))
