"""``/objects`` answers the bytes of the row-by-row answer; the served KB stays
out of the garbage collector's passes while served, and a retired one is freed."""

from __future__ import annotations

import gc
import weakref
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from semkg import KnowledgeBase
from semkg.data import thesis_episodes
from semkg.rdf import read_kb, write_kb
from semkg.serve import create_app
from semkg.serve._app import _Generation, _State, json_bytes

from .test_answers import _row_by_row, _sparse_table


@pytest.fixture(scope="module", params=["dense", "sparse"])
def kb_file(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("objects") / "kb.ttl"
    if request.param == "dense":
        kb = KnowledgeBase(prior="uniform").fit(thesis_episodes())
    else:
        kb = KnowledgeBase(layout="sparse", prior="uniform").fit(_sparse_table())
    write_kb(kb, path)
    return path


@pytest.mark.parametrize("cache", [0, 1 << 20])
def test_objects_are_the_bytes_of_the_row_by_row_answer(kb_file: Path, cache: int) -> None:
    from starlette.testclient import TestClient

    served = read_kb(kb_file)
    pages: list[dict[str, Any]] = [{}, {"limit": 3}, {"limit": 2, "offset": 4}, {"offset": 1}]
    with TestClient(create_app(kb_file, answer_cache_bytes=cache, workers=1)) as client:
        for action in served.actions:
            for page in pages:
                response = client.get("/objects", params={"action": action, **page})
                assert response.status_code == 200
                limit = page.get("limit", len(served.objects) if page else None)
                expected = _row_by_row(served, action, limit, page.get("offset", 0))
                assert response.content == json_bytes(expected.to_dict())


def _generation(number: int, payload: object) -> _Generation:
    """A generation whose snapshot holds *payload*, with no workers to stop."""
    snapshot = SimpleNamespace(kb=payload, discard=lambda: None)
    pool = SimpleNamespace(close=lambda: None)
    return _Generation(number, snapshot, pool, "now")  # type: ignore[arg-type]


class _SelfReferring:
    """Refers to itself, as a KB does (its scorer's closure): only the collector frees it."""

    def __init__(self) -> None:
        self.me = self


def test_a_served_kb_is_frozen_and_a_retired_one_freed() -> None:
    state = _State(Path("kb.ttl"), workers=1, max_result_bytes=1)
    first = _SelfReferring()
    alive = weakref.ref(first)
    try:
        state.swap(_generation(1, first))
        del first
        assert gc.get_freeze_count() > 0
        with state.using() as held:
            state.swap(_generation(2, _SelfReferring()))  # the first is retired, still used
            assert alive() is not None
        with state.using():  # the request holding it is still running
            assert alive() is not None
        del held
        # The next request frees it (no collection asked for here) and freezes again.
        with state.using():
            assert alive() is None
            assert gc.get_freeze_count() > 0
    finally:
        state.swap(None)
    assert gc.get_freeze_count() == 0


def test_a_kb_retired_while_idle_is_freed() -> None:
    state = _State(Path("kb.ttl"), workers=1, max_result_bytes=1)
    first = _SelfReferring()
    alive = weakref.ref(first)
    try:
        state.swap(_generation(1, first))
        del first
        state.swap(_generation(2, _SelfReferring()))
        assert alive() is None
        assert gc.get_freeze_count() > 0
    finally:
        state.swap(None)
    assert gc.get_freeze_count() == 0


def test_nothing_stays_frozen_when_serving_stops_during_a_request() -> None:
    state = _State(Path("kb.ttl"), workers=1, max_result_bytes=1)
    state.swap(_generation(1, _SelfReferring()))
    with state.using():
        state.swap(None)
        assert gc.get_freeze_count() == 0
