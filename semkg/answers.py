"""The values the knowledge base answers with.

Frozen dataclasses whose ``to_dict`` gives the JSON of docs/design.md, so the
CLI, the HTTP server and notebooks print the same thing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, TypeVar, overload

from semkg.display import actions_html, objects_html, records_frame
from semkg.stats import LABELS, Label

if TYPE_CHECKING:
    import pandas

T = TypeVar("T")

__all__ = [
    "ActionScore",
    "ActionsForObjects",
    "ObjectColumns",
    "ObjectInvolvement",
    "ObjectsForAction",
    "PairSummary",
    "ThesisActionMatch",
    "episodes_needed_json",
]


def episodes_needed_json(episodes_needed: float) -> float | None:
    """*episodes_needed* as JSON has it: ``null`` for ``inf`` (no reachable number decides)."""
    return None if episodes_needed == float("inf") else episodes_needed


@dataclass(frozen=True)
class PairSummary:
    """Everything the KB knows about one action x object pair.

    ``mean`` and ``interval`` describe the posterior of the involvement rate;
    ``masses`` the posterior mass of (required, optional, not required);
    ``episodes_needed`` is 0 when decided and ``inf`` when no reachable
    number of episodes would likely decide it.
    """

    action: str
    object: str
    label: Label
    confidence: float
    alpha: float
    beta: float
    mean: float
    interval: tuple[float, float]
    episodes: int
    involved: int
    in_hand: int
    moved: int
    state_changed: int
    undecided: bool
    episodes_needed: float
    masses: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record of every field."""
        return {
            "action": self.action,
            "object": self.object,
            "label": self.label.value,
            "confidence": self.confidence,
            "alpha": self.alpha,
            "beta": self.beta,
            "mean": self.mean,
            "interval": list(self.interval),
            "episodes": self.episodes,
            "involved": self.involved,
            "in_hand": self.in_hand,
            "moved": self.moved,
            "state_changed": self.state_changed,
            "undecided": self.undecided,
            "episodes_needed": episodes_needed_json(self.episodes_needed),
            "p_required": self.masses[0],
            "p_optional": self.masses[1],
            "p_not_required": self.masses[2],
        }


@dataclass(frozen=True)
class ObjectInvolvement:
    """One object's line in the answer to *objects for an action*."""

    object: str
    label: Label
    confidence: float
    mean: float
    interval: tuple[float, float]
    episodes: int
    involved: int
    undecided: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "object": self.object,
            "label": self.label.value,
            "confidence": self.confidence,
            "mean": self.mean,
            "interval": list(self.interval),
            "episodes": self.episodes,
            "involved": self.involved,
            "undecided": self.undecided,
        }


#: The JSON spelling of each label code.
_LABEL_VALUES: tuple[str, ...] = tuple(label.value for label in LABELS)


@dataclass(frozen=True, eq=False)
class ObjectColumns:
    """The lines of an answer to *objects for an action*, one list per field.

    A large answer is mostly encoded as JSON at once (a robot asking over
    HTTP): its lines are kept as columns, and :class:`ObjectInvolvement`
    rows are made only when :attr:`ObjectsForAction.objects` is read.
    Every list holds Python values (``tolist()`` of the KB's arrays), row
    ``r`` of each list describing the same object.
    """

    object: list[str]
    #: Label codes, positions in :data:`semkg.stats.LABELS`.
    label: list[int]
    confidence: list[float]
    mean: list[float]
    lower: list[float]
    upper: list[float]
    episodes: list[int]
    involved: list[int]
    undecided: list[bool]

    def _zipped(self) -> Iterator[tuple[str, int, float, float, float, float, int, int, bool]]:
        return zip(
            self.object,
            self.label,
            self.confidence,
            self.mean,
            self.lower,
            self.upper,
            self.episodes,
            self.involved,
            self.undecided,
            strict=True,
        )

    def rows(self) -> tuple[ObjectInvolvement, ...]:
        """The lines as :class:`ObjectInvolvement` values."""
        labels = LABELS
        return tuple(
            ObjectInvolvement(name, labels[c], f, m, (lo, up), e, n, u)
            for name, c, f, m, lo, up, e, n, u in self._zipped()
        )

    def records(self) -> list[dict[str, Any]]:
        """``[row.to_dict() for row in self.rows()]``, without making the rows."""
        values = _LABEL_VALUES
        # The keys in the order of ObjectInvolvement.to_dict: the JSON is the same bytes.
        return [
            {
                "object": name,
                "label": values[c],
                "confidence": f,
                "mean": m,
                "interval": [lo, up],
                "episodes": e,
                "involved": n,
                "undecided": u,
            }
            for name, c, f, m, lo, up, e, n, u in self._zipped()
        ]


