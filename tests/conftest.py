"""Shared fixtures: the thesis tables and small hand-made inputs."""

from __future__ import annotations

from pathlib import Path

import pytest

from semkg.data import thesis_episodes
from semkg.kb import KnowledgeBase

DATA = Path(__file__).parent / "data"
#: The team's shared data folder (CI has it beside the clone); tests on the
#: large extracts skip when it is absent.
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="session")
def fig4_6() -> Path:
    """Thesis Fig. 4.6 as a counts table."""
    return DATA / "fig4_6_counts.csv"


@pytest.fixture(scope="session")
def fig4_7() -> Path:
    """Thesis Fig. 4.7: the labels its rule gives."""
    return DATA / "fig4_7_labels.csv"


@pytest.fixture(scope="session")
def thesis_kb() -> KnowledgeBase:
    """The bayes KB of the embedded thesis study under the thesis's flat
    prior (the figures the README discusses); the hierarchical default has
    tests of its own."""
    return KnowledgeBase(prior="uniform").fit(thesis_episodes())


def write(path: Path, text: str) -> Path:
    """Write *text* (dedented by the caller) and return the path."""
    path.write_text(text, encoding="utf-8")
    return path
