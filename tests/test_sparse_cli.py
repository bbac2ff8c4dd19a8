"""Paging the objects of an action: ``semkg query objects-for`` and HTTP ``/objects``.

The KB is sparse (20 actions x 5,000 objects, about 1,500 pairs with
evidence), so almost every object of an action is not required: the table
lists the others and sums up the rest in one line; ``--limit``/``--offset``
(and ``limit``/``offset`` over HTTP) give a page with the totals.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from semkg import KnowledgeBase
from semkg.cli import main
from semkg.cli import query as query_cli
from semkg.data import thesis_study_path
from semkg.pairs import PairCounts
from semkg.rdf import read_kb, write_kb

ACTION = "action 0"
N_ACTIONS, N_OBJECTS = 20, 5_000


def _sparse_pairs() -> PairCounts:
    """Random pairs with a few episodes each, and action 0 with objects of each label."""
    rng = np.random.default_rng(7)
    keys = np.unique(rng.integers(N_OBJECTS, N_ACTIONS * N_OBJECTS, 1_500))
    action, obj = keys // N_OBJECTS, keys % N_OBJECTS
    n = rng.integers(1, 4, keys.size)
    k = rng.binomial(n, 0.2)
    # Action 0: 6 objects always involved (required), 6 half the time
    # (optional), 20 never (not required), 4 seen once and involved (undecided).
    n0 = np.array([30] * 6 + [30] * 6 + [30] * 20 + [1] * 4)
    k0 = np.array([30] * 6 + [15] * 6 + [0] * 20 + [1] * 4)
    o0 = rng.choice(N_OBJECTS, n0.size, replace=False)
    action = np.concatenate([np.zeros(n0.size, np.int64), action])
    obj = np.concatenate([o0, obj])
    n, k = np.concatenate([n0, n]), np.concatenate([k0, k])
    return PairCounts.from_arrays(
        [f"action {i}" for i in range(N_ACTIONS)],
        [f"object {j}" for j in range(N_OBJECTS)],
        action,
        obj,
        {"episodes": n, "involved": k, "moved": k, "in_hand": k, "state_changed": 0 * k},
    )


@pytest.fixture(scope="module")
def sparse_kb(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, KnowledgeBase]:
    kb = KnowledgeBase(layout="sparse").fit(_sparse_pairs())
    assert kb.layout_ == "sparse"
    path = write_kb(kb, tmp_path_factory.mktemp("sparse") / "kb.nt")
    return Path(path), read_kb(path)


@pytest.fixture(scope="module")
def whole(sparse_kb: tuple[Path, KnowledgeBase]) -> list[dict[str, object]]:
    """Every object of ACTION as JSON, in the answer's order."""
    objects: list[dict[str, object]] = sparse_kb[1].objects_for(ACTION).to_dict()["objects"]
    return objects


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _summary(objects: list[dict[str, object]]) -> str:
    """The summary line of these left-out objects, counted here independently."""
    counts = Counter(str(o["label"]) for o in objects)
    parts = [
        f"{counts[name]:,} {name.replace('_', ' ')}"
        for name in ("required", "optional", "not_required")
        if counts[name]
    ]
    return f"{len(objects):,} more objects: {', '.join(parts)}"


def test_the_fixture_has_every_kind_of_object(whole: list[dict[str, object]]) -> None:
    labels = Counter(str(o["label"]) for o in whole)
    assert len(whole) == N_OBJECTS
    assert labels["required"] >= 6 and labels["optional"] >= 6
    assert any(o["undecided"] for o in whole)