@dataclass(frozen=True)
class ObjectsForAction:
    """The objects of an action, required first, then optional, then not
    required; within a label by decreasing mean."""

    action: str
    rule: str
    objects: tuple[ObjectInvolvement, ...]
    #: A paged answer (``objects_for(..., limit=, offset=)``): the number of
    #: objects in all, where the page starts, and the objects per label.
    total: int | None = None
    offset: int = 0
    label_counts: tuple[tuple[str, int], ...] | None = None

    @classmethod
    def from_columns(
        cls,
        action: str,
        rule: str,
        columns: ObjectColumns,
        *,
        total: int | None = None,
        offset: int = 0,
        label_counts: tuple[tuple[str, int], ...] | None = None,
    ) -> ObjectsForAction:
        """The answer whose objects are *columns*: their rows are made when
        :attr:`objects` is first read, and :meth:`to_dict` needs none.

        It equals, hashes, prints and pickles as the answer made with
        ``objects=columns.rows()``.
        """
        answer = cls.__new__(cls)
        state = answer.__dict__  # a frozen dataclass: fields are set in its __dict__
        state.update(action=action, rule=rule)
        state.update(total=total, offset=offset, label_counts=label_counts)
        state["_columns"] = columns
        return answer

    if not TYPE_CHECKING:  # a typo elsewhere stays a type error

        def __getattr__(self, name: str) -> Any:
            # Called only when normal lookup fails: the objects of an answer
            # made from columns, made on first read and kept.
            state = self.__dict__
            if name == "objects" and "_columns" in state:
                state["objects"] = rows = state["_columns"].rows()
                return rows
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        # The fields in their order, as the default pickling of the dataclass
        # gives them: an answer made from columns pickles as the one made from rows.
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def with_label(self, label: Label | str) -> tuple[str, ...]:
        """Names of the objects that carry *label*."""
        wanted = Label(label)
        columns: ObjectColumns | None = self.__dict__.get("_columns")
        if columns is not None:
            code = wanted.code
            return tuple(
                name for name, c in zip(columns.object, columns.label, strict=True) if c == code
            )
        return tuple(o.object for o in self.objects if o.label is wanted)

    def to_dict(self) -> dict[str, Any]:
        columns: ObjectColumns | None = self.__dict__.get("_columns")
        answer: dict[str, Any] = {
            "action": self.action,
            "rule": self.rule,
            "objects": (
                columns.records() if columns is not None else [o.to_dict() for o in self.objects]
            ),
        }
        if self.total is not None:
            answer["total"] = self.total
            answer["offset"] = self.offset
            answer["label_counts"] = dict(self.label_counts or ())
        return answer

    def to_frame(self) -> pandas.DataFrame:
        """The objects as a :class:`pandas.DataFrame` indexed by object name.

        Raises
        ------
        ImportError
            When pandas is not installed.
        """
        return records_frame(
            self.to_dict()["objects"],
            (
                "object",
                "label",
                "confidence",
                "mean",
                "lower",
                "upper",
                "episodes",
                "involved",
                "undecided",
            ),
            index="object",
        )

    def _repr_html_(self) -> str:
        return objects_html(self)


