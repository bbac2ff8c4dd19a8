"""The knowledge base: posteriors and labels over actions x objects.

:class:`KnowledgeBase` follows the scikit-learn contract: parameters in the
constructor, learned state (names ending in ``_``) set only by
:meth:`~KnowledgeBase.fit` / :meth:`~KnowledgeBase.partial_fit`. It knows
nothing of RDF; :mod:`semkg.rdf` writes and reads it.

Examples
--------
>>> from semkg.data import thesis_episodes
>>> kb = KnowledgeBase().fit(thesis_episodes())
>>> kb.objects_for("cut the apple").with_label("required")
('knife', 'apple')
>>> kb.actions_for(["pen", "paper"]).best
'write something down'
"""

from __future__ import annotations

import difflib
import math
import os
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.answers import (
    ActionScore,
    ActionsForObjects,
    LazyItems,
    LazyNames,
    ObjectColumns,
    ObjectsForAction,
    PairSummary,
    ThesisActionMatch,
)
from semkg.episodes import CRITERIA, CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError, NotFittedError, ParameterError, UnknownNameError
from semkg.hierarchy import (
    HierarchicalPrior,
    fit_hierarchical_prior,
    fit_hierarchical_prior_pairs,
)
from semkg.involvement_types import (
    TypeModel,
    base_distribution,
    fit_type_model,
    parse_type,
    type_probabilities,
)
from semkg.pairs import COUNT_NAMES, PairCounts, PairValues
from semkg.priors import HIERARCHICAL, Prior, PseudoCounts, load_pseudo_counts, parse_prior
from semkg.recognition import (
    ACTION_PRIORS,
    ActionScorer,
    Observations,
    Temperatures,
    action_log_prior,
    fit_size_model,
    fit_temperatures,
    involvement_probability,
    normalise_log_scores,
)
from semkg.sparse import PairPrior, SparseColumns, complete_pairs, decide_pairs
from semkg.stats import (
    LABELS,
    BetaPosterior,
    DecisionRule,
    Label,
    Thresholds,
    complete_decision,
    decide,
)
from semkg.tables import load_pair_tables
from semkg.taxonomy import Taxonomy, expand_episodes, load_taxonomy

__all__ = ["LAYOUTS", "ActionPrior", "KnowledgeBase", "check_is_fitted"]

Evidence = (
    EpisodeSet | CountTable | PairCounts | str | os.PathLike[str] | Sequence[str | os.PathLike[str]]
)

#: How a fitted KB holds its pairs: ``"dense"`` (every action x object pair
#: as an array cell), ``"sparse"`` (the pairs with evidence; the others from
#: the prior on demand) or ``"auto"`` (sparse for large, mostly empty tables).
LAYOUTS: tuple[str, ...] = ("auto", "dense", "sparse")

#: ``layout="auto"`` goes sparse above this many action x object pairs ...
AUTO_SPARSE_PAIRS = 1_000_000
#: ... when at most this share of them has evidence.
AUTO_SPARSE_DENSITY = 0.25
#: A sparse KB builds ``(A, O)`` arrays (``labels_``, ``mean_``, ...) for code
#: that asks for them only up to this many pairs.
DENSE_VIEW_PAIRS = 2_000_000

# The (A, O) attributes a sparse KB computes on first access (see __getattr__).
#: The PairValues fields an answer of objects_for holds, in ObjectColumns' order.
_ANSWER_COLUMNS = (
    "labels", "confidence", "mean", "lower", "upper", "episodes", "involved", "undecided",
)  # fmt: skip

#: A dense KB's attributes computed on first access (see ``_complete_dense``).
_DEFERRED_DENSE = frozenset({"lower_", "upper_", "episodes_needed_"})

_DENSE_VIEWS = frozenset(
    {
        "counts_",
        "labels_",
        "confidence_",
        "masses_",
        "undecided_",
        "episodes_needed_",
        "mean_",
        "lower_",
        "upper_",
        "posterior_",
        "prior_alpha_",
        "prior_beta_",
        "pseudo_alpha_",
        "pseudo_beta_",
        "involvement_probability_",
    }
)

ActionPrior = str

#: What :meth:`KnowledgeBase.actions_for` accepts: object names (each
#: involved in some way), or ``{object: type}`` with the three-digit
#: involvement type ``"110"``, a dict of the three flags, or ``None``.
Observed = Sequence[str] | Mapping[str, "str | Mapping[str, object] | None"]


# What the (A, O, 8) type table is computed from: k, type counts, model, criteria.
_TypeInputs = tuple[
    NDArray[np.int64], NDArray[np.int64] | None, TypeModel | None, NDArray[np.int64]
]


