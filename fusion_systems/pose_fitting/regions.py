"""The paper's per-finger regions S^(m) (eq. 2) and its objective (eq. 5)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix


def build_regions(points_O: np.ndarray, f_O: np.ndarray, *, tree: cKDTree,
                  min_points: int, initial_radius: float, growth: float):
    """Eq. 2: S^(m) = {s in O : |s - f^(m)| <= eps}, one eps for all fingers,
    grown by ``growth`` from ``initial_radius`` until every region holds at
    least ``min_points`` points (all of them, if the model is smaller). The
    sets are found by ball queries of the model's KD-tree (the same sets as
    a scan of all points, faster).

    Args:
        points_O: (N, 3) model points in O.
        f_O: (M, 3) the contacts moved into O by the initial estimate.
        tree: a cKDTree of ``points_O``.

    Returns:
        (regions, eps): a list of M (n_m, 3) arrays and the final eps (m).
    """
    needed = min(min_points, len(points_O))
    eps = initial_radius
    while np.min(tree.query_ball_point(f_O, eps, return_length=True)) < needed:
        eps *= growth
    return [points_O[members] for members in tree.query_ball_point(f_O, eps)], eps


def transform_fingers(x: np.ndarray, f_O: np.ndarray) -> np.ndarray:
    """q f q* + t (eq. 4 and 5) for x = [qw, qx, qy, qz, tx, ty, tz]. The
    quaternion is normalised first, so (1 + h, 0, 0, 0) is the identity, as
    the paper notes."""
    R = RotationMatrix(Quaternion(x[:4] / np.linalg.norm(x[:4]))).matrix()
    return f_O @ R.T + x[4:]


def finger_distances(x: np.ndarray, f_O: np.ndarray, regions) -> np.ndarray:
    """G(x) of eq. 5: each moved finger's distance to its nearest region point."""
    moved = transform_fingers(x, f_O)
    return np.array([np.sqrt(np.min(np.sum((region - p) ** 2, axis=1)))
                     for p, region in zip(moved, regions)])


def finger_offsets(x: np.ndarray, f_O: np.ndarray, regions) -> np.ndarray:
    """The vectors behind eq. 5 (moved finger minus its nearest region
    point), flattened to 3M: their squared norm is sum G(x)^2, the same
    objective, in the form ``scipy.optimize.least_squares(method="lm")``
    accepts (it needs at least as many residuals as the 7 unknowns)."""
    moved = transform_fingers(x, f_O)
    offsets = [p - region[np.argmin(np.sum((region - p) ** 2, axis=1))]
               for p, region in zip(moved, regions)]
    return np.concatenate(offsets)
