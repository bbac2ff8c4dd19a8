"""Figures of the knowledge base (matplotlib, object-oriented API only).

Every function returns a :class:`matplotlib.figure.Figure` built without
``pyplot``: no global figure registry, no interactive backend, nothing left
behind between calls (a server or a test can draw thousands). In Jupyter a
``Figure`` displays itself; :func:`save_figure` writes it as PNG, SVG or
PDF. Pass ``ax=`` to draw into an axes of your own figure instead.

:func:`heatmap`
    P(required), posterior mean or confidence per action x object, with the
    labels written in the cells.
:func:`posterior`
    posterior densities of chosen pairs, their credible intervals shaded,
    and the decision thresholds.
:func:`reliability`
    reliability diagram of held-out predictions (a
    :class:`semkg.evaluation.Evaluation`, or predicted probabilities and
    outcomes).
:func:`object_action_graph`
    the bipartite graph of required and optional pairs (networkx).

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> kb = KnowledgeBase().fit(thesis_episodes())
>>> fig = heatmap(kb, value="p_required")
>>> [round(x) for x in fig.get_size_inches() * fig.dpi]
[900, 500]
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from semkg._extras import raise_missing

try:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
except ImportError as err:
    raise_missing(err, "semkg.plot", "plot")

from semkg._atomic import atomic_write
from semkg.display import LABEL_COLOURS
from semkg.errors import ParameterError
from semkg.stats import LABELS, BetaPosterior, Label

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from semkg.evaluation import Evaluation
    from semkg.kb import KnowledgeBase

__all__ = [
    "HeatmapValue",
    "heatmap",
    "object_action_graph",
    "parse_pairs",
    "posterior",
    "reliability",
    "save_figure",
]

_SHORT = {Label.REQUIRED: "R", Label.OPTIONAL: "O", Label.NOT_REQUIRED: ""}


class HeatmapValue(str, Enum):
    """What the cells of :func:`heatmap` show."""

    P_REQUIRED = "p_required"
    MEAN = "mean"
    CONFIDENCE = "confidence"


def _figure(ax: Axes | None, size: tuple[float, float], dpi: float) -> tuple[Figure, Axes]:
    if ax is not None:
        figure = ax.get_figure()
        if not isinstance(figure, Figure):
            raise ParameterError("ax must belong to a matplotlib Figure")
        return figure, ax
    figure = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.add_subplot()


def save_figure(figure: Figure, path: str | os.PathLike[str]) -> Path:
    """Write *figure* to *path* at its own size and dpi (format from the suffix)."""
    target = Path(path)
    # Through a temporary file: a failed write leaves no half-written image.
    with atomic_write(target, binary=True) as handle:
        figure.savefig(handle, dpi=figure.dpi, format=target.suffix.lstrip(".").lower() or "png")
    return target


def heatmap(
    kb: KnowledgeBase,
    *,
    value: HeatmapValue | str = HeatmapValue.P_REQUIRED,
    ax: Axes | None = None,
    size: tuple[float, float] = (9.0, 5.0),
    dpi: float = 100.0,
    annotate: bool | None = None,
) -> Figure:
    """Actions (rows) x objects (columns), coloured by *value*.

    Parameters
    ----------
    value
        ``"p_required"`` (posterior mass of the required region),
        ``"mean"`` (posterior mean involvement rate) or ``"confidence"``.
    annotate
        Write the label letter (R, O) and the value in each cell; by default
        when the KB has at most 400 pairs.
    """
    from semkg.kb import check_is_fitted

    check_is_fitted(kb)
    kind = HeatmapValue(value)
    values = {
        HeatmapValue.P_REQUIRED: kb.masses_[..., 0],
        HeatmapValue.MEAN: kb.mean_,
        HeatmapValue.CONFIDENCE: kb.confidence_,
    }[kind]
    figure, axes = _figure(ax, size, dpi)
    image = axes.imshow(
        values, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto", interpolation="nearest"
    )
    n_a, n_o = values.shape
    small = n_a * n_o <= 400 if annotate is None else annotate
    if n_o <= 60:
        axes.set_xticks(range(n_o), kb.objects, rotation=45, ha="right")
    if n_a <= 60:
        axes.set_yticks(range(n_a), kb.actions)
    if small:
        for i in range(n_a):
            for j in range(n_o):
                label = LABELS[int(kb.labels_[i, j])]
                text = f"{_SHORT[label]}\n{values[i, j]:.2f}".strip()
                colour = "black" if values[i, j] > 0.6 else "white"
                axes.text(j, i, text, ha="center", va="center", fontsize=7, color=colour)
    title = {
        HeatmapValue.P_REQUIRED: "P(required)",
        HeatmapValue.MEAN: "posterior mean involvement rate",
        HeatmapValue.CONFIDENCE: "confidence of the label",
    }[kind]
    axes.set_title(f"{title} (R required, O optional)" if small else title)
    figure.colorbar(image, ax=axes, shrink=0.9)
    return figure


def parse_pairs(kb: KnowledgeBase, specs: Sequence[str]) -> list[tuple[str, str]]:
    """``"action:object"`` strings as checked ``(action, object)`` names.

    Raises
    ------
    ParameterError
        For a string without ``:``.
    UnknownNameError
        For a name the KB does not know (with the nearest names).
    """
    pairs = []
    for spec in specs:
        action, sep, obj = spec.rpartition(":")
        if not sep or not action.strip() or not obj.strip():
            raise ParameterError(f"a pair is 'ACTION:OBJECT', found {spec!r}")
        i, j = kb.action_index(action.strip()), kb.object_index(obj.strip())
        pairs.append((kb.actions[i], kb.objects[j]))
    return pairs


def posterior(
    kb: KnowledgeBase,
    pairs: Sequence[tuple[str, str]],
    *,
    ax: Axes | None = None,
    size: tuple[float, float] = (8.0, 4.5),
    dpi: float = 100.0,
) -> Figure:
    """Posterior densities of the involvement rate of *pairs*.

    Each pair's credible interval (the KB's level) is shaded; dashed lines
    mark the not-required and required thresholds.
    """
    from semkg.kb import check_is_fitted

    check_is_fitted(kb)
    if not pairs:
        raise ParameterError("posterior() needs at least one (action, object) pair")
    figure, axes = _figure(ax, size, dpi)
    theta = np.linspace(0.0, 1.0, 501)
    thresholds = kb.thresholds
    colours = [f"C{k % 10}" for k in range(len(pairs))]
    for (action, obj), colour in zip(pairs, colours, strict=False):
        i, j = kb.action_index(action), kb.object_index(obj)
        single = BetaPosterior(kb.posterior_.alpha[i, j], kb.posterior_.beta[i, j])
        density = np.nan_to_num(np.asarray(single.pdf(theta), dtype=float), posinf=0.0)
        lower, upper = float(kb.lower_[i, j]), float(kb.upper_[i, j])
        label = LABELS[int(kb.labels_[i, j])].value.replace("_", " ")
        axes.plot(
            theta,
            density,
            color=colour,
            label=f"{action} × {obj}: {label} ({kb.confidence_[i, j]:.2f})",
        )
        inside = (theta >= lower) & (theta <= upper)
        axes.fill_between(theta[inside], density[inside], color=colour, alpha=0.2)
    for x, name, side in (
        (thresholds.not_required, "not required ≤", "right"),
        (thresholds.required, "required ≥", "left"),
    ):
        axes.axvline(x, color="0.3", linestyle="--", linewidth=1)
        axes.text(
            x,
            0.98,
            f" {name} {x:g} ",
            transform=axes.get_xaxis_transform(),
            fontsize=8,
            va="top",
            ha="left" if side == "left" else "right",
            color="0.3",
        )
    axes.set_xlim(0, 1)
    axes.set_ylim(bottom=0)
    axes.set_xlabel("involvement rate θ")
    axes.set_ylabel("posterior density")
    axes.set_title(f"posteriors with {thresholds.credible:.0%} credible intervals")
    axes.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.9))
    return figure


def reliability(
    evaluation: Evaluation | None = None,
    *,
    method: str = "names_closed",
    predicted: ArrayLike | None = None,
    observed: ArrayLike | None = None,
    bins: int = 10,
    ax: Axes | None = None,
    size: tuple[float, float] = (5.5, 5.5),
    dpi: float = 100.0,
) -> Figure:
    """Reliability diagram: observed frequency against predicted probability.

    Give a :class:`semkg.evaluation.Evaluation` and a *method*: one of the
    action posterior's (``"names_open"``, ``"names_closed"`` (default),
    ``"types_open"``, ``"types_closed"``: the top-1 probability against
    how often the top action was right) or ``"objects"`` (the predictive
    involvement probabilities of the objects); or arrays of *predicted*
    probabilities and boolean *observed* outcomes (binned with
    :func:`semkg.evaluation.calibration`). Marker area is proportional to
    the predictions in each bin.
    """
    from semkg.evaluation import POSTERIOR_METHODS, Method, calibration

    x_label = "predicted probability of involvement"
    if evaluation is not None:
        if method == "objects":
            table, brier, ece = evaluation.reliability, evaluation.brier, evaluation.ece
            title = "objects"
        else:
            try:
                chosen = Method(method)
            except ValueError:
                chosen = None
            if chosen not in POSTERIOR_METHODS:
                names = ", ".join([m.value for m in POSTERIOR_METHODS] + ["objects"])
                raise ParameterError(f"method must be one of {names}, found {method!r}")
            scores = evaluation.action(chosen)
            table, brier, ece = scores.reliability, scores.brier, scores.ece
            title = f"action posterior, {chosen.value.replace('_', ' ')}"
            x_label = "probability of the top action"
    elif predicted is not None and observed is not None:
        p = np.asarray(predicted, dtype=np.float64)
        y = np.asarray(observed, dtype=bool)
        if p.shape != y.shape or p.size == 0:
            raise ParameterError("predicted and observed must be non-empty and of equal shape")
        brier, ece, table = calibration(p, y, bins=bins)
        title = "reliability"
    else:
        raise ParameterError("reliability() needs an Evaluation, or predicted and observed")
    figure, axes = _figure(ax, size, dpi)
    axes.plot(
        [0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="perfectly calibrated"
    )
    if table:
        counts = np.array([b.count for b in table], dtype=float)
        x = [b.mean_predicted for b in table]
        y_obs = [b.observed for b in table]
        axes.plot(x, y_obs, color="C0", linewidth=1)
        axes.scatter(
            x,
            y_obs,
            s=20 + 400 * counts / counts.max(),
            color="C0",
            alpha=0.7,
            zorder=3,
            label="bins (area: predictions)",
        )
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1)
    axes.set_aspect("equal")
    axes.set_xlabel(x_label)
    axes.set_ylabel("observed frequency")
    axes.set_title(f"{title} (Brier {brier:.3f}, ECE {ece:.3f})")
    axes.legend(fontsize=8, loc="upper left")
    return figure


def _layered_positions(graph: Any) -> dict[str, tuple[float, float]]:
    """Actions at x = -1 in KB order, objects at x = 1 ordered by the mean
    height of their actions (fewer crossings); unlinked objects last."""
    actions = [n for n, d in graph.nodes(data=True) if d["kind"] == "action"]
    objects = [n for n, d in graph.nodes(data=True) if d["kind"] == "object"]

    def heights(count: int) -> np.ndarray:
        return np.linspace(1.0, -1.0, count) if count > 1 else np.zeros(count)

    positions = {n: (-1.0, float(y)) for n, y in zip(actions, heights(len(actions)), strict=False)}

    def barycentre(node: str) -> float:
        ys = [positions[a][1] for a in graph.neighbors(node)]
        return -float(np.mean(ys)) if ys else 2.0

    ordered = sorted(objects, key=lambda n: (barycentre(n), objects.index(n)))
    positions.update(
        {n: (1.0, float(y)) for n, y in zip(ordered, heights(len(ordered)), strict=False)}
    )
    return positions


def object_action_graph(
    kb: KnowledgeBase,
    *,
    labels: Sequence[Label | str] = (Label.REQUIRED, Label.OPTIONAL),
    ax: Axes | None = None,
    size: tuple[float, float] = (9.0, 6.0),
    dpi: float = 100.0,
) -> Figure:
    """The object-action graph: actions on the left, objects on the right,
    edges coloured by label and as wide as the posterior mean."""
    import networkx as nx

    from semkg.graph import kb_graph

    graph = kb_graph(kb, labels=labels)
    positions = _layered_positions(graph)
    figure, axes = _figure(ax, size, dpi)
    for label in LABELS:
        edges = [(u, v) for u, v, d in graph.edges(data=True) if d["label"] == label.value]
        if edges:
            nx.draw_networkx_edges(
                graph,
                positions,
                edgelist=edges,
                ax=axes,
                edge_color=LABEL_COLOURS[label][0],
                width=[0.5 + 3.0 * graph.edges[e]["mean"] for e in edges],
            )
    for kind, shape, colour in (("action", "s", "#4393c3"), ("object", "o", "#d6604d")):
        nodes = [n for n, d in graph.nodes(data=True) if d["kind"] == kind]
        nx.draw_networkx_nodes(
            graph,
            positions,
            nodelist=nodes,
            node_shape=shape,
            node_color=colour,
            node_size=120,
            ax=axes,
        )
    for node, (x, y) in positions.items():
        left = graph.nodes[node]["kind"] == "action"
        axes.text(
            x + (-0.07 if left else 0.07),
            y,
            graph.nodes[node]["name"],
            fontsize=8,
            ha="right" if left else "left",
            va="center",
        )
    axes.set_xlim(-1.9, 1.9)
    axes.set_axis_off()
    handles: list[Artist] = [
        Patch(color=LABEL_COLOURS[Label(label)][0], label=Label(label).value.replace("_", " "))
        for label in labels
    ]
    handles += [
        Line2D([], [], marker="s", linestyle="", color="#4393c3", label="action"),
        Line2D([], [], marker="o", linestyle="", color="#d6604d", label="object"),
    ]
    axes.legend(handles=handles, fontsize=8, loc="lower center", ncol=len(handles), frameon=False)
    axes.set_title("object-action graph (edge width: posterior mean)")
    return figure
