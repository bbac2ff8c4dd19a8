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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.answers import (
    ActionScore,
    ActionsForObjects,
    ObjectInvolvement,
    ObjectsForAction,
    PairSummary,
    ThesisActionMatch,
)
from semkg.episodes import CRITERIA, CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError, NotFittedError, ParameterError, UnknownNameError
from semkg.hierarchy import HierarchicalPrior, fit_hierarchical_prior
from semkg.involvement_types import (
    TypeModel,
    base_distribution,
    fit_type_model,
    parse_type,
    type_probabilities,
)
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
from semkg.stats import (
    LABELS,
    BetaPosterior,
    DecisionRule,
    Label,
    Thresholds,
    decide,
)
from semkg.tables import load_tables
from semkg.taxonomy import Taxonomy, expand_episodes, load_taxonomy

__all__ = ["ActionPrior", "KnowledgeBase", "check_is_fitted"]

Evidence = EpisodeSet | CountTable | str | os.PathLike[str] | Sequence[str | os.PathLike[str]]

ActionPrior = str

#: What :meth:`KnowledgeBase.actions_for` accepts: object names (each
#: involved in some way), or ``{object: type}`` with the three-digit
#: involvement type ``"110"``, a dict of the three flags, or ``None``.
Observed = Sequence[str] | Mapping[str, "str | Mapping[str, object] | None"]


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
            tables to read (see :func:`semkg.tables.load_tables`).
        """
        counts, episodes = self._evidence(data)
        self._learn(counts, episodes)
        return self

    def _fit_restored(self, counts: CountTable, restored: RestoredState) -> KnowledgeBase:
        """Rebuild a stored KB from its counts and the learned state it records
        (used by :mod:`semkg.rdf`): the same KB as the fit that wrote it."""
        # The counts hold the taxonomy's classes already: only the parameter is resolved.
        self.taxonomy_: Taxonomy | None = self._taxonomy()
        self._learn(counts, None, restored)
        return self

    def partial_fit(self, data: Evidence) -> KnowledgeBase:
        """Add more episodes; gives exactly the KB that fitting all at once gives.

        The Beta posterior is conjugate, so pooling counts is all it takes.
        """
        if not hasattr(self, "counts_"):
            return self.fit(data)
        counts, episodes = self._evidence(data)
        pooled_episodes = None
        if self.episodes_ is not None and episodes is not None:
            try:
                pooled_episodes = self.episodes_.concat(episodes)
            except ValueError as err:
                raise EpisodeFormatError(str(err)) from err
        pooled = self.counts_ + counts
        if pooled_episodes is not None:
            pooled = pooled_episodes.counts()
        self._learn(pooled, pooled_episodes)
        return self

    def _evidence(self, data: Evidence) -> tuple[CountTable, EpisodeSet | None]:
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
        if self.action_prior not in ACTION_PRIORS:
            raise ParameterError(
                f"action_prior must be one of {', '.join(ACTION_PRIORS)}, "
                f"found {self.action_prior!r}"
            )
        pseudo_alpha, pseudo_beta = self._pseudo_arrays(counts)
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
        )
        posterior = decision.posterior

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
        self.episodes_needed_ = decision.episodes_needed
        self.mean_ = np.asarray(posterior.mean(), np.float64)
        self.lower_ = decision.lower
        self.upper_ = decision.upper
        self._learn_recognition(counts, episodes, restored)

    def _learn_recognition(
        self, counts: CountTable, episodes: EpisodeSet | None, restored: RestoredState | None
    ) -> None:
        """The involvement-type model, action prior, size term and calibrated temperatures."""
        if restored is not None:
            type_counts = restored.type_counts
            gamma = restored.type_concentration
            base = base_distribution(type_counts) if type_counts is not None else None
            type_model = (
                TypeModel(base, float(gamma)) if base is not None and gamma is not None else None
            )
            temperatures = restored.temperatures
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
            temperatures = (
                fit_temperatures(episodes, self._fold_prior, self.action_prior)
                if episodes is not None
                else Temperatures()
            )
        criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
        self.type_counts_ = type_counts
        self.type_model_ = type_model
        self.action_episodes_ = np.asarray(action_episodes, np.int64)
        self.action_log_prior_ = action_log_prior(self.action_episodes_, self.action_prior)
        self.temperatures_ = temperatures
        self.involvement_probability_ = involvement_probability(
            self.mean_, counts.episodes, self.action_episodes_
        )
        self._type_table: NDArray[np.float64] | None = None
        self._type_inputs = (counts.involved, type_counts, type_model, criteria)
        self.size_counts_ = size_counts
        sizes = (
            fit_size_model(self.involvement_probability_, size_counts)
            if size_counts is not None
            else None
        )
        self.size_model_ = sizes
        self._scorer = self._build_scorer()

    def _build_scorer(self) -> ActionScorer:
        """The one action scorer, over the fitted recognition state."""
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
        if "involvement_probability_" in state:  # fitted
            self._scorer = self._build_scorer()

    @property
    def type_probability_(self) -> NDArray[np.float64]:
        """``(A, O, 8)`` probability that an episode of each action involves each
        object with each involvement type (type 0: not involved); see
        :mod:`semkg.involvement_types`. Computed on first use and kept."""
        check_is_fitted(self)
        if self._type_table is None:
            involved, type_counts, type_model, criteria = self._type_inputs
            self._type_table = type_probabilities(
                self.involvement_probability_, involved, type_counts, type_model, criteria
            )
        return self._type_table

    def _fold_prior(
        self, involved: NDArray[np.int64], episodes: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each pair's prior as this KB would fit it to other counts (the
        calibration's cross-validation folds)."""
        flat = self.flat_prior
        if flat is not None:
            base_alpha = np.full(involved.shape, flat.alpha)
            base_beta = np.full(involved.shape, flat.beta)
        else:
            # Calibration needs the fold's prior, not its last digits: a looser stop.
            fold = fit_hierarchical_prior(
                involved, episodes, start=self.hierarchical_prior_, tolerance=1e-8
            )
            base_alpha, base_beta = fold.alpha(), fold.beta()
        return base_alpha + self.pseudo_alpha_, base_beta + self.pseudo_beta_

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
        return self.counts_.actions

    @property
    def objects(self) -> tuple[str, ...]:
        """The known object names."""
        check_is_fitted(self)
        return self.counts_.objects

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
        return LABELS[int(self.labels_[self.action_index(action), self.object_index(obj)])]

    def pair(self, action: str, obj: str) -> PairSummary:
        """Everything known about one pair."""
        return self._summary(self.action_index(action), self.object_index(obj))

    def _summary(self, i: int, j: int) -> PairSummary:
        c = self.counts_
        return PairSummary(
            action=c.actions[i],
            object=c.objects[j],
            label=LABELS[int(self.labels_[i, j])],
            confidence=float(self.confidence_[i, j]),
            alpha=float(self.posterior_.alpha[i, j]),
            beta=float(self.posterior_.beta[i, j]),
            mean=float(self.mean_[i, j]),
            interval=(float(self.lower_[i, j]), float(self.upper_[i, j])),
            episodes=int(c.episodes[i, j]),
            involved=int(c.involved[i, j]),
            in_hand=int(c.in_hand[i, j]),
            moved=int(c.moved[i, j]),
            state_changed=int(c.state_changed[i, j]),
            undecided=bool(self.undecided_[i, j]),
            episodes_needed=float(self.episodes_needed_[i, j]),
            masses=(
                float(self.masses_[i, j, 0]),
                float(self.masses_[i, j, 1]),
                float(self.masses_[i, j, 2]),
            ),
        )

    def to_records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per pair, actions outer, objects inner: a
        table view without pandas."""
        check_is_fitted(self)
        return [
            self._summary(i, j).to_dict()
            for i in range(len(self.actions))
            for j in range(len(self.objects))
        ]

    # -- the two questions --------------------------------------------------

    def objects_for(self, action: str) -> ObjectsForAction:
        """The objects of *action*: required first, then optional, then not
        required; within a label by decreasing posterior mean."""
        i = self.action_index(action)
        # One lexsort and one tolist per column: this answers robots over
        # HTTP, so no per-object numpy scalar work.
        order = np.lexsort((np.arange(len(self.objects)), -self.mean_[i], self.labels_[i]))
        labels = self.labels_[i, order].tolist()
        confidence = self.confidence_[i, order].tolist()
        mean = self.mean_[i, order].tolist()
        lower = self.lower_[i, order].tolist()
        upper = self.upper_[i, order].tolist()
        episodes = self.counts_.episodes[i, order].tolist()
        involved = self.counts_.involved[i, order].tolist()
        undecided = self.undecided_[i, order].tolist()
        objects = self.objects  # a checked property: read once, not per row
        rows = [
            ObjectInvolvement(
                object=objects[j],
                label=LABELS[labels[r]],
                confidence=confidence[r],
                mean=mean[r],
                interval=(lower[r], upper[r]),
                episodes=episodes[r],
                involved=involved[r],
                undecided=undecided[r],
            )
            for r, j in enumerate(order.tolist())
        ]
        return ObjectsForAction(
            action=self.actions[i], rule=self.decision_rule.value, objects=tuple(rows)
        )

    def actions_for(self, observed: Observed, *, closed_world: bool = False) -> ActionsForObjects:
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

        Returns
        -------
        ActionsForObjects
            Every action with its posterior probability, most probable
            first. The model, its calibration and the action prior are
            described in :mod:`semkg.recognition`.

        Raises
        ------
        UnknownNameError
            For an object the KB does not know.
        ParameterError
            For an empty object set or a malformed involvement type.
        """
        batch, columns = self._observations([observed])
        scores_row = self._scorer.log_score(batch, closed_world=closed_world)
        probability = np.exp(normalise_log_scores(scores_row)[0])
        log_score = scores_row[0]
        given = set(columns)
        required_code = Label.REQUIRED.code
        scores = [
            ActionScore(
                action=self.actions[i],
                probability=float(probability[i]),
                log_score=float(log_score[i]),
                required_missing=tuple(
                    self.objects[j]
                    for j in np.flatnonzero(self.labels_[i] == required_code)
                    if j not in given
                ),
            )
            for i in range(len(self.actions))
        ]
        scores.sort(key=lambda s: (-s.probability, s.action))
        return ActionsForObjects(
            objects=tuple(self.objects[j] for j in columns),
            closed_world=closed_world,
            actions=tuple(scores),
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
        matches = []
        for i, action in enumerate(self.actions):
            codes = self.labels_[i]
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
        if not same_settings or not self.counts_.equals(other.counts_):
            return False
        if self.counts_.unmeasured != other.counts_.unmeasured:
            return False
        return self.nonzero_pseudo_counts() == other.nonzero_pseudo_counts() and _taxonomy_links(
            self
        ) == _taxonomy_links(other)

    def nonzero_pseudo_counts(self) -> PseudoCounts:
        """The per-pair pseudo-counts in effect (pairs with any)."""
        check_is_fitted(self)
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
            if hasattr(self, "counts_")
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
    if not hasattr(kb, "counts_"):
        raise NotFittedError("this KnowledgeBase is not fitted yet: call fit(episodes) first")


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


def _as_evidence(data: Evidence) -> tuple[CountTable, EpisodeSet | None]:
    if isinstance(data, EpisodeSet):
        return data.counts(), data
    if isinstance(data, CountTable):
        return data, None
    paths = [data] if isinstance(data, (str, os.PathLike)) else list(data)
    table = load_tables(paths)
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
