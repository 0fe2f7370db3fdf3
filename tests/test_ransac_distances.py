"""geometry.ransac_rigid scores its hypotheses with element-wise sums that
give, bit for bit, the ``einsum`` distances it used before (so every pose
it found then it finds now), and finds a transform hidden among outliers."""

import numpy as np
import pytest

from fusion_systems.vision.geometry import _squared_distances, kabsch, ransac_rigid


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