def test_json_page(
    sparse_kb: tuple[Path, KnowledgeBase],
    whole: list[dict[str, object]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, _ = sparse_kb
    argv = ["query", "objects-for", ACTION, "--kb", str(path), "--format", "json"]
    code, out, _ = _run(capsys, *argv, "--limit", "7", "--offset", "3")
    payload = json.loads(out)
    assert code == 0
    assert payload["objects"] == whole[3:10]
    assert payload["total"] == N_OBJECTS and payload["offset"] == 3
    assert payload["label_counts"] == dict(Counter(str(o["label"]) for o in whole))
    # --offset alone: from there to the end, still with the totals.
    code, out, _ = _run(capsys, *argv, "--offset", str(N_OBJECTS - 2))
    payload = json.loads(out)
    assert payload["objects"] == whole[-2:] and payload["total"] == N_OBJECTS


def test_json_without_a_page_is_the_whole_answer(
    sparse_kb: tuple[Path, KnowledgeBase],
    whole: list[dict[str, object]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, _ = sparse_kb
    code, out, _ = _run(
        capsys, "query", "objects-for", ACTION, "--kb", str(path), "--format", "json", "--trust"
    )
    payload = json.loads(out)
    assert code == 0 and payload["objects"] == whole
    assert not {"total", "offset", "label_counts"} & set(payload)


def test_table_lists_the_relevant_objects_and_sums_up_the_rest(
    sparse_kb: tuple[Path, KnowledgeBase],
    whole: list[dict[str, object]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, _ = sparse_kb
    code, out, _ = _run(capsys, "query", "objects-for", ACTION, "--kb", str(path), "--trust")
    assert code == 0
    relevant = [o for o in whole if o["label"] != "not_required" or o["undecided"]]
    # At most TABLE_OBJECTS of them, in the answer's order.
    relevant = relevant[: query_cli.TABLE_OBJECTS]
    rest = [o for o in whole if o not in relevant]
    assert len(relevant) >= 12
    lines = out.splitlines()
    listed = {line.split("│")[1].strip() for line in lines if line.count("│") > 2}
    listed.discard("object")
    assert listed == {str(o["object"]) for o in relevant}
    assert lines[-1] == _summary(rest)
    assert "not required" in lines[-1]


def test_table_page_and_the_rest(
    sparse_kb: tuple[Path, KnowledgeBase],
    whole: list[dict[str, object]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, _ = sparse_kb
    code, out, _ = _run(
        capsys, "query", "objects-for", ACTION, "--kb", str(path), "--trust", "--limit", "4"
    )
    assert code == 0
    lines = out.splitlines()
    assert f"objects 1-4 of {N_OBJECTS:,}" in lines[0]
    listed = [line.split("│")[1].strip() for line in lines if line.count("│") > 2]
    assert listed == [str(o["object"]) for o in whole[:4]]
    assert lines[-1] == _summary(whole[4:])


def test_csv_holds_every_object(
    sparse_kb: tuple[Path, KnowledgeBase], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = sparse_kb
    code, out, _ = _run(
        capsys, "query", "objects-for", ACTION, "--kb", str(path), "--trust", "--format", "csv"
    )
    assert code == 0 and len(out.splitlines()) == N_OBJECTS + 1


def test_small_kb_table_lists_every_object_and_all_lifts_the_cut(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    kb = tmp_path / "kb.ttl"
    assert _run(capsys, "build", str(thesis_study_path()), "-o", str(kb))[0] == 0
    answer = read_kb(kb).objects_for("cut the apple")
    names = [o.object for o in answer.objects]
    argv = ["query", "objects-for", "cut the apple", "--kb", str(kb)]
    code, out, _ = _run(capsys, *argv)
    assert code == 0 and all(name in out for name in names)
    assert "more object" not in out
    # The cut applies above TABLE_OBJECTS objects: lowered, the thesis KB is cut too.
    monkeypatch.setattr(query_cli, "TABLE_OBJECTS", 3)
    code, out, _ = _run(capsys, *argv)
    shown = [o for o in answer.objects if o.label.value != "not_required" or o.undecided][:3]
    left = [o.to_dict() for o in answer.objects if o not in shown]
    assert code == 0 and out.splitlines()[-1] == _summary(left)
    code, out, _ = _run(capsys, *argv, "--all")
    assert code == 0 and all(name in out for name in names) and "more object" not in out


@pytest.mark.parametrize(
    "extra",
    [("--limit", "0"), ("--offset", "-1"), ("--limit", "x"), ("--all", "--limit", "3")],
)
def test_bad_page_options_are_usage_errors(
    sparse_kb: tuple[Path, KnowledgeBase],
    capsys: pytest.CaptureFixture[str],
    extra: tuple[str, ...],
) -> None:
    path, _ = sparse_kb
    with pytest.raises(SystemExit) as stop:
        main(["query", "objects-for", ACTION, "--kb", str(path), *extra])
    assert stop.value.code == 2
    assert extra[-2] in capsys.readouterr().err


def test_http_objects_pages(
    sparse_kb: tuple[Path, KnowledgeBase], whole: list[dict[str, object]]
) -> None:
    from starlette.testclient import TestClient

    from semkg.serve import create_app

    path, kb = sparse_kb
    with TestClient(create_app(path, workers=1)) as client:
        answer = client.get("/objects", params={"action": ACTION, "limit": 5, "offset": 2})
        assert answer.status_code == 200
        payload = answer.json()
        assert payload == kb.objects_for(ACTION, limit=5, offset=2).to_dict()
        assert payload["objects"] == whole[2:7] and payload["total"] == N_OBJECTS
        assert payload["label_counts"] == dict(Counter(str(o["label"]) for o in whole))
        only_offset = client.get("/objects", params={"action": ACTION, "offset": 0}).json()
        assert only_offset["objects"] == whole and only_offset["offset"] == 0
        beyond = client.get("/objects", params={"action": ACTION, "offset": N_OBJECTS}).json()
        assert beyond["objects"] == [] and beyond["total"] == N_OBJECTS
        plain = client.get("/objects", params={"action": ACTION}).json()
        assert plain["objects"] == whole and "total" not in plain
        for bad in ({"limit": "0"}, {"limit": "x"}, {"offset": "-1"}, {"limit": "10000000000"}):
            refused = client.get("/objects", params={"action": ACTION, **bad})
            assert refused.status_code == 400, bad
            assert refused.json()["status"] == 400 and list(bad)[0] in refused.json()["error"]
        assert client.get("/objects", params={"action": "nope", "limit": 3}).status_code == 404
        spec = client.get("/openapi.json").json()
        parameters = spec["paths"]["/objects"]["get"]["parameters"]
        assert [p["name"] for p in parameters] == ["action", "limit", "offset"]
        schema = spec["components"]["schemas"]["ObjectsForAction"]["properties"]
        assert {"total", "offset", "label_counts"} <= set(schema)


def test_actions_for_the_most_probable_first(
    sparse_kb: tuple[Path, KnowledgeBase], capsys: pytest.CaptureFixture[str]
) -> None:
    from starlette.testclient import TestClient

    from semkg.serve import create_app

    path, kb = sparse_kb
    objects = ["object 1", "object 2"]
    whole = kb.actions_for(objects, closed_world=True).to_dict()["actions"]
    code, out, _ = _run(
        capsys, "query", "actions-for", *objects, "--kb", str(path), "--closed-world",
        "--limit", "3", "--format", "json",
    )  # fmt: skip
    assert code == 0
    payload = json.loads(out)
    assert payload["actions"] == whole[:3] and payload["total"] == N_ACTIONS
    code, out, _ = _run(capsys, "query", "actions-for", *objects, "--kb", str(path), "--limit", "4")
    assert code == 0
    left = 1.0 - sum(a.probability for a in kb.actions_for(objects, limit=4).actions)
    assert f"{N_ACTIONS - 4:,} more actions, together probability {left:.3g}" in out
    with TestClient(create_app(path, workers=1)) as client:
        answer = client.get("/actions", params={"objects": ",".join(objects), "limit": 2})
        assert answer.status_code == 200
        assert answer.json() == kb.actions_for(objects, limit=2).to_dict()
        assert answer.json()["total"] == N_ACTIONS
        refused = client.get("/actions", params={"objects": "object 1", "limit": "0"})
        assert refused.status_code == 400 and "limit" in refused.json()["error"]


def test_answers_are_encoded_as_the_standard_library_reads_them() -> None:
    from semkg.serve._app import json_bytes

    answer = {"a": np.float64(0.25), "b": [1e-7, np.int64(3), "é"], "c": None}
    assert json.loads(json_bytes(answer)) == {"a": 0.25, "b": [1e-7, 3, "é"], "c": None}
