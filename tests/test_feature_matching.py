"""geometry.nearest_rows, FPFH's feature matching: the same nearest
neighbours, bit for bit, as the brute-force fixed-order sums it replaces,
ties included."""

import numpy as np
import pytest

from fusion_systems.vision.geometry import nearest_rows


def _brute_force(a, b):
    squared = (np.einsum("nk,nk->n", a, a)[:, None] + np.einsum("mk,mk->m", b, b)
               - 2.0 * np.einsum("nk,mk->nm", a, b))
    return np.argmin(squared, axis=1), np.argmin(squared, axis=0)


@pytest.mark.parametrize("case", range(60))
def test_nearest_rows_are_the_brute_force_ones(case):
    rng = np.random.default_rng(case)
    # Up to three of nearest_rows' blocks of rows, and FPFH's 33 bins at
    # its scale (each of its three histograms sums to 100).
    n, m = rng.integers(1, 600), rng.integers(1, 900)
    a, b = 100 * rng.random((n, 33)), 100 * rng.random((m, 33))
    if case % 3 == 0:  # repeated descriptors: exact ties
        a[1::4], b[1::5] = a[0], b[0]
    if case % 4 == 0:  # integer histograms: many equal distances
        a, b = np.round(a / 10), np.round(b / 10)
    to_b, to_a = nearest_rows(a, b)
    expected_to_b, expected_to_a = _brute_force(a, b)
    np.testing.assert_array_equal(to_b, expected_to_b)
    np.testing.assert_array_equal(to_a, expected_to_a)


@pytest.mark.parametrize("case", range(12))
def test_nearest_rows_tell_apart_neighbours_at_any_scale(case):
    # Neighbours 1e-9 apart (their squared distances differ by about the
    # BLAS products' rounding), at scales from 1e-30 to 1e30: the
    # fixed-order sums still decide.
    rng = np.random.default_rng(100 + case)
    scale = 10.0 ** [-30, 0, 30][case % 3]
    b = 100 * rng.random((300, 33))
    b[1::2] = b[0::2] + 1e-9 * rng.standard_normal((150, 33))
    a = b[rng.integers(0, 300, 200)] + 1e-9 * rng.standard_normal((200, 33))
    a, b = scale * a, scale * b
    to_b, to_a = nearest_rows(a, b)
    expected_to_b, expected_to_a = _brute_force(a, b)
    np.testing.assert_array_equal(to_b, expected_to_b)
    np.testing.assert_array_equal(to_a, expected_to_a)


def test_nearest_rows_refuses_mismatched_or_empty_inputs():
    with pytest.raises(ValueError, match=r"\(N, K\) and \(M, K\)"):
        nearest_rows(np.zeros((3, 33)), np.zeros((4, 32)))
    with pytest.raises(ValueError, match="non-empty"):
        nearest_rows(np.zeros((0, 33)), np.zeros((4, 33)))