class _LazyTuple(Sequence[T]):
    """A tuple whose items are computed when first read; it compares, hashes,
    prints and pickles as the tuple it holds (subclasses say how it is made)."""

    __slots__ = ()

    def _value(self) -> tuple[T, ...]:
        raise NotImplementedError

    @overload
    def __getitem__(self, index: int) -> T: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[T, ...]: ...

    def __getitem__(self, index: int | slice) -> T | tuple[T, ...]:
        return self._value()[index]

    def __len__(self) -> int:
        return len(self._value())

    def __iter__(self) -> Iterator[T]:
        return iter(self._value())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (_LazyTuple, tuple)):
            return self._value() == tuple(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self._value())

    def __repr__(self) -> str:
        return repr(self._value())

    def __reduce__(self) -> tuple[type[tuple[T, ...]], tuple[tuple[T, ...]]]:
        return (tuple, (self._value(),))


class LazyNames(_LazyTuple[str]):
    """A tuple of names computed, all at once, when first read.

    :meth:`KnowledgeBase.actions_for` gives every action's required objects
    that were not seen; on a KB of thousands of actions most of those lists
    are never read, so each is computed on first use.
    """

    __slots__ = ("_load", "_names")

    def __init__(self, load: Callable[[], tuple[str, ...]]) -> None:
        self._load: Callable[[], tuple[str, ...]] | None = load
        self._names: tuple[str, ...] | None = None

    def _value(self) -> tuple[str, ...]:
        if self._names is None:
            assert self._load is not None
            self._names, self._load = tuple(self._load()), None
        return self._names


class LazyItems(_LazyTuple[T]):
    """A tuple of *length* items, item ``r`` made by ``make(r)`` when first read.

    The actions of an answer over thousands of actions are mostly read only
    at the top (``best``, the first rows); each line is made when asked for.
    """

    __slots__ = ("_items", "_make")

    def __init__(self, length: int, make: Callable[[int], T]) -> None:
        self._make = make
        self._items: list[T | None] = [None] * length

    def _item(self, r: int) -> T:
        item = self._items[r]
        if item is None:
            item = self._items[r] = self._make(r)
        return item

    def _value(self) -> tuple[T, ...]:
        return tuple(self._item(r) for r in range(len(self._items)))

    @overload
    def __getitem__(self, index: int) -> T: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[T, ...]: ...

    def __getitem__(self, index: int | slice) -> T | tuple[T, ...]:
        if isinstance(index, slice):
            return tuple(self._item(r) for r in range(*index.indices(len(self._items))))
        if index < 0:
            index += len(self._items)
        if not 0 <= index < len(self._items):
            raise IndexError("answer index out of range")
        return self._item(index)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[T]:
        return (self._item(r) for r in range(len(self._items)))


@dataclass(frozen=True)
class ActionScore:
    """One action's line in the answer to *actions for objects*."""

    action: str
    probability: float
    log_score: float
    required_missing: Sequence[str] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "probability": self.probability,
            "required_missing": list(self.required_missing),
        }


@dataclass(frozen=True)
class ActionsForObjects:
    """The posterior over actions given a set of objects, most probable first."""

    objects: tuple[str, ...]
    closed_world: bool
    actions: Sequence[ActionScore]
    #: With ``actions_for(..., limit=)``: the number of actions in all.
    total: int | None = None

    @property
    def best(self) -> str:
        """The most probable action."""
        return self.actions[0].action

    def to_dict(self) -> dict[str, Any]:
        answer: dict[str, Any] = {
            "objects": list(self.objects),
            "closed_world": self.closed_world,
            "actions": [a.to_dict() for a in self.actions],
        }
        if self.total is not None:
            answer["total"] = self.total
        return answer

    def to_frame(self) -> pandas.DataFrame:
        """The actions as a :class:`pandas.DataFrame` indexed by action, most probable first.

        Raises
        ------
        ImportError
            When pandas is not installed.
        """
        return records_frame(
            [a.to_dict() for a in self.actions],
            ("action", "probability", "required_missing"),
            index="action",
        )

    def _repr_html_(self) -> str:
        return actions_html(self)


@dataclass(frozen=True)
class ThesisActionMatch:
    """One action proposed by the thesis's deterministic Algorithm 3."""

    action: str
    required: tuple[str, ...]
    optional: tuple[str, ...]

    @property
    def matched(self) -> int:
        """How many of the given objects the action requires or may use."""
        return len(self.required) + len(self.optional)

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "matched": self.matched,
            "required": list(self.required),
            "optional": list(self.optional),
        }
