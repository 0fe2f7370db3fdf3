"""The near-symmetries of a model: rotations about its principal axes that
map its samples onto its surface. The fast method starts from them as well
as from draws of the prior when a fit with the vision prior is poor: vision
often confuses the poses a (near-)symmetric object looks alike in. And its
continuous one, when it is (nearly) a body of revolution: the turn about its
axis moves no surface point off the surface, so depth and contacts cannot
see it (:func:`revolution_twist`)."""

from __future__ import annotations

import functools

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

# The turns tried about each principal axis (a quarter, a third, a half).
_ANGLES = [np.pi / 2, 2 * np.pi / 3, np.pi]
# A turn is a near-symmetry when the turned samples lie on average within a
# sample spacing (how far apart samples of one surface lie) plus the depth
# noise of a Kinect-class camera at 1 m (1.6 mm, Khoshelham & Oude Elberink
# 2012, as in ``vision/depth_noise.py``) of the model: vision cannot tell
# such poses apart.
_DEPTH_NOISE_AT_1_M = 1.6e-3
_SAMPLES = 1000
# Normals of an acquired model's carved voxels from 20 neighbours are
# 10-60 deg off (README); PCA over 60 (a patch about 10 mm across at 1.25 mm
# voxels) sees the surface's shape rather than its voxel steps.
_SMOOTH_NEIGHBOURS = 60
# A motion is a continuous symmetry when the information the surface gives
# on it is this share of the next-weakest motion's, or less: the acquired
# 330 ml can measured 0.013, the YCB objects 0.22 (soup can) to 0.95.
_REVOLUTION_RATIO = 0.1


@functools.lru_cache(maxsize=8)
def model_symmetries(index) -> list:
    """[X_OS]: the turns S of the model of ``index`` (a
    :class:`~fusion_systems.pose_fitting.model_index.ModelIndex`, cached by
    identity) about its principal axes through its centroid that map its
    samples to within a spacing plus 1.6 mm of its surface on average, as
    rigid transforms in O: poses X_PO and X_PO X_OS of the object look alike."""
    points, centre = index.points_O, index.centre
    step = max(1, len(points) // _SAMPLES)
    sample = points[::step] - centre
    _, axes = np.linalg.eigh(sample.T @ sample)
    out = []
    for axis in axes.T:
        for angle in _ANGLES:
            R = RotationMatrix(AngleAxis(angle, axis))
            turned = sample @ R.matrix().T + centre
            distances, _ = index.tree.query(turned)
            if np.mean(distances) <= index.spacing + _DEPTH_NOISE_AT_1_M:
                out.append(RigidTransform(R, centre - R.multiply(centre)))
    return out


def revolution_twist(points_O: np.ndarray) -> np.ndarray | None:
    """The unit twist u = [a; c x a] (in O, the error convention [w; v] of
    ``PoseFit.covariance``: a turn about the unit axis a through the point
    c) along which the surface sampled by ``points_O`` (N x 3, metres) is
    nearly invariant, or None when it has none.

    Each sample's point-to-plane distance changes with a motion xi by
    J xi, J = [p x n; n], with the normals n of a PCA over
    ``_SMOOTH_NEIGHBOURS`` neighbours; the surface's information on the
    motions is sum J^T J (rotations scaled by the samples' RMS radius, so
    that both halves are displacements). Its weakest motion is the
    symmetry when it is a turn and its information at most
    ``_REVOLUTION_RATIO`` of the next-weakest's.

    Raises:
        ValueError: ``points_O`` not N x 3 finite with N >= 60.
    """
    import open3d as o3d

    points = np.asarray(points_O, float)
    if (points.ndim != 2 or points.shape[1] != 3
            or len(points) < _SMOOTH_NEIGHBOURS
            or not np.all(np.isfinite(points))):
        raise ValueError("points_O must be N x 3 finite points with N >= "
                         f"{_SMOOTH_NEIGHBOURS}, got shape {points.shape}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(
        o3d.geometry.KDTreeSearchParamKNN(_SMOOTH_NEIGHBOURS))
    normals = np.asarray(cloud.normals)
    centre = points.mean(axis=0)
    q = points - centre
    radius = float(np.sqrt(np.mean(np.sum(q ** 2, axis=1))))
    J = np.hstack([np.cross(q, normals) / radius, normals])
    values, vectors = np.linalg.eigh(J.T @ J)
    weakest = vectors[:, 0]
    turn = np.linalg.norm(weakest[:3])
    if turn < 0.9 or values[0] > _REVOLUTION_RATIO * values[1]:
        return None
    a = weakest[:3] / turn
    # The scaled twist about the centroid: w = a turn / radius, v = c' x w
    # with c' the axis point relative to the centroid.
    w, v = weakest[:3] / radius, weakest[3:]
    c = centre + np.cross(w, v) / (w @ w)
    return np.concatenate([a, np.cross(c, a)])


@functools.lru_cache(maxsize=8)
def model_revolution_twist(index) -> np.ndarray | None:
    """:func:`revolution_twist` of the samples of ``index`` (a
    :class:`~fusion_systems.pose_fitting.model_index.ModelIndex`, cached by
    identity)."""
    return revolution_twist(index.points_O)
