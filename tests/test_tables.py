"""Reading episodes and count tables, and refusing bad ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from semkg.episodes import CountTable, EpisodeSet, write_episodes_csv
from semkg.errors import EpisodeFormatError
from semkg.tables import load_counts, load_episodes, load_table, load_tables

from .conftest import write

EPISODES = """episode,action,object,in_hand,moved,state_changed,participant,scene
e1,cut,knife,1,1,0,p1,s1
e1,cut,apple,true,TRUE,false,p1,s1
e2,cut,knife,1,0,0,p2,s1
e2,cut,board,0,1,0,p2,s1
e3,write,pen,1,1,0,p1,s2
e3,write,knife,0,0,0,p1,s2
"""


def test_episodes_csv_counts_only_present_objects(tmp_path: Path) -> None:
    episodes = load_episodes(write(tmp_path / "e.csv", EPISODES))
    assert episodes.episode_ids == ("e1", "e2", "e3")
    assert episodes.objects == ("knife", "apple", "board", "pen")
    counts = episodes.counts()
    cut, write_ = counts.actions.index("cut"), counts.actions.index("write")
    apple, board, knife = (counts.objects.index(o) for o in ("apple", "board", "knife"))
    # The apple was in e1's scene only, the board in e2's only: one episode each.
    assert counts.episodes[cut, apple] == 1 and counts.episodes[cut, board] == 1
    assert counts.episodes[cut, knife] == 2 and counts.in_hand[cut, knife] == 2
    assert counts.moved[cut, knife] == 1 and counts.involved[cut, board] == 1
    assert counts.episodes[write_, apple] == 0
    assert episodes.participants == ("p1", "p2", "p1") and episodes.scenes == ("s1", "s1", "s2")


def test_jsonl_and_csv_give_the_same_table(tmp_path: Path) -> None:
    csv_set = load_episodes(write(tmp_path / "e.csv", EPISODES))
    lines = []
    for row in csv_set.rows():
        row = dict(row)
        row["in_hand"] = bool(row["in_hand"])
        lines.append(json.dumps(row))
    jsonl_set = load_table(write(tmp_path / "e.jsonl", "\n".join(lines) + "\n"))
    assert isinstance(jsonl_set, EpisodeSet)
    assert jsonl_set.counts().equals(csv_set.counts())


def test_involvement_type_replaces_flags(tmp_path: Path) -> None:
    path = write(
        tmp_path / "t.csv",
        "episode,action,object,involvement_type\ne1,light,TV,001\ne1,light,lighter,110\n",
    )
    counts = load_episodes(path).counts()
    assert counts.state_changed[0, counts.objects.index("TV")] == 1
    assert counts.in_hand[0, counts.objects.index("lighter")] == 1


def test_counts_without_involved_are_estimated(tmp_path: Path, fig4_6: Path) -> None:
    counts = load_counts(fig4_6)
    assert counts.involved_estimated
    jar, light = counts.objects.index("jar"), counts.actions.index("light the candle")
    assert counts.involved[light, jar] == 9
    explicit = load_counts(
        write(
            tmp_path / "c.csv",
            "action,object,episodes,in_hand,moved,state_changed,involved\na,o,10,3,4,0,5\n",
        )
    )
    assert not explicit.involved_estimated and explicit.involved[0, 0] == 5


def test_tables_pool_episodes_and_counts(tmp_path: Path, fig4_6: Path) -> None:
    e = write(tmp_path / "e.csv", EPISODES)
    e2 = write(
        tmp_path / "e2.csv",
        EPISODES.replace("e1,", "f1,").replace("e2,", "f2,").replace("e3,", "f3,"),
    )
    both = load_tables([e, e2])
    assert isinstance(both, EpisodeSet) and len(both) == 6
    mixed = load_tables([e, fig4_6])
    assert isinstance(mixed, CountTable)
    assert mixed.episodes[mixed.actions.index("cut"), mixed.objects.index("knife")] == 2


def test_episode_rows_round_trip_through_csv(tmp_path: Path) -> None:
    original = load_episodes(write(tmp_path / "e.csv", EPISODES))
    again = load_episodes(write_episodes_csv(original, tmp_path / "out.csv"))
    assert again.episode_ids == original.episode_ids
    assert np.array_equal(again.reindex(original.actions, original.objects).flags, original.flags)


BAD_EPISODES = [
    (
        "episode,action,object,in_hand,moved,state_changed,colour\ne1,a,o,1,1,0,red\n",
        ":1:",
        "'colour'",
    ),
    ("episode,action,object,in_hand,moved\ne1,a,o,1,1\n", ":1:", "'state_changed'"),
    ("episode,action,object,in_hand,moved,state_changed\ne1,a,o,2,1,0\n", ":2:", "'2'"),
    ("episode,action,object,in_hand,moved,state_changed\ne1,a,o,yes,1,0\n", ":2:", "'yes'"),
    (
        "episode,action,object,in_hand,moved,state_changed\ne1,a,o,1,1,0\ne1,a,o,0,0,0\n",
        ":3:",
        "duplicate",
    ),
    (
        "episode,action,object,in_hand,moved,state_changed\ne1,a,o,1,1,0\ne1,b,p,0,0,0\n",
        ":3:",
        "'b'",
    ),
    ("episode,action,object,involvement_type\ne1,a,o,12\n", ":2:", "'12'"),
    ("episode,action,object,in_hand,moved,state_changed\n,a,o,1,1,0\n", ":2:", "'episode'"),
    ("episode,action,object,in_hand,moved,state_changed\ne1,a,o,1,1\n", ":2:", "expected 6"),
    ("episode,action,object,in_hand,moved,state_changed\n", "", "no rows"),
    ("", "", "empty"),
    ("   \n\n", "", "empty"),
    (
        (
            '{"episode": "e1", "action": "a", "object": "o", '
            '"in_hand": 1, "moved": 0, "state_changed": 0}\n'
            '{"episode": "e2", "action": "a", "object": "o", "in_hand": 1}\n'
        ),
        ":2:",
        "'moved'",
    ),
    (
        (
            '{"episode": "e1", "action": "a", "object": "o", '
            '"in_hand": 1, "moved": 0, "state_changed": 0}\n'
            "{not json\n"
        ),
        ":2:",
        "JSON",
    ),
    ("foo,bar\n1,2\n", ":1:", "neither"),
]


@pytest.mark.parametrize(("text", "where", "what"), BAD_EPISODES)
def test_bad_episodes_are_refused_naming_file_line_value(
    tmp_path: Path, text: str, where: str, what: str
) -> None:
    path = write(tmp_path / "bad.csv", text)
    with pytest.raises(EpisodeFormatError) as info:
        load_table(path)
    message = str(info.value)
    assert str(path) + where in message
    assert what in message
    assert "\n" not in message


HEADER = "action,object,episodes,in_hand,moved,state_changed\n"
BAD_COUNTS = [
    (HEADER + "a,o,30,31,0,0\n", ":2:", "above the 30 episodes"),
    (HEADER + "a,o,30,-1,0,0\n", ":2:", "'-1'"),
    (HEADER + "a,o,-3,0,0,0\n", ":2:", "'-3'"),
    (HEADER + "a,o,30,1.5,0,0\n", ":2:", "'1.5'"),
    (HEADER + "a,o,30,1,0,0\na,o,30,2,0,0\n", ":3:", "duplicate"),
    (HEADER + "a,o,30,1,0,0\nb,o,0,0,0,0\nb,p,0,0,0,0\n", ":3:", "'b' has no episodes"),
    (HEADER.replace("\n", ",involved\n") + "a,o,30,5,3,0,2\n", ":2:", "'involved' is 2"),
    (HEADER.replace("\n", ",involved\n") + "a,o,30,5,3,0,9\n", ":2:", "'involved' is 9"),
    (HEADER, "", "no rows"),
]


@pytest.mark.parametrize(("text", "where", "what"), BAD_COUNTS)
def test_bad_counts_are_refused_naming_file_line_value(
    tmp_path: Path, text: str, where: str, what: str
) -> None:
    path = write(tmp_path / "bad.csv", text)
    with pytest.raises(EpisodeFormatError) as info:
        load_table(path)
    assert str(path) + where in str(info.value)
    assert what in str(info.value)


def test_missing_file_and_clashing_episode_ids(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFormatError, match="no such file"):
        load_table(tmp_path / "absent.csv")
    a = write(tmp_path / "a.csv", EPISODES)
    b = write(tmp_path / "b.csv", EPISODES)
    with pytest.raises(EpisodeFormatError, match=r"b\.csv: episode 'e1' occurs in more than one"):
        load_tables([a, b])


def test_counts_equal_a_plain_loop_over_episodes() -> None:
    rng = np.random.default_rng(3)
    n_episodes, n_objects, n_actions = 60, 7, 4
    action_index = rng.integers(0, n_actions - 1, n_episodes)  # the last action has no episodes
    present = rng.random((n_episodes, n_objects)) < 0.6
    flags = (rng.random((n_episodes, n_objects, 3)) < 0.3) & present[..., None]
    episodes = EpisodeSet(
        tuple(f"e{i}" for i in range(n_episodes)),
        tuple("abcd"),
        tuple("opqrstu"),
        action_index,
        ("",) * n_episodes,
        ("",) * n_episodes,
        present,
        flags,
    )
    counts = episodes.counts()
    expected = np.zeros((5, n_actions, n_objects), np.int64)
    for e in range(n_episodes):
        a = action_index[e]
        expected[0, a] += present[e]
        expected[1:4, a] += flags[e].T
        expected[4, a] += flags[e].any(axis=1)
    got = [counts.episodes, counts.in_hand, counts.moved, counts.state_changed, counts.involved]
    np.testing.assert_array_equal(np.stack(got), expected)


def test_unmeasured_criteria_column(tmp_path: Path) -> None:
    """An ``unmeasured`` column says which criteria were not observed; the KB keeps it."""
    from semkg.episodes import write_episodes_csv
    from semkg.kb import KnowledgeBase
    from semkg.rdf import read_kb, write_kb
    from semkg.tables import load_episodes

    path = tmp_path / "e.csv"
    path.write_text(
        "episode,action,object,in_hand,moved,state_changed,unmeasured\n"
        "e1,cut,knife,0,1,0,in_hand\ne2,cut,knife,0,0,1,\n",
        encoding="utf-8",
    )
    episodes = load_episodes(path)
    assert episodes.unmeasured == ("in_hand",)
    assert episodes.counts().unmeasured == ("in_hand",)
    again = load_episodes(write_episodes_csv(episodes, tmp_path / "again.csv"))
    assert again.unmeasured == ("in_hand",)
    kb = KnowledgeBase().fit(episodes)
    back = read_kb(write_kb(kb, tmp_path / "kb.ttl"))
    assert back.counts_.unmeasured == ("in_hand",) and back.equals(kb)
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "episode,action,object,in_hand,moved,state_changed,unmeasured\ne1,cut,knife,1,1,0,in_hand\n",
        encoding="utf-8",
    )
    with pytest.raises(EpisodeFormatError, match=r"bad.csv:2: in_hand is 1 but"):
        load_episodes(bad)
    bad.write_text(
        "episode,action,object,in_hand,moved,state_changed,unmeasured\ne1,cut,knife,0,1,0,grip\n",
        encoding="utf-8",
    )
    with pytest.raises(EpisodeFormatError, match=r"bad.csv:2: column 'unmeasured'.*'grip'"):
        load_episodes(bad)


def test_involved_is_any_criterion_per_episode_and_object() -> None:
    rng = np.random.default_rng(7)
    flags = rng.random((40, 6, 3)) < 0.2
    episodes = EpisodeSet(
        tuple(f"e{i}" for i in range(40)),
        ("cut", "write"),
        tuple("opqrst"),
        rng.integers(0, 2, 40),
        ("",) * 40,
        ("",) * 40,
        np.ones((40, 6), bool),
        flags,
    )
    expected = [[bool(flags[e, o].any()) for o in range(6)] for e in range(40)]
    assert episodes.involved.dtype == bool
    assert episodes.involved.tolist() == expected