def refit_pair_prior(
    flat: Prior | None,
    start: HierarchicalPrior | None,
    pseudo: tuple[NDArray[np.float64], NDArray[np.float64]],
    involved: NDArray[np.int64],
    episodes: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each pair's prior Beta(alpha, beta) fitted to other counts, plus the
    pseudo-counts: the flat prior as it is, or the hierarchical prior's
    search from *start* (what the calibration's cross-validation folds fit).

    Parameters
    ----------
    flat
        The flat prior, or ``None`` for the hierarchical prior.
    start
        Where the hierarchical search starts (a nearby fit).
    pseudo
        The pairs' pseudo-counts (alpha, beta), added to the prior.
    involved, episodes
        The ``(actions, objects)`` counts the prior is fitted to.
    """
    if flat is not None:
        base_alpha = np.full(involved.shape, flat.alpha)
        base_beta = np.full(involved.shape, flat.beta)
    else:
        # Calibration needs the fold's prior, not its last digits: a looser stop.
        fold = fit_hierarchical_prior(involved, episodes, start=start, tolerance=1e-8)
        base_alpha, base_beta = fold.alpha(), fold.beta()
    return base_alpha + pseudo[0], base_beta + pseudo[1]


@dataclass(frozen=True)
class RestoredState:
    """Learned state a stored KB carries beyond its counts (see :mod:`semkg.rdf`):
    refitting would give the same values, reading them is exact and fast."""

    hierarchical_prior: HierarchicalPrior | None
    type_counts: NDArray[np.int64] | None
    type_concentration: float | None
    temperatures: Temperatures
    action_episodes: NDArray[np.int64]
    size_counts: NDArray[np.int64] | None = None
    #: A sparse KB's per-action sums over every object of ``log(1 - p)`` and
    #: ``log(1 - mean)``, as recorded (``None``: computed over every pair).
    totals: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


class KnowledgeBase:
    """Which objects each action requires, learned from demonstrations.

    Parameters
    ----------
    rule : {"bayes", "thesis"}
        Decision rule (see :mod:`semkg.stats`). Default ``"bayes"``.
    prior : str or Prior
        ``"hierarchical"`` (default): each pair's prior is fitted to the
        whole KB (see :mod:`semkg.hierarchy`), so pairs with few or no
        episodes borrow strength from the others; or a flat prior for every
        pair: ``"uniform"`` (the thesis's), ``"jeffreys"`` or ``"A,B"``.
    pseudo_counts : mapping or path, optional
        Per-pair prior knowledge ``{(action, object): (alpha, beta)}``, or a
        CSV ``action,object,alpha,beta``; added to the prior of that pair's
        involvement rate.
    required, not_required : float
        Region bounds of the rate (0.9 and 0.3).
    decisive : float
        Confidence below which a pair is marked undecided (0.8).
    credible : float
        Level of the reported credible intervals (0.95).
    action_prior : {"episodes", "uniform"}
        Prior over actions in :meth:`actions_for`: proportional to each
        action's number of episodes (default), or equal.
    taxonomy : Taxonomy or path, optional
        Object taxonomy (see :mod:`semkg.taxonomy`): ``fit`` adds every
        parent class as an object, counted per episode (present when a
        child is present, involved when a child is). Needs per-episode data.
    layout : {"auto", "dense", "sparse"}
        How the fitted KB holds its pairs. ``"dense"``: every action x object
        pair as a cell of ``(A, O)`` arrays. ``"sparse"``: only the pairs with
        evidence (an episode with the object present, or pseudo-counts); any
        other pair's posterior is its prior, computed when asked and reported
        exactly as a stored pair would be. ``"auto"`` (default): sparse above
        a million pairs of which at most a quarter have evidence. Both
        layouts answer every question identically.

    Attributes
    ----------
    counts_ : CountTable
        The pooled counts.
    episodes_ : EpisodeSet or None
        The per-episode data, when every input had it.
    posterior_ : BetaPosterior
        ``(A, O)`` posterior of the involvement rate.
    labels_, confidence_, masses_, undecided_, episodes_needed_
        ``(A, O)`` label codes (:data:`semkg.stats.LABELS`), confidence,
        ``(A, O, 3)`` region masses, undecided flags, and the further
        episodes that would likely decide each pair.
    lower_, upper_ : ndarray
        ``(A, O)`` credible interval of the involvement rate.
    prior_alpha_, prior_beta_ : ndarray
        ``(A, O)`` each pair's prior (global or hierarchical, plus pseudo-counts).
    hierarchical_prior_ : HierarchicalPrior or None
        The fitted hyper-parameters under ``prior="hierarchical"``.
    type_counts_ : ndarray or None
        ``(A, O, 8)`` episodes of each involvement type (per-episode data only).
    type_model_ : TypeModel
        How involved pairs split over the involvement types.
    size_counts_ : ndarray or None
        ``(A, M + 1)`` episodes of each action by number of involved objects
        (per-episode data only; the closed world's size term, see
        :mod:`semkg.recognition`).
    temperatures_ : Temperatures
        The calibrated temperatures of :meth:`actions_for` (see :mod:`semkg.recognition`).
    action_episodes_ : ndarray
        ``(A,)`` episodes per action (from counts alone: the largest pair count).
    layout_ : str
        ``"dense"`` or ``"sparse"``, as *layout* resolved.
    pair_counts_ : PairCounts
        The counts of the stored pairs (every pair in the dense layout).
    pairs_ : PairValues or None
        Sparse layout: the learned values of the stored pairs, aligned with
        :attr:`pair_counts_` (dense layout: ``None``; the arrays above hold them).

    A sparse KB computes the ``(A, O)`` attributes above when they are
    first read, up to :data:`DENSE_VIEW_PAIRS` pairs; its own questions
    (:meth:`objects_for`, :meth:`actions_for`, :meth:`pair`) never need them.

    Notes
    -----
    The parameters are stored as given; :attr:`decision_rule`,
    :attr:`flat_prior`, :attr:`prior_name` and :attr:`thresholds` are their
    validated forms. Being settings rather than learned state, they carry no
    trailing underscore and can be read before ``fit``.
    """

    def __init__(
        self,
        *,
        rule: str | DecisionRule = "bayes",
        prior: str | Prior = HIERARCHICAL,
        pseudo_counts: Mapping[tuple[str, str], tuple[float, float]]
        | str
        | os.PathLike[str]
        | None = None,
        required: float = 0.9,
        not_required: float = 0.3,
        decisive: float = 0.8,
        credible: float = 0.95,
        action_prior: ActionPrior = "episodes",
        taxonomy: Taxonomy | str | os.PathLike[str] | None = None,
        layout: str = "auto",
    ) -> None:
        self.rule = rule
        self.prior = prior
        self.pseudo_counts = pseudo_counts
        self.required = required
        self.not_required = not_required
        self.decisive = decisive
        self.credible = credible
        self.action_prior = action_prior
        self.taxonomy = taxonomy
        self.layout = layout

    # -- parameters ---------------------------------------------------------

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, as given."""
        return {
            "rule": self.rule,
            "prior": self.prior,
            "pseudo_counts": self.pseudo_counts,
            "required": self.required,
            "not_required": self.not_required,
            "decisive": self.decisive,
            "credible": self.credible,
            "action_prior": self.action_prior,
            "taxonomy": self.taxonomy,
            "layout": self.layout,
        }

    # Validated views of the constructor's parameters. They are settings, not
    # learned state (scikit-learn keeps the trailing underscore for what fit
    # learns), so they carry no underscore and work before fit.

    @property
    def decision_rule(self) -> DecisionRule:
        """The validated decision rule (:attr:`rule` as a :class:`DecisionRule`)."""
        try:
            return DecisionRule(self.rule)
        except ValueError:
            raise ParameterError(f"rule must be 'bayes' or 'thesis', found {self.rule!r}") from None

    @property
    def flat_prior(self) -> Prior | None:
        """The validated flat prior, or ``None`` under the hierarchical prior
        (whose per-pair values are :attr:`prior_alpha_` and :attr:`prior_beta_`)."""
        return parse_prior(self.prior)

    @property
    def prior_name(self) -> str:
        """``"hierarchical"`` or the flat prior's name (``"uniform"``, ``"2,3"``)."""
        prior = self.flat_prior
        return HIERARCHICAL if prior is None else str(prior)

    @property
    def thresholds(self) -> Thresholds:
        """The validated thresholds (:attr:`required`, :attr:`not_required`,
        :attr:`decisive`, :attr:`credible`)."""
        return Thresholds(
            required=float(self.required),
            not_required=float(self.not_required),
            decisive=float(self.decisive),
            credible=float(self.credible),
        )

    @property
    def rule_(self) -> DecisionRule:
        """Deprecated alias of :attr:`decision_rule` (removed in 0.3)."""
        _deprecated("rule_", "decision_rule")
        return self.decision_rule

    @property
    def prior_(self) -> Prior | None:
        """Deprecated alias of :attr:`flat_prior` (removed in 0.3)."""
        _deprecated("prior_", "flat_prior")
        return self.flat_prior

    @property
    def thresholds_(self) -> Thresholds:
        """Deprecated alias of :attr:`thresholds` (removed in 0.3)."""
        _deprecated("thresholds_", "thresholds")
        return self.thresholds

    def _pseudo_counts(self) -> PseudoCounts:
        if self.pseudo_counts is None:
            return {}
        if isinstance(self.pseudo_counts, (str, os.PathLike)):
            return load_pseudo_counts(self.pseudo_counts)
        counts: PseudoCounts = {}
        for key, (a, b) in self.pseudo_counts.items():
            if not (a >= 0 and b >= 0 and math.isfinite(a) and math.isfinite(b)):
                raise ParameterError(
                    f"pseudo-counts of {key!r} must be non-negative, found {(a, b)}"
                )
            counts[(str(key[0]), str(key[1]))] = (float(a), float(b))
        return counts

    # -- learning -----------------------------------------------------------

    def fit(self, data: Evidence) -> KnowledgeBase:
        """Learn from episodes or counts; returns ``self``.

        Parameters
        ----------
        data
            An :class:`EpisodeSet`, a :class:`CountTable`, or the path(s) of
            tables to read (see :func:`semkg.tables.load_pair_tables`).
        """
        counts, episodes = self._evidence(data)
        self._learn_layout(counts, episodes)
        return self

    def _fit_restored(
        self, counts: CountTable | PairCounts, restored: RestoredState
    ) -> KnowledgeBase:
        """Rebuild a stored KB from its counts and the learned state it records
        (used by :mod:`semkg.rdf`): the same KB as the fit that wrote it."""
        # The counts hold the taxonomy's classes already: only the parameter is resolved.
        self.taxonomy_: Taxonomy | None = self._taxonomy()
        self._learn_layout(counts, None, restored)
        return self

    def _resolve_layout(self, counts: CountTable | PairCounts) -> str:
        """``"dense"`` or ``"sparse"``: the *layout* parameter applied to these counts."""
        if self.layout not in LAYOUTS:
            raise ParameterError(
                f"layout must be one of {', '.join(LAYOUTS)}, found {self.layout!r}"
            )
        if self.layout != "auto":
            return str(self.layout)
        n_actions, n_objects = counts.shape
        cells = n_actions * n_objects
        stored = int(np.count_nonzero(counts.episodes))
        sparse = cells > AUTO_SPARSE_PAIRS and stored <= AUTO_SPARSE_DENSITY * cells
        return "sparse" if sparse else "dense"

    def _learn_layout(
        self,
        counts: CountTable | PairCounts,
        episodes: EpisodeSet | None,
        restored: RestoredState | None = None,
    ) -> None:
        """Learn in the layout the parameter asks for these counts."""
        if self.action_prior not in ACTION_PRIORS:
            raise ParameterError(
                f"action_prior must be one of {', '.join(ACTION_PRIORS)}, "
                f"found {self.action_prior!r}"
            )
        for name in _DENSE_VIEWS | {"pair_counts_"}:
            self.__dict__.pop(name, None)  # views of an earlier fit
        self.__dict__.pop("_required_cache", None)
        self.__dict__.pop("_required_names", None)
        self.__dict__.pop("_effect_order", None)
        if self._resolve_layout(counts) == "sparse":
            pairs = counts if isinstance(counts, PairCounts) else PairCounts.from_table(counts)
            self._learn_sparse(pairs, episodes, restored)
        else:
            table = counts.to_table() if isinstance(counts, PairCounts) else counts
            self._learn(table, episodes, restored)

    def partial_fit(self, data: Evidence) -> KnowledgeBase:
        """Add more episodes; gives exactly the KB that fitting all at once gives.

        The Beta posterior is conjugate, so pooling counts is all it takes.
        """
        if not _is_fitted(self):
            return self.fit(data)
        counts, episodes = self._evidence(data)
        pooled_episodes = None
        if self.episodes_ is not None and episodes is not None:
            try:
                pooled_episodes = self.episodes_.concat(episodes)
            except ValueError as err:
                raise EpisodeFormatError(str(err)) from err
        pooled: CountTable | PairCounts
        if pooled_episodes is not None:
            pooled = pooled_episodes.counts()
        elif self.layout_ == "sparse" or isinstance(counts, PairCounts):
            mine = self.pair_counts_ if self.layout_ == "sparse" else self.counts_
            pooled = _as_pairs(mine) + _as_pairs(counts)
        else:
            assert isinstance(counts, CountTable)
            pooled = self.counts_ + counts
        self._learn_layout(pooled, pooled_episodes)
        return self

    def _evidence(self, data: Evidence) -> tuple[CountTable | PairCounts, EpisodeSet | None]:
        """The evidence of *data*, with the taxonomy's parent classes added."""
        counts, episodes = _as_evidence(data)
        taxonomy = self._taxonomy()
        if taxonomy is None:
            self.taxonomy_ = None
            return counts, episodes
        if episodes is None:
            raise ParameterError(
                "a taxonomy needs per-episode data: from counts alone it is unknown whether "
                "two children were involved in the same episodes (see semkg.taxonomy.count_bounds)"
            )
        self.taxonomy_ = taxonomy
        expanded = expand_episodes(episodes, taxonomy)
        return expanded.counts(), expanded

    def _taxonomy(self) -> Taxonomy | None:
        """The taxonomy parameter, read when it names a file."""
        if self.taxonomy is None or isinstance(self.taxonomy, Taxonomy):
            return self.taxonomy
        return load_taxonomy(self.taxonomy)

    def _learn(
        self,
        counts: CountTable,
        episodes: EpisodeSet | None,
        restored: RestoredState | None = None,
    ) -> None:
        rule = self.decision_rule
        prior = self.flat_prior
        thresholds = self.thresholds
        pseudo_alpha, pseudo_beta = self._pseudo_arrays(counts)
        self.layout_ = "dense"
        self._pairs_labelled: PairValues | None = None
        self._pairs_complete: PairValues | None = None
        self._names = (counts.actions, counts.objects)
        hierarchical: HierarchicalPrior | None = None
        if prior is None:
            hierarchical = (
                restored.hierarchical_prior
                if restored is not None and restored.hierarchical_prior is not None
                else fit_hierarchical_prior(counts.involved, counts.episodes)
            )
            base_alpha, base_beta = hierarchical.alpha(), hierarchical.beta()
        else:
            base_alpha = np.full(counts.shape, prior.alpha)
            base_beta = np.full(counts.shape, prior.beta)
        prior_alpha = base_alpha + pseudo_alpha
        prior_beta = base_beta + pseudo_beta
        decision = decide(
            counts.involved,
            counts.episodes,
            np.stack([counts.criterion(c) for c in CRITERIA], axis=-1),
            (prior_alpha, prior_beta),
            rule,
            thresholds,
            criterion_prior=(base_alpha, base_beta),
            # Completed on first access (_complete_dense): many fits (the
            # calibration's folds) never read them.
            episodes_needed=False,
            interval=False,
        )
        posterior = decision.posterior
        self._fitted_decision = (rule, thresholds)

        self.counts_ = counts
        self.episodes_ = episodes
        self._action_positions = {name: i for i, name in enumerate(counts.actions)}
        self._object_positions = {name: j for j, name in enumerate(counts.objects)}
        self.pseudo_alpha_ = pseudo_alpha
        self.pseudo_beta_ = pseudo_beta
        self.prior_alpha_ = prior_alpha
        self.prior_beta_ = prior_beta
        self.hierarchical_prior_ = hierarchical
        self.posterior_ = posterior
        self.labels_: NDArray[np.int8] = decision.labels
        self.confidence_ = decision.confidence
        self.masses_ = decision.masses
        self.undecided_ = decision.undecided
        self.mean_ = np.asarray(posterior.mean(), np.float64)
        self._learn_recognition(counts, episodes, restored)

    def _recognition_inputs(
        self,
        counts: CountTable | PairCounts,
        episodes: EpisodeSet | None,
        restored: RestoredState | None,
    ) -> None:
        """The type counts and model, episodes per action and size counts."""
        if restored is not None:
            type_counts = restored.type_counts
            gamma = restored.type_concentration
            base = base_distribution(type_counts) if type_counts is not None else None
            type_model = (
                TypeModel(base, float(gamma)) if base is not None and gamma is not None else None
            )
            action_episodes = restored.action_episodes
            size_counts = restored.size_counts
        else:
            size_counts = episodes.size_counts() if episodes is not None else None
            type_counts = episodes.type_counts() if episodes is not None else None
            type_model = fit_type_model(type_counts) if type_counts is not None else None
            action_episodes = (
                episodes.episodes_per_action()
                if episodes is not None
                else counts.episodes_per_action()
            )
        self.type_counts_ = type_counts
        self.type_model_ = type_model
        self.action_episodes_ = np.asarray(action_episodes, np.int64)
        self.action_log_prior_ = action_log_prior(self.action_episodes_, self.action_prior)
        self.size_counts_ = size_counts
        self._type_table: NDArray[np.float64] | None = None

    def _learn_temperatures(
        self, episodes: EpisodeSet | None, restored: RestoredState | None
    ) -> None:
        if restored is not None:
            self.temperatures_ = restored.temperatures
        elif episodes is not None:
            self.temperatures_ = fit_temperatures(episodes, self._fold_prior, self.action_prior)
        else:
            self.temperatures_ = Temperatures()

    def _learn_recognition(
        self, counts: CountTable, episodes: EpisodeSet | None, restored: RestoredState | None
    ) -> None:
        """The involvement-type model, action prior, size term and calibrated temperatures."""
        self._recognition_inputs(counts, episodes, restored)
        self._learn_temperatures(episodes, restored)
        criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
        self.involvement_probability_ = involvement_probability(
            self.mean_, counts.episodes, self.action_episodes_
        )
        self._type_inputs: _TypeInputs | None = (
            counts.involved,
            self.type_counts_,
            self.type_model_,
            criteria,
        )
        with np.errstate(divide="ignore"):
            self.total_log_one_minus_mean_ = np.log1p(-self.mean_).sum(axis=1)
            self.total_log_not_involved_ = np.log1p(-self.involvement_probability_).sum(axis=1)
        self._fit_sizes()

    def _fit_sizes(self) -> None:
        self.size_model_ = (
            fit_size_model(self.involvement_probability_, self.size_counts_)
            if self.size_counts_ is not None
            else None
        )
        self._scorer = self._build_scorer()

    def _learn_sparse(
        self,
        pairs: PairCounts,
        episodes: EpisodeSet | None,
        restored: RestoredState | None = None,
    ) -> None:
        """Learn the stored pairs only: those with evidence and those with pseudo-counts."""
        rule = self.decision_rule
        prior = self.flat_prior
        thresholds = self.thresholds
        pairs, pseudo = self._stored_pairs(pairs)
        hierarchical: HierarchicalPrior | None = None
        if prior is None:
            if restored is not None and restored.hierarchical_prior is not None:
                hierarchical = restored.hierarchical_prior
            else:
                seen = pairs.episodes > 0
                hierarchical = fit_hierarchical_prior_pairs(
                    pairs.action[seen],
                    pairs.object[seen],
                    pairs.involved[seen],
                    pairs.episodes[seen],
                    pairs.shape,
                )
        pair_prior = PairPrior(prior, hierarchical)
        self.layout_ = "sparse"
        # Pairs not stored are decided when asked for: by the rule and
        # thresholds of the fit, whatever the parameters say later.
        self._fitted_decision = (rule, thresholds)
        self._names = (pairs.actions, pairs.objects)
        self.pair_counts_ = pairs
        self._pair_prior = pair_prior
        # Labels, confidence and means now; intervals and episodes to decide
        # (most of a decision's cost) when first asked for (see pairs_).
        self._pairs_labelled = decide_pairs(
            pairs.action,
            pairs.object,
            {name: getattr(pairs, name) for name in COUNT_NAMES},
            pair_prior.of(pairs.action, pairs.object),
            pseudo,
            rule,
            thresholds,
            episodes_needed=False,
            interval=False,
        )
        self._pairs_complete = None
        self.episodes_ = episodes
        self._action_positions = {name: i for i, name in enumerate(pairs.actions)}
        self._object_positions = {name: j for j, name in enumerate(pairs.objects)}
        self.hierarchical_prior_ = hierarchical
        self._recognition_inputs(pairs, episodes, restored)
        stored_types = (
            self.type_counts_[pairs.action, pairs.object] if self.type_counts_ is not None else None
        )
        self._columns = SparseColumns(
            self._pairs_labelled,
            pairs,
            pair_prior,
            self.action_episodes_,
            stored_types,
            self.type_model_,
            totals=restored.totals if restored is not None else None,
        )
        self.stored_involvement_ = self._columns.stored_involvement
        self.total_log_not_involved_ = self._columns.total_not_involved
        self.total_log_one_minus_mean_ = self._columns.total_log_one_minus_mean
        self._type_inputs = None
        self._learn_temperatures(episodes, restored)
        self._fit_sizes()

    def _stored_pairs(
        self, pairs: PairCounts
    ) -> tuple[PairCounts, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """The pairs a sparse KB stores (evidence or pseudo-counts), and their pseudo-counts."""
        seen = pairs.episodes > 0
        if not seen.all():
            pairs = pairs.take(np.flatnonzero(seen))
        pseudo = self._pseudo_counts()
        if not pseudo:
            return pairs, (np.zeros(len(pairs)), np.zeros(len(pairs)))
        a_index = {a: i for i, a in enumerate(pairs.actions)}
        o_index = {o: j for j, o in enumerate(pairs.objects)}
        keyed = {
            (
                _lookup(action, a_index, "action", "pseudo-counts name unknown action"),
                _lookup(obj, o_index, "object", "pseudo-counts name unknown object"),
            ): values
            for (action, obj), values in pseudo.items()
        }
        wanted_a = np.array([i for i, _ in keyed], np.int64)
        wanted_o = np.array([j for _, j in keyed], np.int64)
        pairs = pairs.with_pairs(wanted_a, wanted_o)
        positions = pairs.find(wanted_a, wanted_o)
        alpha, beta = np.zeros(len(pairs)), np.zeros(len(pairs))
        alpha[positions] = [a for a, _ in keyed.values()]
        beta[positions] = [b for _, b in keyed.values()]
        return pairs, (alpha, beta)

    def _build_scorer(self) -> ActionScorer:
        """The one action scorer, over the fitted recognition state."""
        if self.layout_ == "sparse":
            return ActionScorer(
                self._columns, None, self.action_log_prior_, self.temperatures_, self.size_model_
            )
        return ActionScorer(
            self.involvement_probability_,
            lambda: self.type_probability_,
            self.action_log_prior_,
            self.temperatures_,
            self.size_model_,
        )

    # -- pickling: the scorer holds a closure over the KB; it is rebuilt ------

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_scorer"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "action_log_prior_" in state:  # fitted
            self._scorer = self._build_scorer()

    # -- the sparse layout's dense views --------------------------------------

    def __getattr__(self, name: str) -> Any:
        # Called only when normal lookup fails: a sparse KB's (A, O) arrays,
        # or a dense KB's pair table, built on first access and kept.
        state = self.__dict__
        layout = state.get("layout_")
        if layout == "sparse" and name in _DENSE_VIEWS:
            self._materialise()
            return state[name]
        if layout == "dense" and name == "pair_counts_":
            table = state["counts_"]
            state[name] = PairCounts.from_table(table, keep=np.ones(table.shape, bool))
            return state[name]
        if layout == "dense" and name in _DEFERRED_DENSE:
            self._complete_dense()
            return state[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _complete_dense(self) -> None:
        """A dense KB's credible intervals and episodes to decide, computed
        with the thresholds of its fit: the numbers :func:`decide` gives."""
        shape = self.labels_.shape
        lower, upper, needed = complete_decision(
            self.posterior_.alpha.ravel(),
            self.posterior_.beta.ravel(),
            self.masses_.reshape(-1, 3),
            self.undecided_.ravel(),
            self._fitted_decision[1],
            episodes_needed=True,
        )
        assert needed is not None
        self.__dict__.update(
            lower_=lower.reshape(shape),
            upper_=upper.reshape(shape),
            episodes_needed_=needed.reshape(shape),
        )

    def _materialise(self) -> None:
        """Build the ``(A, O)`` attributes of a sparse KB (small KBs only)."""
        n_actions, n_objects = self.pair_counts_.shape
        cells = n_actions * n_objects
        self._check_dense_size("(A, O) arrays")
        action, obj = np.divmod(np.arange(cells, dtype=np.int64), max(n_objects, 1))
        values = self.pair_values(action, obj)
        shape = (n_actions, n_objects)
        self.__dict__.update(
            counts_=self.pair_counts_.to_table(),
            labels_=values.labels.reshape(shape),
            confidence_=values.confidence.reshape(shape),
            masses_=values.masses.reshape(shape + (3,)),
            undecided_=values.undecided.reshape(shape),
            episodes_needed_=values.episodes_needed.reshape(shape),
            mean_=values.mean.reshape(shape),
            lower_=values.lower.reshape(shape),
            upper_=values.upper.reshape(shape),
            posterior_=BetaPosterior(values.alpha.reshape(shape), values.beta.reshape(shape)),
            prior_alpha_=values.prior_alpha.reshape(shape),
            prior_beta_=values.prior_beta.reshape(shape),
            pseudo_alpha_=values.pseudo_alpha.reshape(shape),
            pseudo_beta_=values.pseudo_beta.reshape(shape),
            involvement_probability_=self._columns.involvement(np.arange(n_objects)),
        )

    def _check_dense_size(self, what: str) -> None:
        """Refuse to build *what* for every pair of a sparse KB above :data:`DENSE_VIEW_PAIRS`."""
        n_actions, n_objects = self.pair_counts_.shape
        cells = n_actions * n_objects
        if cells > DENSE_VIEW_PAIRS:
            raise ParameterError(
                f"this sparse KB has {n_actions:,} x {n_objects:,} = {cells:,} pairs, too many "
                f"for {what} (at most {DENSE_VIEW_PAIRS:,}): use objects_for, actions_for, "
                "pair, pair_values or the stored pairs (pairs_, pair_counts_)"
            )

    def pair_values(
        self,
        action: NDArray[np.integer] | Sequence[int],
        obj: NDArray[np.integer] | Sequence[int],
        *,
        episodes_needed: bool = True,
        interval: bool = True,
    ) -> PairValues:
        """The learned values of any pairs, given as action and object indices.

        In the sparse layout a pair that is not stored is computed from its
        prior, exactly as a stored pair with no episodes would be.

        Parameters
        ----------
        action, obj
            ``(m,)`` indices into :attr:`actions` and :attr:`objects`.
        episodes_needed
            Whether to search how many more episodes would decide each pair
            (the slowest part; 0 where not computed).
        interval
            Whether to compute the credible intervals of a sparse KB's pairs
            (NaN where not: :func:`semkg.sparse.complete_pairs` adds them);
            a dense KB always has them.
        """
        check_is_fitted(self)
        a = np.asarray(action, np.int64).ravel()
        o = np.asarray(obj, np.int64).ravel()
        if self.layout_ == "dense":
            return self._dense_values(a, o)
        position = self.pair_counts_.find(a, o)
        stored = np.flatnonzero(position >= 0)
        unseen = np.flatnonzero(position < 0)
        if unseen.size == 0:
            return self._stored_values(position, episodes_needed, interval)
        fresh = decide_pairs(
            a[unseen],
            o[unseen],
            None,
            self._pair_prior.of(a[unseen], o[unseen]),
            None,
            *self._fitted_decision,
            episodes_needed=episodes_needed,
            interval=interval or episodes_needed,
        )
        if stored.size == 0:
            return fresh
        kept = self._stored_values(position[stored], episodes_needed, interval)
        joined = PairValues.concat([kept, fresh])
        return joined.take(np.argsort(np.concatenate([stored, unseen]), kind="stable"))

    @property
    def pairs_(self) -> PairValues | None:
        """Sparse layout: the learned values of the stored pairs, aligned with
        :attr:`pair_counts_` (completed with intervals and episodes to decide
        on first access); dense layout: ``None``."""
        check_is_fitted(self)
        if self._pairs_labelled is None:
            return None
        if self._pairs_complete is None:
            self._pairs_complete = complete_pairs(
                self._pairs_labelled, self._fitted_decision[1], episodes_needed=True
            )
        return self._pairs_complete

    def _stored_values(
        self, position: NDArray[np.int64], episodes_needed: bool, interval: bool = True
    ) -> PairValues:
        """The stored pairs at *position*, with their intervals (and episodes to decide)."""
        if self._pairs_complete is not None:
            found = self._pairs_complete.take(position)
            return found if episodes_needed else _without_needed(found)
        assert self._pairs_labelled is not None
        labelled = self._pairs_labelled.take(position)
        if not (interval or episodes_needed):
            return labelled
        return complete_pairs(labelled, self._fitted_decision[1], episodes_needed=episodes_needed)

    def _dense_values(self, a: NDArray[np.int64], o: NDArray[np.int64]) -> PairValues:
        c = self.counts_
        return PairValues(
            action=a,
            object=o,
            episodes=c.episodes[a, o],
            involved=c.involved[a, o],
            in_hand=c.in_hand[a, o],
            moved=c.moved[a, o],
            state_changed=c.state_changed[a, o],
            prior_alpha=self.prior_alpha_[a, o],
            prior_beta=self.prior_beta_[a, o],
            pseudo_alpha=self.pseudo_alpha_[a, o],
            pseudo_beta=self.pseudo_beta_[a, o],
            alpha=self.posterior_.alpha[a, o],
            beta=self.posterior_.beta[a, o],
            mean=self.mean_[a, o],
            lower=self.lower_[a, o],
            upper=self.upper_[a, o],
            labels=self.labels_[a, o],
            confidence=self.confidence_[a, o],
            masses=self.masses_[a, o],
            undecided=self.undecided_[a, o],
            episodes_needed=self.episodes_needed_[a, o],
        )

    @property
    def type_probability_(self) -> NDArray[np.float64]:
        """``(A, O, 8)`` probability that an episode of each action involves each
        object with each involvement type (type 0: not involved); see
        :mod:`semkg.involvement_types`. Computed on first use and kept."""
        check_is_fitted(self)
        if self._type_table is None:
            if self._type_inputs is None:  # sparse layout: from its dense views
                counts = self.counts_
                criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
                self._type_inputs = (counts.involved, self.type_counts_, self.type_model_, criteria)
            involved, type_counts, type_model, criteria = self._type_inputs
            self._type_table = type_probabilities(
                self.involvement_probability_, involved, type_counts, type_model, criteria
            )
        return self._type_table

    def _fold_prior(
        self,
        involved: NDArray[np.int64],
        episodes: NDArray[np.int64],
        start: HierarchicalPrior | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each pair's prior as this KB would fit it to other counts (the
        calibration's cross-validation folds); the hierarchical prior's
        search starts from *start* (default: this KB's prior)."""
        return refit_pair_prior(
            self.flat_prior,
            start if start is not None else self.hierarchical_prior_,
            (self.pseudo_alpha_, self.pseudo_beta_),
            involved,
            episodes,
        )

    @property
    def criterion_posteriors_(self) -> dict[str, BetaPosterior]:
        """``{criterion name: BetaPosterior}`` of each criterion's rate
        (each pair's global or hierarchical prior; pseudo-counts concern the
        involvement rate only)."""
        check_is_fitted(self)
        base_alpha = self.prior_alpha_ - self.pseudo_alpha_
        base_beta = self.prior_beta_ - self.pseudo_beta_
        n = self.counts_.episodes
        return {
            c.value: BetaPosterior(
                base_alpha + self.counts_.criterion(c), base_beta + n - self.counts_.criterion(c)
            )
            for c in CRITERIA
        }

    def _pseudo_arrays(self, counts: CountTable) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        alpha = np.zeros(counts.shape)
        beta = np.zeros(counts.shape)
        pseudo = self._pseudo_counts()
        if pseudo:
            a_index = {a: i for i, a in enumerate(counts.actions)}
            o_index = {o: j for j, o in enumerate(counts.objects)}
            for (action, obj), (a, b) in pseudo.items():
                i = _lookup(action, a_index, "action", "pseudo-counts name unknown action")
                j = _lookup(obj, o_index, "object", "pseudo-counts name unknown object")
                alpha[i, j], beta[i, j] = a, b
        return alpha, beta

    # -- fitted state -------------------------------------------------------

    @property
    def actions(self) -> tuple[str, ...]:
        """The known action names."""
        check_is_fitted(self)
        return self._names[0]

    @property
    def objects(self) -> tuple[str, ...]:
        """The known object names."""
        check_is_fitted(self)
        return self._names[1]

    @property
    def n_episodes_(self) -> int:
        """Number of episodes learned from (per action, the largest pair count
        when only counts were given)."""
        check_is_fitted(self)
        return int(self.action_episodes_.sum())

    def action_index(self, name: str) -> int:
        """Position of action *name*; raises :class:`UnknownNameError` with
        the nearest known names."""
        check_is_fitted(self)
        return _lookup(name, self._action_positions, "action")

    def object_index(self, name: str) -> int:
        """Position of object *name*; raises :class:`UnknownNameError` with
        the nearest known names."""
        check_is_fitted(self)
        return _lookup(name, self._object_positions, "object")

    def label(self, action: str, obj: str) -> Label:
        """The label of one pair."""
        return self.pair(action, obj).label

    def pair(self, action: str, obj: str) -> PairSummary:
        """Everything known about one pair."""
        return self._summary(self.action_index(action), self.object_index(obj))

    def _summary(self, i: int, j: int) -> PairSummary:
        return self._summaries(self.pair_values([i], [j]))[0]

    def _summaries(self, values: PairValues) -> list[PairSummary]:
        """One :class:`PairSummary` per entry of *values* (lists, not numpy scalars)."""
        actions, objects = self.actions, self.objects
        masses = values.masses.tolist()
        columns = zip(
            values.action.tolist(),
            values.object.tolist(),
            values.labels.tolist(),
            values.confidence.tolist(),
            values.alpha.tolist(),
            values.beta.tolist(),
            values.mean.tolist(),
            values.lower.tolist(),
            values.upper.tolist(),
            values.episodes.tolist(),
            values.involved.tolist(),
            values.in_hand.tolist(),
            values.moved.tolist(),
            values.state_changed.tolist(),
            values.undecided.tolist(),
            values.episodes_needed.tolist(),
            masses,
            strict=True,
        )
        return [
            PairSummary(
                action=actions[i],
                object=objects[j],
                label=LABELS[label],
                confidence=confidence,
                alpha=alpha,
                beta=beta,
                mean=mean,
                interval=(lower, upper),
                episodes=n,
                involved=k,
                in_hand=in_hand,
                moved=moved,
                state_changed=state_changed,
                undecided=undecided,
                episodes_needed=needed,
                masses=(mass[0], mass[1], mass[2]),
            )
            for (
                i,
                j,
                label,
                confidence,
                alpha,
                beta,
                mean,
                lower,
                upper,
                n,
                k,
                in_hand,
                moved,
                state_changed,
                undecided,
                needed,
                mass,
            ) in columns
        ]

    def to_records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per pair, actions outer, objects inner: a
        table view without pandas."""
        check_is_fitted(self)
        n_actions, n_objects = len(self.actions), len(self.objects)
        if self.layout_ == "sparse":
            self._check_dense_size("one record per pair")
        action, obj = np.divmod(np.arange(n_actions * n_objects, dtype=np.int64), max(n_objects, 1))
        return [summary.to_dict() for summary in self._summaries(self.pair_values(action, obj))]

    # -- the two questions --------------------------------------------------

    def objects_for(
        self, action: str, *, limit: int | None = None, offset: int = 0
    ) -> ObjectsForAction:
        """The objects of *action*: required first, then optional, then not
        required; within a label by decreasing posterior mean.

        Parameters
        ----------
        action
            The action's name.
        limit, offset
            A page of the answer: *limit* objects from position *offset*
            (default: every object). A paged answer also says how many
            objects there are in all and how many carry each label.
        """
        i = self.action_index(action)
        if limit is not None and limit < 1:
            raise ParameterError(f"limit must be at least 1, found {limit}")
        if offset < 0:
            raise ParameterError(f"offset must be 0 or more, found {offset}")
        values = self._row_values(i)
        # One lexsort and one tolist per column: this answers robots over
        # HTTP, so no per-object numpy scalar work, and the answer keeps
        # columns (its rows are made only if read).
        order = np.lexsort((np.arange(len(self.objects)), -values.mean, values.labels))
        page = order[offset:] if limit is None else order[offset : offset + limit]
        if self.layout_ == "sparse":  # the intervals of the page only
            chosen = complete_pairs(
                values.take(page), self._fitted_decision[1], episodes_needed=False
            )
            gathered = [getattr(chosen, name) for name in _ANSWER_COLUMNS]
        else:  # only the columns of the answer, not every field of the pairs
            gathered = [getattr(values, name)[page] for name in _ANSWER_COLUMNS]
        labels, confidence, mean, lower, upper, episodes, involved, undecided = (
            column.tolist() for column in gathered
        )
        columns = ObjectColumns(
            object=self._object_names(page),
            label=labels,
            confidence=confidence,
            mean=mean,
            lower=lower,
            upper=upper,
            episodes=episodes,
            involved=involved,
            undecided=undecided,
        )
        paged = limit is not None or offset > 0
        label_counts = None
        if paged:
            tally = np.bincount(values.labels, minlength=len(LABELS)).tolist()
            label_counts = tuple((LABELS[c].value, n) for c, n in enumerate(tally))
        return ObjectsForAction.from_columns(
            self.actions[i],
            self.decision_rule.value,
            columns,
            total=len(order) if paged else None,
            offset=offset,
            label_counts=label_counts,
        )

    def _object_names(self, index: NDArray[np.int64]) -> list[str]:
        """The names of the objects at *index*."""
        objects = self.objects
        kept = self.__dict__.get("_object_name_array")
        # Kept with the tuple it was made from (a new fit makes a new one):
        # one gather per answer instead of a lookup per object.
        if kept is None or kept[0] is not objects:
            kept = self.__dict__["_object_name_array"] = (
                objects,
                np.asarray(objects, dtype=object),
            )
        found: list[str] = kept[1][index].tolist()
        return found

    def _row_values(self, i: int) -> PairValues:
        """Every object's values for action *i*, in object order: no episodes to decide,
        and for a sparse KB no credible intervals (NaN: objects_for adds its page's)."""
        n_objects = len(self.objects)
        if self.layout_ == "dense":
            c = self.counts_
            zeros = np.zeros(n_objects)
            return PairValues(
                action=np.full(n_objects, i, np.int64),
                object=np.arange(n_objects, dtype=np.int64),
                episodes=c.episodes[i],
                involved=c.involved[i],
                in_hand=c.in_hand[i],
                moved=c.moved[i],
                state_changed=c.state_changed[i],
                prior_alpha=self.prior_alpha_[i],
                prior_beta=self.prior_beta_[i],
                pseudo_alpha=self.pseudo_alpha_[i],
                pseudo_beta=self.pseudo_beta_[i],
                alpha=self.posterior_.alpha[i],
                beta=self.posterior_.beta[i],
                mean=self.mean_[i],
                lower=self.lower_[i],
                upper=self.upper_[i],
                labels=self.labels_[i],
                confidence=self.confidence_[i],
                masses=self.masses_[i],
                undecided=self.undecided_[i],
                episodes_needed=zeros,
            )
        return self.pair_values(
            np.full(n_objects, i, np.int64),
            np.arange(n_objects, dtype=np.int64),
            episodes_needed=False,
            interval=False,
        )

    def _required_of(self, i: int) -> NDArray[np.int64]:
        """The sorted indices of action *i*'s required objects (kept once computed)."""
        cache: dict[int, NDArray[np.int64]] = self.__dict__.setdefault("_required_cache", {})
        if i in cache:
            return cache[i]
        code = Label.REQUIRED.code
        if self.layout_ == "dense":
            found = np.flatnonzero(self.labels_[i] == code).astype(np.int64)
        else:
            labelled = self._pairs_labelled
            assert labelled is not None
            row = self.pair_counts_.row(i)
            stored = labelled.object[row][labelled.labels[row] == code]
            found = np.sort(np.concatenate([stored, self._unseen_required(i)]))
        cache[i] = found
        return found

    def _unseen_required(self, i: int) -> NDArray[np.int64]:
        """The objects a sparse KB does not store for action *i* whose prior alone
        makes the pair required.

        A required pair's mass above the *required* threshold is the largest of
        three, so at least 1/3. Under a Beta prior of fixed concentration that
        mass grows with the prior mean, so only objects whose logit
        ``c + u_a + v_o`` reaches the point where it is 1/3 can be required:
        those are found by binary search over the sorted object effects and
        then decided exactly; no other pair is touched.
        """
        empty = np.zeros(0, np.int64)
        rule, thresholds = self._fitted_decision
        if rule is DecisionRule.THESIS:
            return empty  # a pair with no episodes is not required under the thesis rule
        flat, hierarchical = self._pair_prior.flat, self._pair_prior.hierarchical
        if flat is not None:
            one = decide_pairs(
                np.zeros(1, np.int64),
                np.zeros(1, np.int64),
                None,
                (np.full(1, flat.alpha), np.full(1, flat.beta)),
                None,
                rule,
                thresholds,
                episodes_needed=False,
            )
            if one.labels[0] != Label.REQUIRED.code:
                return empty
            candidates = np.arange(len(self.objects), dtype=np.int64)
        else:
            assert hierarchical is not None
            order = self.__dict__.get("_effect_order")
            if order is None:
                threshold = _required_logit(hierarchical.concentration, thresholds.required)
                by_effect = np.argsort(hierarchical.object_effects, kind="stable")
                order = (threshold, by_effect, hierarchical.object_effects[by_effect])
                self.__dict__["_effect_order"] = order
            threshold, by_effect, sorted_effects = order
            if threshold is None:
                return empty
            # A small margin: the exact decision below has the last word.
            needed = threshold - hierarchical.intercept - hierarchical.action_effects[i] - 1e-6
            candidates = np.sort(by_effect[np.searchsorted(sorted_effects, needed) :])
        rows = np.full(candidates.size, i, np.int64)
        unseen = self.pair_counts_.find(rows, candidates) < 0
        candidates = candidates[unseen]
        if candidates.size == 0:
            return empty
        values = self.pair_values(rows[unseen], candidates, episodes_needed=False)
        return np.asarray(candidates[values.labels == Label.REQUIRED.code], np.int64)

    def actions_for(
        self, observed: Observed, *, closed_world: bool = False, limit: int | None = None
    ) -> ActionsForObjects:
        """The posterior over actions given the objects in view.

        Parameters
        ----------
        observed
            Object names, each involved in some way (``["knife", "apple"]``);
            or a mapping from object to its involvement type, the
            three-digit code of the episodes table (``{"knife": "110",
            "apple": "001"}``: in hand, moved, state changed) or a dict of
            the three booleans; ``None`` as a value means "involved, type
            not known".
        closed_world
            False (default): objects not given are unobserved. True: every
            other object the KB knows was present and not involved.
        limit
            Only the *limit* most probable actions (default: every action);
            the answer then says how many actions there are in all.

        Returns
        -------
        ActionsForObjects
            Every action (or the *limit* first) with its posterior
            probability, most probable first. The model, its calibration and the action prior are
            described in :mod:`semkg.recognition`.

        Raises
        ------
        UnknownNameError
            For an object the KB does not know.
        ParameterError
            For an empty object set or a malformed involvement type.
        """
        if limit is not None and limit < 1:
            raise ParameterError(f"limit must be at least 1, found {limit}")
        batch, columns = self._observations([observed])
        scores_row = self._scorer.log_score(batch, closed_world=closed_world)
        probability = np.exp(normalise_log_scores(scores_row)[0])
        log_score = scores_row[0]
        given = frozenset(columns)
        actions = self.actions
        kept = self.__dict__.get("_action_name_rank")
        if kept is None or kept[0] is not actions:
            # Each action's place in name order, for ties; kept with the
            # tuple it was made from (a new fit makes a new one).
            rank = np.empty(len(actions), np.int64)
            rank[np.argsort(np.asarray(actions, dtype=object), kind="stable")] = np.arange(
                len(actions)
            )
            kept = self.__dict__["_action_name_rank"] = (actions, rank)
        rank = kept[1]
        order = np.lexsort((rank, -probability))
        chosen = (order if limit is None else order[:limit]).tolist()
        chosen_probability = probability[chosen].tolist()
        chosen_log_score = log_score[chosen].tolist()

        def line(r: int) -> ActionScore:
            i = chosen[r]
            return ActionScore(
                action=actions[i],
                probability=chosen_probability[r],
                log_score=chosen_log_score[r],
                required_missing=LazyNames(partial(self._missing, i, given)),
            )

        # Most probable first, ties by name; each line made when read (a KB
        # of 10^4 actions is mostly asked for its first few).
        scores = LazyItems(len(chosen), line)
        return ActionsForObjects(
            objects=tuple(self.objects[j] for j in columns),
            closed_world=closed_world,
            actions=scores,
            total=len(actions) if limit is not None else None,
        )

    def _missing(self, i: int, given: frozenset[int]) -> tuple[str, ...]:
        """Action *i*'s required objects that are not among *given*."""
        cache: dict[int, tuple[frozenset[int], tuple[str, ...]]] = self.__dict__.setdefault(
            "_required_names", {}
        )
        kept = cache.get(i)
        if kept is None:
            objects = self.objects
            index = self._required_of(i).tolist()
            kept = cache[i] = (frozenset(index), tuple(objects[j] for j in index))
        required, names = kept
        # The objects in view are a few: most actions require none of them,
        # and their answer is the kept tuple.
        if given.isdisjoint(required):
            return names
        return tuple(
            name
            for j, name in zip(self._required_of(i).tolist(), names, strict=True)
            if j not in given
        )

    def action_log_posterior(
        self, batch: Observations, *, closed_world: bool = False
    ) -> NDArray[np.float64]:
        """``(N, A)`` log posterior over actions of a batch of observations.

        The vectorised form of :meth:`actions_for` (the same scorer), for
        evaluating many episodes at once; *batch* indexes this KB's objects
        (see :meth:`semkg.recognition.Observations.from_episodes`).
        """
        check_is_fitted(self)
        return self._scorer.log_posterior(batch, closed_world=closed_world)

    def _observations(self, observed_list: Sequence[Observed]) -> tuple[Observations, list[int]]:
        """Observations of this KB's objects; the columns of the last one."""
        check_is_fitted(self)
        rows: list[int] = []
        objs: list[int] = []
        kinds: list[int] = []
        columns: list[int] = []
        for r, observed in enumerate(observed_list):
            if isinstance(observed, str):
                observed = [observed]
            if not observed:
                raise ParameterError("actions_for needs at least one object")
            items = (
                list(observed.items())
                if isinstance(observed, Mapping)
                else [(name, None) for name in observed]
            )
            seen: dict[int, int] = {}
            for name, flags in items:
                j = self.object_index(str(name))
                kind = -1 if flags is None else parse_type(flags)
                if kind == 0:
                    raise ParameterError(
                        f"object {name!r} given as not involved (000): leave it out, or use "
                        "closed_world=True"
                    )
                if j in seen and seen[j] != kind:
                    raise ParameterError(f"object {name!r} given twice with different types")
                seen[j] = kind
            columns = list(seen)
            for j, kind in seen.items():
                rows.append(r)
                objs.append(j)
                kinds.append(kind)
        batch = Observations(
            len(observed_list),
            np.asarray(rows, np.intp),
            np.asarray(objs, np.intp),
            np.asarray(kinds, np.intp),
        )
        return batch, columns

    # -- the thesis's deterministic algorithms ------------------------------

    def thesis_objects_for(self, action: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Thesis Algorithm 2: the required and the optional objects of *action*."""
        answer = self.objects_for(action)
        return answer.with_label(Label.REQUIRED), answer.with_label(Label.OPTIONAL)

    def thesis_actions_for(self, objects: Sequence[str]) -> tuple[ThesisActionMatch, ...]:
        """Thesis Algorithm 3: actions for which the given objects are
        required or optional.

        Actions are ranked by how many given objects they require or may use,
        then by how many they require; actions matching none are left out.
        """
        columns = list(dict.fromkeys(self.object_index(o) for o in objects))
        n_actions = len(self.actions)
        grid = self.pair_values(
            np.repeat(np.arange(n_actions, dtype=np.int64), len(columns)),
            np.tile(np.asarray(columns, np.int64), n_actions),
            episodes_needed=False,
        )
        by_action = grid.labels.reshape(n_actions, len(columns)).tolist()
        matches = []
        for i, action in enumerate(self.actions):
            codes = dict(zip(columns, by_action[i], strict=True))
            required = tuple(self.objects[j] for j in columns if codes[j] == Label.REQUIRED.code)
            optional = tuple(self.objects[j] for j in columns if codes[j] == Label.OPTIONAL.code)
            if required or optional:
                matches.append(ThesisActionMatch(action, required, optional))
        matches.sort(key=lambda m: (-m.matched, -len(m.required), m.action))
        return tuple(matches)

    # -- comparison ---------------------------------------------------------

    def equals(self, other: KnowledgeBase) -> bool:
        """True when both KBs have the same settings and the same evidence
        (and therefore the same posteriors and labels)."""
        check_is_fitted(self)
        check_is_fitted(other)
        same_settings = (
            self.decision_rule == other.decision_rule
            and self.flat_prior == other.flat_prior
            and self.thresholds == other.thresholds
            and self.action_prior == other.action_prior
            and self.temperatures_ == other.temperatures_
            and np.array_equal(self.action_episodes_, other.action_episodes_)
            and _same_optional(self.type_counts_, other.type_counts_)
            and _same_optional(self.size_counts_, other.size_counts_)
        )
        mine, theirs = self._evidence_pairs(), other._evidence_pairs()
        if not same_settings or not mine.equals(theirs):
            return False
        if mine.unmeasured != theirs.unmeasured:
            return False
        return self.nonzero_pseudo_counts() == other.nonzero_pseudo_counts() and _taxonomy_links(
            self
        ) == _taxonomy_links(other)

    def _evidence_pairs(self) -> PairCounts:
        """The counts of the pairs with at least one episode, in either layout."""
        if self.layout_ == "dense":
            return PairCounts.from_table(self.counts_)
        pairs = self.pair_counts_
        return pairs.take(np.flatnonzero(pairs.episodes > 0))

    def nonzero_pseudo_counts(self) -> PseudoCounts:
        """The per-pair pseudo-counts in effect (pairs with any)."""
        check_is_fitted(self)
        if self._pairs_labelled is not None:
            values = self._pairs_labelled
            keep = np.flatnonzero((values.pseudo_alpha != 0) | (values.pseudo_beta != 0))
            return {
                (self.actions[int(values.action[p])], self.objects[int(values.object[p])]): (
                    float(values.pseudo_alpha[p]),
                    float(values.pseudo_beta[p]),
                )
                for p in keep.tolist()
            }
        result: PseudoCounts = {}
        for i, j in zip(
            *np.nonzero((self.pseudo_alpha_ != 0) | (self.pseudo_beta_ != 0)), strict=False
        ):
            result[(self.actions[i], self.objects[j])] = (
                float(self.pseudo_alpha_[i, j]),
                float(self.pseudo_beta_[i, j]),
            )
        return result

    def __repr__(self) -> str:
        fitted = (
            f", {len(self.actions)} actions x {len(self.objects)} objects"
            if _is_fitted(self)
            else ", not fitted"
        )
        return f"KnowledgeBase(rule={self.rule!r}, prior={str(self.prior)!r}{fitted})"

    def _repr_html_(self) -> str:
        """Jupyter display: a compact table coloured by label (see :mod:`semkg.display`)."""
        from semkg.display import kb_html

        return kb_html(self)


def check_is_fitted(kb: KnowledgeBase) -> None:
    """Raise :class:`~semkg.errors.NotFittedError` unless ``kb`` has been fitted.

    Every consumer of a KB (writers, exports, plots, queries) calls this first,
    so an unfitted KB fails with one message rather than an ``AttributeError``.

    Parameters
    ----------
    kb : KnowledgeBase
        The knowledge base to check.

    Raises
    ------
    NotFittedError
        If ``kb.fit`` (or a reader such as :func:`semkg.read_kb`) has not run.

    Examples
    --------
    >>> from semkg import KnowledgeBase, NotFittedError
    >>> try:
    ...     check_is_fitted(KnowledgeBase())
    ... except NotFittedError as error:
    ...     print(error)
    this KnowledgeBase is not fitted yet: call fit(episodes) first
    """
    if not _is_fitted(kb):
        raise NotFittedError("this KnowledgeBase is not fitted yet: call fit(episodes) first")


def _is_fitted(kb: KnowledgeBase) -> bool:
    # Read the instance dict: a sparse KB's dense views must not be built to answer this.
    return "_names" in vars(kb)


def _deprecated(old: str, new: str) -> None:
    warnings.warn(
        f"KnowledgeBase.{old} is deprecated and will be removed in semkg 0.3; use "
        f"KnowledgeBase.{new} (a parameter, not learned state)",
        DeprecationWarning,
        stacklevel=3,
    )


def _same_optional(a: NDArray[Any] | None, b: NDArray[Any] | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(a, b))


def _taxonomy_links(kb: KnowledgeBase) -> list[tuple[str, str]]:
    taxonomy = getattr(kb, "taxonomy_", None)
    return sorted(taxonomy.links()) if taxonomy is not None else []


def _required_logit(concentration: float, required: float) -> float | None:
    """The prior logit below which a zero-count pair's mass above *required* is
    under 1/3 (so it cannot be required); ``None`` when it never reaches 1/3."""
    from scipy import special

    def mass(logit: float) -> float:
        mean = float(special.expit(logit))
        alpha, beta = concentration * mean, concentration * (1.0 - mean)
        return float(special.betainc(beta, alpha, 1.0 - required))

    low, high = -60.0, 60.0
    if mass(high) < 1.0 / 3.0:
        return None
    for _ in range(200):
        middle = 0.5 * (low + high)
        if mass(middle) < 1.0 / 3.0:
            low = middle
        else:
            high = middle
    return low


def _without_needed(values: PairValues) -> PairValues:
    """*values* with no episodes-to-decide figures (as a fresh computation without them)."""
    return replace(values, episodes_needed=np.zeros(len(values)))


def _as_pairs(counts: CountTable | PairCounts) -> PairCounts:
    return counts if isinstance(counts, PairCounts) else PairCounts.from_table(counts)


def _as_evidence(data: Evidence) -> tuple[CountTable | PairCounts, EpisodeSet | None]:
    if isinstance(data, EpisodeSet):
        return data.counts(), data
    if isinstance(data, (CountTable, PairCounts)):
        return data, None
    paths = [data] if isinstance(data, (str, os.PathLike)) else list(data)
    table = load_pair_tables(paths)
    if isinstance(table, EpisodeSet):
        return table.counts(), table
    return table, None


def _normalise(name: str) -> str:
    """Case, underscores, hyphens and camel humps do not distinguish names."""
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", " ", name)
    return re.sub(r"[\s_\-]+", " ", spaced).strip().lower()


def _lookup(name: str, index: Mapping[str, int], kind: str, context: str | None = None) -> int:
    """Index of *name*, tolerant to case and separators; a helpful error otherwise."""
    if name in index:
        return index[name]
    wanted = _normalise(name)
    loose = [known for known in index if _normalise(known) == wanted]
    if len(loose) == 1:
        return index[loose[0]]
    by_normal = {_normalise(known): known for known in index}
    close = difflib.get_close_matches(name, list(index), n=3, cutoff=0.5) or [
        by_normal[n] for n in difflib.get_close_matches(wanted, list(by_normal), n=3, cutoff=0.5)
    ]
    if not close and wanted:
        close = [known for normal, known in by_normal.items() if wanted in normal][:3]
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    prefix = f"{context}: " if context else ""
    raise UnknownNameError(f"{prefix}unknown {kind} {name!r}{hint}")
