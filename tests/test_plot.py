"""Every figure renders to a real PNG of the expected pixel size."""

from __future__ import annotations

import struct
from pathlib import Path

import matplotlib
import matplotlib.image
import numpy as np
import pytest
from scipy import stats

from semkg import plot
from semkg.cli import main
from semkg.data import thesis_episodes, thesis_study_path
from semkg.errors import ParameterError, UnknownNameError
from semkg.evaluation import cross_validate
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the IHDR chunk, checking the PNG signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def _check(path: Path, width: int, height: int) -> None:
    assert _png_size(path) == (width, height)
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[:2] == (height, width)
    assert np.ptp(pixels[..., :3]) > 0.5  # something was drawn, not a blank canvas


def test_heatmap(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    expected = {
        "p_required": thesis_kb.masses_[..., 0],
        "mean": thesis_kb.mean_,
        "confidence": thesis_kb.confidence_,
    }
    for value, cells in expected.items():
        figure = plot.heatmap(thesis_kb, value=value, size=(6, 4), dpi=50)
        # the cells drawn are the KB's numbers, actions as rows, objects as columns
        axes = figure.axes[0]
        np.testing.assert_array_equal(np.asarray(axes.images[0].get_array()), cells)
        assert [t.get_text() for t in axes.get_yticklabels()] == list(thesis_kb.actions)
        assert [t.get_text() for t in axes.get_xticklabels()] == list(thesis_kb.objects)
        i, j = thesis_kb.action_index("cut the apple"), thesis_kb.object_index("knife")
        texts = {(round(t.get_position()[1]), round(t.get_position()[0])): t for t in axes.texts}
        assert texts[(i, j)].get_text() == f"R\n{cells[i, j]:.2f}"
        _check(plot.save_figure(figure, tmp_path / f"{value}.png"), 300, 200)


def test_posterior(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    pairs = plot.parse_pairs(thesis_kb, ["cut the apple:knife", "write something down:paper"])
    assert pairs == [("cut the apple", "knife"), ("write something down", "paper")]
    figure = plot.posterior(thesis_kb, pairs)
    _check(plot.save_figure(figure, tmp_path / "posterior.png"), 800, 450)
    assert len(figure.axes[0].lines) == 2 + 2  # two densities, two thresholds
    # the density drawn is the pair's Beta posterior; uniform prior: knife 30 of 30
    knife = figure.axes[0].lines[0]
    theta, density = knife.get_xdata(), knife.get_ydata()
    inner = (theta > 0) & (theta < 1)
    np.testing.assert_allclose(density[inner], stats.beta(31, 1).pdf(theta[inner]), rtol=1e-9)
    assert knife.get_label() == "cut the apple × knife: required (0.96)"
    assert [line.get_xdata()[0] for line in figure.axes[0].lines[2:]] == [0.3, 0.9]


def test_reliability_from_evaluation_and_arrays(tmp_path: Path) -> None:
    evaluation = cross_validate(KnowledgeBase(), thesis_episodes(), groups="participant")
    _check(plot.save_figure(plot.reliability(evaluation), tmp_path / "a.png"), 550, 550)
    # The action posterior's diagram (default) and the objects' one differ.
    actions = plot.reliability(evaluation, method="names_closed")
    objects = plot.reliability(evaluation, method="objects")
    assert "action posterior" in actions.axes[0].get_title()
    assert "objects" in objects.axes[0].get_title()
    with pytest.raises(ParameterError, match="method must be one of"):
        plot.reliability(evaluation, method="majority")
    rng = np.random.default_rng(0)
    p = rng.uniform(size=500)
    figure = plot.reliability(predicted=p, observed=rng.uniform(size=500) < p, dpi=40)
    _check(plot.save_figure(figure, tmp_path / "b.png"), 220, 220)


def test_graph(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    figure = plot.object_action_graph(thesis_kb)
    _check(plot.save_figure(figure, tmp_path / "graph.png"), 900, 600)


def test_into_own_axes(thesis_kb: KnowledgeBase) -> None:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 4))
    left, right = figure.subplots(1, 2)
    assert plot.heatmap(thesis_kb, ax=left) is figure
    assert plot.object_action_graph(thesis_kb, ax=right) is figure


def test_no_pyplot_state(thesis_kb: KnowledgeBase) -> None:
    import sys

    plot.heatmap(thesis_kb)
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []
    assert matplotlib.get_backend()  # untouched: plot never switches backends


@pytest.mark.parametrize(
    ("call", "error"),
    [
        (lambda kb: plot.parse_pairs(kb, ["knife"]), ParameterError),
        (lambda kb: plot.parse_pairs(kb, ["cut the apple:knif"]), UnknownNameError),
        (lambda kb: plot.posterior(kb, []), ParameterError),
        (lambda kb: plot.reliability(), ParameterError),
        (lambda kb: plot.reliability(predicted=[0.5], observed=[True, False]), ParameterError),
        (lambda kb: plot.heatmap(kb, value="median"), ValueError),
    ],
)
def test_refusals(thesis_kb: KnowledgeBase, call: object, error: type[Exception]) -> None:
    with pytest.raises(error):
        call(thesis_kb)  # type: ignore[operator]


@pytest.fixture(scope="module")
def kb_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("plot") / "kb.ttl"
    return write_kb(KnowledgeBase().fit(thesis_episodes()), path)


@pytest.mark.parametrize(
    ("options", "size"),
    [
        (["--kind", "heatmap", "--value", "mean"], (900, 500)),
        (["--kind", "posterior", "--pairs", "cut the apple:board", "--size", "4x3"], (400, 300)),
        (["--kind", "posterior"], (800, 450)),
        (["--kind", "graph", "--dpi", "50"], (450, 300)),
        (["--kind", "reliability", "--episodes", str(thesis_study_path())], (550, 550)),
    ],
)
def test_cli(kb_file: Path, tmp_path: Path, options: list[str], size: tuple[int, int]) -> None:
    out = tmp_path / "figure.png"
    assert main(["plot", str(kb_file), "-o", str(out), *options]) == 0
    _check(out, *size)


def test_cli_refusals(kb_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.png"
    assert main(["plot", str(kb_file), "--kind", "reliability", "-o", str(out)]) == 1
    assert "needs --episodes" in capsys.readouterr().err
    assert (
        main(["plot", str(kb_file), "--kind", "posterior", "--pairs", "x:knife", "-o", str(out)])
        == 1
    )
    assert "unknown action" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit) as exit_:
        main(["plot", str(kb_file), "--kind", "graph", "--size", "big", "-o", str(out)])
    assert exit_.value.code == 2
