"""The simulated study: layout, behaviour rates, sensor model, determinism, and its KB."""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from semkg.cli import main
from semkg.errors import IngestError, ParameterError
from semkg.ingest import ingest, write_episodes
from semkg.ingest.accuracy import read_episodes
from semkg.simulate import ACTIONS, OBJECTS, simulate_episode, simulate_study

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def full_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate_study(tmp_path_factory.mktemp("full"), seed=0)


def _truth_counts(manifest: Path) -> Counter[tuple[str, str, str]]:
    counts: Counter[tuple[str, str, str]] = Counter()
    for row in read_episodes(manifest.parent / "ground_truth.csv"):
        for flag in ("in_hand", "moved", "state_changed"):
            if getattr(row, flag):
                counts[(row.action, row.object, flag)] += 1
    return counts


def test_study_layout(full_study: Path) -> None:
    with full_study.open() as handle:
        manifest = list(csv.DictReader(handle))
    assert len(manifest) == 150
    assert Counter(r["action"] for r in manifest) == {a: 30 for a in ACTIONS}
    assert {r["scene"] for r in manifest} == {"s1", "s2", "s3"}
    assert all((full_study.parent / r["path"]).is_file() for r in manifest)
    assert len(read_episodes(full_study.parent / "ground_truth.csv")) == 150 * len(OBJECTS)


def test_behaviour_rates_like_fig_4_6(full_study: Path) -> None:
    counts = _truth_counts(full_study)
    for pair in (("cut the apple", "knife"), ("cut the apple", "apple"),
                 ("light the candle", "lighter"), ("refill the glass", "jar"),
                 ("turn on the TV", "remote"), ("write something down", "pen")):  # fmt: skip
        assert counts[(*pair, "in_hand")] == 30
    # Behaviours are dealt as quotas, so the full study shows Fig. 4.6's numbers.
    assert counts[("cut the apple", "board", "in_hand")] == 12
    assert counts[("cut the apple", "pen", "in_hand")] == 3
    assert counts[("light the candle", "jar", "in_hand")] == 8
    assert counts[("light the candle", "jar", "moved")] == 9
    assert counts[("light the candle", "remote", "in_hand")] == 1
    assert counts[("refill the glass", "glass", "in_hand")] == 21
    assert counts[("turn on the TV", "jar", "in_hand")] == 1
    assert counts[("write something down", "knife", "in_hand")] == 1
    assert counts[("write something down", "paper", "in_hand")] == 28
    assert counts[("write something down", "board", "moved")] == 3
    assert counts[("write something down", "board", "in_hand")] == 0
    assert counts[("turn on the TV", "TV", "state_changed")] == 28
    assert counts[("light the candle", "candle", "state_changed")] == 28
    assert counts[("cut the apple", "TV", "state_changed")] == 0


def test_setup_specific_mistakes(full_study: Path) -> None:
    rows = read_episodes(full_study.parent / "ground_truth.csv")
    pen_in_cut = {
        r.scene for r in rows if r.action == "cut the apple" and r.object == "pen" and r.in_hand
    }
    jar_in_light = Counter(
        r.scene for r in rows if r.action == "light the candle" and r.object == "jar" and r.in_hand
    )
    assert pen_in_cut == {"s2"}
    assert set(jar_in_light) == {"s3"}


def test_sensor_model() -> None:
    rng = np.random.default_rng(3)
    exact = gaps = 0
    for _ in range(10):
        episode = simulate_episode("cut the apple", 1, rng)
        knife, hand = episode.poses["knife"], episode.poses["hand_right"]
        assert 85 < 1 / np.median(np.diff(hand.t)) < 95
        carried = np.linalg.norm(knife.xyz - knife.xyz[0], axis=1) > 0.1
        near = np.searchsorted(hand.t, knife.t[carried]).clip(0, len(hand) - 1)
        distance = np.linalg.norm(hand.xyz[near] - knife.xyz[carried], axis=1)
        assert 0.09 < np.median(distance) < 0.27
        for name in OBJECTS:
            stream = episode.poses[name]
            exact += int(not episode.truth[name][1] and np.ptp(stream.xyz, axis=0).max() == 0.0)
            gaps += int(np.diff(stream.t).max() > 0.1)
    assert exact > 0 and gaps > 0


def test_seeded_and_deterministic(tmp_path: Path) -> None:
    texts = []
    for name in ("a", "b"):
        manifest = simulate_study(
            tmp_path / name, seed=7, participants=[3], actions=["light the candle"]
        )
        texts.append((manifest.parent / "ground_truth.csv").read_text())
        texts.append((manifest.parent / "p03_s1_light_the_candle.bag").read_bytes().hex())
    assert texts[0] == texts[2] and texts[1] == texts[3]


def test_refusals(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="unknown action 'juggle'"):
        simulate_episode("juggle", 1, np.random.default_rng(0))
    with pytest.raises(ParameterError, match="unknown scene 4"):
        simulate_episode("cut the apple", 4, np.random.default_rng(0))
    simulate_study(tmp_path, participants=[1], actions=["turn on the TV"], scenes=[1])
    with pytest.raises(IngestError, match="p01_s1_turn_on_the_TV.bag: exists already"):
        simulate_study(tmp_path, participants=[1], actions=["turn on the TV"], scenes=[1])


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mcap"
    assert (
        main(
            ["simulate", "-o", str(out), "--format", "mcap", "--participants", "1", "--no-progress"]
        )
        == 0
    )
    assert capsys.readouterr().out.strip() == str(out / "manifest.csv")
    assert len([p for p in out.iterdir() if (p / "metadata.yaml").exists()]) == 15
    with pytest.raises(SystemExit) as usage:  # a usage error, named by argparse
        main(["simulate", "-o", str(out), "--participants", "0"])
    assert usage.value.code == 2
    assert "--participants: must be an integer of at least 1, not '0'" in capsys.readouterr().err


def test_kb_of_simulated_study_versus_fig_4_7(full_study: Path, tmp_path: Path) -> None:
    from semkg.kb import KnowledgeBase
    from semkg.tables import load_episodes

    episodes = tmp_path / "episodes.csv"
    write_episodes(episodes, ingest(full_study).rows)
    kb = KnowledgeBase(rule="thesis").fit(load_episodes(episodes))
    with (DATA / "fig4_7_labels.csv").open() as handle:
        thesis = {(r["action"], r["object"]): r["label"] for r in csv.DictReader(handle)}
    differ = {pair for pair, label in thesis.items() if kb.label(*pair).value != label}
    # What the thesis could not see: state changes make TV and candle required.
    assert kb.label("turn on the TV", "TV").value == "required"
    assert kb.label("light the candle", "candle").value == "required"
    bayes = KnowledgeBase().fit(load_episodes(episodes))
    assert bayes.label("turn on the TV", "TV").value == "required"
    assert bayes.label("light the candle", "candle").value == "required"
    assert {("turn on the TV", "TV"), ("light the candle", "candle")} <= differ
    # Elsewhere at most the borderline pairs (board, glass, jar rates near a bound) may differ.
    assert len(differ) <= 4
