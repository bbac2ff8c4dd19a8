"""The answer of *objects for an action*, kept as columns, is the answer made row by row."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import pickle

import numpy as np
import pytest

from semkg import KnowledgeBase
from semkg.answers import ObjectColumns, ObjectInvolvement, ObjectsForAction
from semkg.data import thesis_episodes
from semkg.episodes import CountTable
from semkg.pairs import PairCounts
from semkg.serve._app import json_bytes
from semkg.stats import LABELS, Label


def _tied_table() -> CountTable:
    """Objects in pairs with the same counts (ties of label and mean), 4 x 12."""
    rng = np.random.default_rng(7)
    shape = (4, 6)
    n = rng.integers(5, 30, size=shape)
    involved = rng.binomial(n, rng.choice([0.05, 0.5, 0.95], size=shape))
    twice = [np.repeat(a, 2, axis=1) for a in (n, involved)]
    return CountTable(
        actions=tuple(f"action {i}" for i in range(4)),
        objects=tuple(f"object {j}" for j in range(12)),
        episodes=twice[0],
        involved=twice[1],
        in_hand=twice[1],
        moved=twice[1] // 2,
        state_changed=np.zeros_like(twice[1]),
    )


def _sparse_table() -> PairCounts:
    """A third of the pairs never seen (no row): those tie on their prior."""
    rng = np.random.default_rng(3)
    n_actions, n_objects = 5, 30
    keep = rng.random((n_actions, n_objects)) < 0.6
    keep[:, 0] = True
    rows, cols = np.nonzero(keep)
    n = rng.integers(1, 20, rows.size)
    involved = rng.binomial(n, rng.choice([0.05, 0.5, 0.95], size=rows.size))
    counts = {
        "episodes": n,
        "in_hand": involved,
        "moved": involved // 2,
        "state_changed": np.zeros_like(involved),
        "involved": involved,
    }
    return PairCounts.from_arrays(
        tuple(f"action {i}" for i in range(n_actions)),
        tuple(f"object {j}" for j in range(n_objects)),
        rows,
        cols,
        counts,
    )


KBS = {
    "thesis dense": lambda: KnowledgeBase(prior="uniform").fit(thesis_episodes()),
    "tied dense": lambda: KnowledgeBase(layout="dense").fit(_tied_table()),
    "tied sparse uniform": lambda: KnowledgeBase(layout="sparse", prior="uniform").fit(
        _sparse_table()
    ),
    "sparse hierarchical": lambda: KnowledgeBase(layout="sparse").fit(_sparse_table()),
}


@pytest.fixture(scope="module", params=sorted(KBS))
def kb(request: pytest.FixtureRequest) -> KnowledgeBase:
    return KBS[request.param]()


def _row_by_row(
    kb: KnowledgeBase, action: str, limit: int | None = None, offset: int = 0
) -> ObjectsForAction:
    """objects_for as the docstring says, one pair at a time through ``kb.pair``."""
    summaries = [kb.pair(action, name) for name in kb.objects]
    order = sorted(
        range(len(summaries)),
        key=lambda j: (LABELS.index(summaries[j].label), -summaries[j].mean, j),
    )
    end = None if limit is None else offset + limit
    rows = tuple(
        ObjectInvolvement(
            object=s.object,
            label=s.label,
            confidence=s.confidence,
            mean=s.mean,
            interval=s.interval,
            episodes=s.episodes,
            involved=s.involved,
            undecided=s.undecided,
        )
        for s in (summaries[j] for j in order[offset:end])
    )
    paged = limit is not None or offset > 0
    counts = tuple((label.value, sum(s.label is label for s in summaries)) for label in LABELS)
    return ObjectsForAction(
        action=kb.actions[kb.action_index(action)],
        rule=kb.decision_rule.value,
        objects=rows,
        total=len(summaries) if paged else None,
        offset=offset,
        label_counts=counts if paged else None,
    )


PAGES = [(None, 0), (3, 0), (4, 2), (None, 5), (1, 0), (1000, 1)]


@pytest.mark.parametrize(("limit", "offset"), PAGES)
def test_objects_for_equals_the_row_by_row_answer(
    kb: KnowledgeBase, limit: int | None, offset: int
) -> None:
    for action in kb.actions:
        expected = _row_by_row(kb, action, limit, offset)
        got = kb.objects_for(action, limit=limit, offset=offset)
        # Compared before the rows are read (to_dict from the columns) and after.
        assert json_bytes(got.to_dict()) == json_bytes(expected.to_dict())
        assert got.to_dict() == expected.to_dict()
        assert "objects" not in vars(got)
        assert got.with_label("required") == expected.with_label("required")
        assert got.objects == expected.objects
        assert isinstance(got.objects, tuple)
        assert all(isinstance(row.label, Label) for row in got.objects)
        assert got == expected and hash(got) == hash(expected)
        assert json_bytes(got.to_dict()) == json_bytes(expected.to_dict())


@pytest.mark.parametrize("name", ["tied dense", "tied sparse uniform"])
def test_the_tied_kbs_have_ties(name: str) -> None:
    # The order of ties (object order within a label and mean) is tested on these.
    kb = KBS[name]()
    answers = [kb.objects_for(action) for action in kb.actions]
    tied = sum(
        (a.label, a.mean) == (b.label, b.mean)
        for answer in answers
        for a, b in zip(answer.objects, answer.objects[1:], strict=False)
    )
    assert tied >= len(kb.actions)


def test_a_lazy_answer_prints_pickles_and_copies_as_the_row_answer() -> None:
    kb = KBS["tied sparse uniform"]()
    for action in kb.actions:
        lazy = kb.objects_for(action, limit=7, offset=2)
        eager = _row_by_row(kb, action, limit=7, offset=2)
        assert repr(lazy) == repr(eager)
        assert pickle.dumps(kb.objects_for(action)) == pickle.dumps(_row_by_row(kb, action))
        assert pickle.dumps(lazy) == pickle.dumps(eager)
        restored = pickle.loads(pickle.dumps(kb.objects_for(action)))
        assert restored == _row_by_row(kb, action)
        assert vars(restored).keys() == vars(_row_by_row(kb, action)).keys()
        assert copy.deepcopy(lazy) == eager and copy.copy(lazy) == eager
        assert dataclasses.replace(lazy, offset=9) == dataclasses.replace(eager, offset=9)
        assert dataclasses.asdict(lazy) == dataclasses.asdict(eager)
        assert lazy.to_frame().equals(eager.to_frame())
        with pytest.raises(dataclasses.FrozenInstanceError):
            lazy.objects = ()  # type: ignore[misc]
        with pytest.raises(AttributeError, match="no attribute 'object'"):
            lazy.object  # type: ignore[attr-defined]  # noqa: B018


def _columns(values: list[float]) -> ObjectColumns:
    n = len(values)
    return ObjectColumns(
        object=[f"o{r}" for r in range(n)],
        label=[r % 3 for r in range(n)],
        confidence=values,
        mean=[0.5] * n,
        lower=values,
        upper=[1.0] * n,
        episodes=list(range(n)),
        involved=[0] * n,
        undecided=[r % 2 == 0 for r in range(n)],
    )


@pytest.mark.parametrize("values", [[0.25, 1e-7, 0.1 + 0.2], [math.nan, 0.5, math.inf], []])
def test_columns_give_the_json_of_their_rows(values: list[float]) -> None:
    columns = _columns(values)
    lazy = ObjectsForAction.from_columns("a", "bayes", columns, total=9, offset=1)
    eager = ObjectsForAction(action="a", rule="bayes", objects=columns.rows(), total=9, offset=1)
    assert json_bytes(lazy.to_dict()) == json_bytes(eager.to_dict())
    assert columns.records() == [row.to_dict() for row in columns.rows()] or any(
        math.isnan(v) for v in values
    )
    assert json.dumps(lazy.to_dict()) == json.dumps(eager.to_dict())
    assert [row.label for row in lazy.objects] == [LABELS[c] for c in columns.label]
    assert lazy.objects == eager.objects


def test_objects_for_after_a_refit_names_the_new_objects() -> None:
    kb = KnowledgeBase(layout="dense").fit(_tied_table())
    kb.objects_for("action 1")  # keeps the object names for the answers
    kb.fit(thesis_episodes())
    answer = kb.objects_for("cut the apple")
    assert {row.object for row in answer.objects} == set(kb.objects)
    assert answer == _row_by_row(kb, "cut the apple")


def test_actions_for_after_a_refit_ranks_the_new_actions() -> None:
    kb = KnowledgeBase(layout="dense").fit(_tied_table())
    kb.actions_for(["object 1"])  # keeps the actions' name order for ties
    kb.fit(thesis_episodes())
    answer = kb.actions_for(["knife", "apple"])
    assert sorted(a.action for a in answer.actions) == sorted(kb.actions)
    assert answer.best == "cut the apple"


@pytest.mark.parametrize("closed_world", [False, True])
def test_required_missing_is_every_required_object_not_given(
    kb: KnowledgeBase, closed_world: bool
) -> None:
    required = {
        action: [o for o in kb.objects if kb.label(action, o) is Label.REQUIRED]
        for action in kb.actions
    }
    # Objects some action requires, and one none does, so both paths are taken.
    needed = sorted({o for names in required.values() for o in names})
    for given in ([kb.objects[0]], needed[:2] or [kb.objects[-1]], needed[::3] or [kb.objects[1]]):
        for _ in range(2):  # the second time from what the first kept
            answer = kb.actions_for(given, closed_world=closed_world)
            assert {a.action: list(a.required_missing) for a in answer.actions} == {
                action: [o for o in names if o not in given] for action, names in required.items()
            }
