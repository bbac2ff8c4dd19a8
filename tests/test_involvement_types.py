"""The type model's fast paths against straightforward computations of the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from semkg.data import thesis_episodes
from semkg.involvement_types import (
    _fit_type_factors,
    _TypeTable,
    base_distribution,
    fit_type_model,
    sum_types,
    type_probabilities,
)


def _random_counts(seed: int, shape: tuple[int, int] = (6, 9)) -> np.ndarray:
    """``(A, O, 8)`` type counts with many empty pairs and types."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 6, shape + (8,)).astype(np.int64)
    counts[rng.random(shape + (8,)) < 0.5] = 0
    counts[rng.random(shape) < 0.3] = 0  # pairs never seen
    return counts


def _base_written_out(type_counts: np.ndarray) -> np.ndarray:
    """The base distribution by its definition, pair by pair, on float counts."""
    counts = type_counts.astype(np.float64)
    counts[..., 0] = 0.0
    total = counts.sum(axis=(0, 1))
    overall = (total + 1.0) / (total.sum() + 7.0)
    overall[0] = 0.0
    n_actions, n_objects = counts.shape[:2]
    out = np.zeros(counts.shape)
    for a in range(n_actions):
        pooled_a = counts[a].sum(axis=0)
        action = (pooled_a + overall) / (pooled_a.sum() + 1.0)
        for o in range(n_objects):
            pooled_o = counts[:, o].sum(axis=0)
            thing = (pooled_o + overall) / (pooled_o.sum() + 1.0)
            out[a, o] = (action + thing) * 0.5
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_base_distribution_of_whole_counts_is_the_written_out_one(seed: int) -> None:
    counts = _random_counts(seed)
    expected = _base_written_out(counts)
    # Pooled as integers or as floats: sums of whole numbers, the same numbers.
    assert np.array_equal(base_distribution(counts), expected)
    assert np.array_equal(base_distribution(counts.astype(np.float64)), expected)
    assert np.array_equal(base_distribution(counts.astype(np.int32)), expected)


def test_type_model_of_whole_counts_equals_that_of_float_counts() -> None:
    types = thesis_episodes().type_counts()
    whole = fit_type_model(types)
    floats = fit_type_model(types.astype(np.float64))
    assert whole.concentration == floats.concentration
    assert np.array_equal(whole.base, floats.base)
    # The involved counts given or summed here: the same fit.
    factors, gamma = _fit_type_factors(types, involved=sum_types(types, range(1, 8)))
    assert gamma == whole.concentration
    assert np.array_equal(factors.full(), whole.base)


@pytest.mark.parametrize("seed", [0, 3])
def test_type_table_columns_are_the_whole_tables_columns(seed: int) -> None:
    counts = _random_counts(seed)
    rng = np.random.default_rng(seed)
    involved = sum_types(counts, range(1, 8))
    involvement = rng.uniform(0.01, 0.99, involved.shape)
    model = fit_type_model(counts)
    expected = type_probabilities(involvement, involved, counts, model)
    factors, gamma = _fit_type_factors(counts)
    table = _TypeTable(involvement, involved, counts, factors, gamma)
    assert np.array_equal(table(), expected)
    flat = expected.reshape(expected.shape[0], -1)
    # Any columns, type 0 (not involved) among them, repeated and out of order.
    wanted = rng.integers(0, flat.shape[1], 40)
    wanted[:3] = [0, 8, 17]
    assert np.array_equal(table.columns(wanted), flat[:, wanted])
    assert table.columns(np.zeros(0, np.intp)).shape == (counts.shape[0], 0)


def test_type_probabilities_are_the_formula_pair_by_pair() -> None:
    counts = _random_counts(4)
    rng = np.random.default_rng(4)
    involved = sum_types(counts, range(1, 8))
    involvement = rng.uniform(0.01, 0.99, involved.shape)
    model = fit_type_model(counts)
    found = type_probabilities(involvement, involved, counts, model)
    gamma = model.concentration
    for a in range(counts.shape[0]):
        for o in range(counts.shape[1]):
            p = involvement[a, o]
            assert found[a, o, 0] == 1.0 - p
            for t in range(1, 8):
                split = (float(counts[a, o, t]) + gamma * model.base[a, o, t]) / (
                    involved[a, o] + gamma
                )
                assert found[a, o, t] == p * split
    np.testing.assert_allclose(found.sum(axis=-1), 1.0)
