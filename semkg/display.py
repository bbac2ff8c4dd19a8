"""Rich display in Jupyter: HTML tables coloured by label, and pandas frames.

:func:`kb_html` is what ``KnowledgeBase._repr_html_`` shows: one row per
action, one cell per object, coloured by label (green required, amber
optional, grey not required) with the confidence in the cell and the
posterior in its tooltip; undecided pairs are marked with ``?``. The query
results (:mod:`semkg.answers`) render with :func:`objects_html` and
:func:`actions_html`, and turn into :class:`pandas.DataFrame` objects with
their ``to_frame()`` (pandas is optional: ``pip install semkg[pandas]``).

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> kb = KnowledgeBase().fit(thesis_episodes())
>>> "semkg-required" in kb_html(kb)
True
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from semkg.stats import LABELS, Label

if TYPE_CHECKING:
    import pandas

    from semkg.answers import ActionsForObjects, ObjectsForAction
    from semkg.kb import KnowledgeBase

__all__ = [
    "LABEL_COLOURS",
    "actions_html",
    "kb_frame",
    "kb_html",
    "objects_html",
    "records_frame",
]

#: Background and text colour of each label (colour-blind safe pairs).
LABEL_COLOURS: Mapping[Label, tuple[str, str]] = {
    Label.REQUIRED: ("#1b7837", "#ffffff"),
    Label.OPTIONAL: ("#f6c141", "#000000"),
    Label.NOT_REQUIRED: ("#e7e7e7", "#555555"),
}
_SHORT = {Label.REQUIRED: "R", Label.OPTIONAL: "O", Label.NOT_REQUIRED: "·"}

_STYLE = """<style>
.semkg-table {border-collapse: collapse; font-size: 0.85em; font-family: sans-serif}
.semkg-table th, .semkg-table td {padding: 2px 6px; border: 1px solid #ccc; text-align: center}
.semkg-table th.semkg-row {text-align: left; white-space: nowrap}
.semkg-table th.semkg-col {writing-mode: vertical-rl; transform: rotate(180deg);
  white-space: nowrap}
.semkg-table td.semkg-undecided {outline: 2px dashed #b2182b; outline-offset: -3px}
.semkg-caption {caption-side: top; text-align: left; font-weight: bold; padding: 4px 0}
%s
</style>"""


def _label_css() -> str:
    return "\n".join(
        f".semkg-{label.value.replace('_', '-')} {{background: {bg}; color: {fg}}}"
        for label, (bg, fg) in LABEL_COLOURS.items()
    )


def _css_class(label: Label) -> str:
    return f"semkg-{label.value.replace('_', '-')}"


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _legend() -> str:
    cells = "".join(
        f'<span class="{_css_class(label)}" style="padding:1px 6px;margin-right:4px">'
        f"{_SHORT[label]} {_e(label.value.replace('_', ' '))}</span>"
        for label in LABELS
    )
    return f'<div style="font-size:0.8em;margin:4px 0">{cells} ? undecided</div>'


def kb_html(kb: KnowledgeBase, *, max_actions: int = 40, max_objects: int = 40) -> str:
    """A compact HTML table of the KB: labels coloured, confidence in each cell.

    Parameters
    ----------
    kb
        A fitted knowledge base (an unfitted one renders as its ``repr``).
    max_actions, max_objects
        Larger KBs show their first rows and columns and say how many more.
    """
    if "_names" not in vars(kb):  # not fitted (read directly: building views would fit)
        return f"<pre>{_e(repr(kb))}</pre>"
    actions, objects = kb.actions, kb.objects
    n_a, n_o = min(len(actions), max_actions), min(len(objects), max_objects)
    head = "".join(f'<th class="semkg-col">{_e(o)}</th>' for o in objects[:n_o])
    # The corner's pairs only, in either layout (a sparse KB builds no (A, O) array).
    corner = kb.pair_values(
        np.repeat(np.arange(n_a, dtype=np.int64), n_o),
        np.tile(np.arange(n_o, dtype=np.int64), n_a),
        episodes_needed=False,
    )
    values = zip(
        corner.labels.tolist(),
        corner.undecided.tolist(),
        corner.confidence.tolist(),
        corner.mean.tolist(),
        corner.lower.tolist(),
        corner.upper.tolist(),
        corner.involved.tolist(),
        corner.episodes.tolist(),
        strict=True,
    )
    rows = []
    for i in range(n_a):
        cells = []
        for j in range(n_o):
            code, undecided, confidence, mean, lower, upper, involved, episodes = next(values)
            label = LABELS[code]
            tip = (
                f"{actions[i]} × {objects[j]}: {label.value}, confidence "
                f"{confidence:.2f}, mean {mean:.2f}, 95% "
                f"[{lower:.2f}, {upper:.2f}], "
                f"{involved}/{episodes} episodes"
            )
            classes = _css_class(label) + (" semkg-undecided" if undecided else "")
            mark = "?" if undecided else ""
            cells.append(
                f'<td class="{classes}" title="{_e(tip)}">'
                f"{_SHORT[label]} {confidence:.2f}{mark}</td>"
            )
        rows.append(f'<tr><th class="semkg-row">{_e(actions[i])}</th>{"".join(cells)}</tr>')
    more = []
    if len(actions) > n_a:
        more.append(f"{len(actions) - n_a} more actions")
    if len(objects) > n_o:
        more.append(f"{len(objects) - n_o} more objects")
    caption = (
        f"semkg knowledge base: {len(actions)} actions × {len(objects)} objects, "
        f"rule {kb.decision_rule.value}, {kb.n_episodes_} episodes"
        + (f" (showing the first; {', '.join(more)})" if more else "")
    )
    return (
        (_STYLE % _label_css())
        + f'<table class="semkg-table"><caption class="semkg-caption">{_e(caption)}</caption>'
        + f"<thead><tr><th></th>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        + _legend()
    )


def _table(
    caption: str, columns: Sequence[str], rows: Sequence[Sequence[str]], classes: Sequence[str]
) -> str:
    head = "".join(f"<th>{_e(c)}</th>" for c in columns)
    body = "".join(
        f'<tr class="{cls}">' + "".join(f"<td>{cell}</td>" for cell in row) + "</tr>"
        for row, cls in zip(rows, classes, strict=False)
    )
    return (
        (_STYLE % _label_css())
        + f'<table class="semkg-table"><caption class="semkg-caption">{_e(caption)}</caption>'
        + f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    )


def objects_html(answer: ObjectsForAction) -> str:
    """The answer to *objects for an action* as an HTML table, rows coloured by label."""
    rows = [
        (
            _e(o.object),
            _e(o.label.value.replace("_", " ")),
            f"{o.confidence:.3f}",
            f"{o.mean:.3f}",
            f"[{o.interval[0]:.3f}, {o.interval[1]:.3f}]",
            f"{o.involved}/{o.episodes}",
            "yes" if o.undecided else "",
        )
        for o in answer.objects
    ]
    return _table(
        f"objects for {answer.action!r} (rule {answer.rule})",
        ("object", "label", "confidence", "mean", "95% interval", "involved", "undecided"),
        rows,
        [_css_class(o.label) for o in answer.objects],
    )


def actions_html(answer: ActionsForObjects) -> str:
    """The answer to *actions for objects* as an HTML table with probability bars."""
    rows = [
        (
            _e(a.action),
            (
                f'<div style="background:linear-gradient(90deg,#4393c3 {100 * a.probability:.1f}%,'
                f'transparent 0);min-width:8em;text-align:right">{a.probability:.3f}</div>'
            ),
            _e(", ".join(a.required_missing)),
        )
        for a in answer.actions
    ]
    world = "closed" if answer.closed_world else "open"
    return _table(
        f"actions for {', '.join(answer.objects)} ({world} world)",
        ("action", "probability", "required but not given"),
        rows,
        [""] * len(rows),
    )


def _pandas() -> Any:
    from semkg._extras import require

    return require("pandas", "to_frame()", "pandas")


def records_frame(
    records: Sequence[Mapping[str, Any]], columns: Sequence[str], index: str | None = None
) -> pandas.DataFrame:
    """A :class:`pandas.DataFrame` of *records*, intervals split into ``lower``/``upper``.

    Raises
    ------
    MissingExtraError
        When pandas is not installed (an ImportError naming the 'pandas' extra).
    """
    pd = _pandas()
    flat = []
    for record in records:
        row = dict(record)
        if "interval" in row:
            row["lower"], row["upper"] = row.pop("interval")
        flat.append(row)
    frame: pandas.DataFrame = pd.DataFrame(flat, columns=list(columns))
    return frame.set_index(index) if index else frame


def kb_frame(kb: KnowledgeBase) -> pandas.DataFrame:
    """Every pair of *kb* as one row of a DataFrame indexed by (action, object)."""
    records = kb.to_records()
    columns = [k if k != "interval" else "lower" for k in records[0]] if records else []
    if "lower" in columns:
        columns.insert(columns.index("lower") + 1, "upper")
    frame = records_frame(records, columns)
    indexed: pandas.DataFrame = frame.set_index(["action", "object"])
    return indexed
