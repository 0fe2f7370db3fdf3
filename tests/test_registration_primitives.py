"""geometry's registration primitives, made faster, give bit for bit what
the plainer code they replaced gave (so every pose found before is found
now): ransac_rigid's hypothesis distances (einsum) and edge lengths
(np.linalg.norm), voxel_downsample's voxels (np.unique of the index
rows); and RANSAC finds a transform hidden among outliers."""

import numpy as np
import pytest

from fusion_systems.vision.geometry import (_edge_lengths, _squared_distances, kabsch,
                                            ransac_rigid, voxel_downsample)


def _einsum_distances(T, p_A, p_B):
    moved = np.einsum("hij,nj->hni", T[:, :3, :3], p_A) + T[:, None, :3, 3]
    return np.sum((moved - p_B) ** 2, axis=2)


@pytest.mark.parametrize("case", range(40))
def test_hypotheses_distances_are_the_einsum_ones(case):
    rng = np.random.default_rng(case)
    n, h = int(rng.integers(3, 500)), int(rng.integers(1, 2500))
    p_A = rng.normal(0.0, rng.uniform(0.01, 1.0), (n, 3))
    p_B = p_A + rng.normal(0.0, 0.01, (n, 3))
    T = kabsch(p_A[rng.integers(0, n, (h, 3))], p_B[rng.integers(0, n, (h, 3))])
    np.testing.assert_array_equal(_squared_distances(T, p_A, p_B),
                                  _einsum_distances(T, p_A, p_B))


def test_ransac_finds_the_transform_among_outliers():
    rng = np.random.default_rng(3)
    p_A = rng.uniform(-0.05, 0.05, (200, 3))
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    p_B = p_A @ R.T + [0.1, -0.2, 0.3] + rng.normal(0.0, 0.001, (200, 3))
    p_B[:120] = rng.uniform(-0.3, 0.3, (120, 3))  # 60 % outliers
    T, inliers = ransac_rigid(p_A, p_B, threshold=0.005, iterations=2000,
                              rng=np.random.default_rng(0), edge_tolerance=0.1)
    # 80 points with 1 mm noise: the refit is well within a millimetre.
    assert set(range(120, 200)) <= set(inliers) and len(inliers) < 90
    np.testing.assert_allclose(T[:3, :3], R, atol=2e-2)
    np.testing.assert_allclose(T[:3, 3], [0.1, -0.2, 0.3], atol=1e-3)


@pytest.mark.parametrize("n", [3, 50, 200, 350, 1300])
def test_edge_lengths_are_the_norms_of_the_differences(n):
    # Below about 350 points the lengths come from the matrix of every
    # pair, above from the draws.
    rng = np.random.default_rng(n)
    p = rng.normal(0.0, 0.05, (n, 3))
    draws = rng.integers(0, n, (40000, 3))
    expected = np.stack([np.linalg.norm(p[draws[:, i]] - p[draws[:, j]], axis=1)
                         for i, j in ((0, 1), (1, 2), (0, 2))], axis=1)
    np.testing.assert_array_equal(_edge_lengths(p, draws), expected)


def _rows_voxels(points, voxel):
    key = np.floor(points / voxel).astype(np.int64)
    _, group, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    total = np.zeros((len(count), 3))
    np.add.at(total, group.ravel(), points)
    return total / count[:, None]


@pytest.mark.parametrize("case", range(20))
def test_voxels_are_those_of_the_index_rows(case):
    rng = np.random.default_rng(case)
    points = (rng.normal(0.0, rng.uniform(0.01, 1.0), (int(rng.integers(1, 40000)), 3))
              + rng.normal(0.0, 1.0, 3))
    voxel = float(rng.uniform(0.001, 0.02))
    np.testing.assert_array_equal(voxel_downsample(points, voxel),
                                  _rows_voxels(points, voxel))


def test_voxels_of_a_span_too_wide_for_one_integer_and_of_nothing():
    points = np.array([[0.0, 0.0, 0.0], [1e5, 1e5, 1e5], [1e5, 1e5, 1e5 + 1e-6]])
    np.testing.assert_array_equal(voxel_downsample(points, 1e-6),
                                  _rows_voxels(points, 1e-6))
    assert voxel_downsample(np.zeros((0, 3)), 0.005).shape == (0, 3)
