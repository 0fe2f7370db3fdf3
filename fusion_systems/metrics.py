"""Pose errors of estimates against the true pose, vectorised over time.

Every function takes poses as a ``RigidTransform``, a (4, 4) homogeneous
matrix, or a (T, 4, 4) stack of them (one per sample of a trial), and
returns a float for a single pose or a (T,) array for a stack:

- :func:`pose_errors`: translation (mm) and rotation (deg) errors;
- :func:`add`: ADD (mm), the mean distance between each model point at the
  estimate and the same point at the true pose (Hinterstoisser et al.,
  ACCV 2012);
- :func:`add_s`: ADD-S (mm), the mean distance from each model point at the
  estimate to the model at the true pose (symmetry-aware), scored in one
  batched nearest-neighbour query for all samples.

:func:`covariance_consistency` asks whether an estimator's covariances
cover its errors (the normalised estimation error squared, NEES), and
:func:`error_correlation_time` how long its errors last.

:func:`poses_from_rows` turns logged ``[x, y, z, qw, qx, qy, qz]`` rows into
such a stack.
"""

import math

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from fusion_systems.pose_fitting.model_index import ModelIndex, plane_distances


def as_matrices(X) -> np.ndarray:
    """``X`` (RigidTransform, (4, 4) or (T, 4, 4)) as a (T, 4, 4) array."""
    if isinstance(X, RigidTransform):
        return X.GetAsMatrix4()[None]
    X = np.asarray(X, float)
    if X.shape == (4, 4):
        return X[None]
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise ValueError(
            f"poses must be a RigidTransform, (4, 4) or (T, 4, 4), got shape "
            f"{X.shape}")
    return X


def poses_from_rows(rows: np.ndarray) -> np.ndarray:
    """(T, 4, 4) poses of logged (T, 7) rows [x, y, z, qw, qx, qy, qz]; the
    quaternions are normalised."""
    rows = np.asarray(rows, float)
    if rows.ndim != 2 or rows.shape[1] != 7:
        raise ValueError(f"rows must be (T, 7), got shape {rows.shape}")
    X = np.tile(np.eye(4), (len(rows), 1, 1))
    if len(rows):
        X[:, :3, :3] = Rotation.from_quat(rows[:, 3:7],
                                          scalar_first=True).as_matrix()
    X[:, :3, 3] = rows[:, :3]
    return X


def _pair(X_est, X_true) -> tuple[np.ndarray, np.ndarray, bool]:
    """Both as (T, 4, 4) stacks of one length, and whether both were single."""
    est, true = as_matrices(X_est), as_matrices(X_true)
    if len(est) != len(true) and 1 not in (len(est), len(true)):
        raise ValueError(f"X_est holds {len(est)} poses and X_true "
                         f"{len(true)}; expected equal counts (or one)")
    single = np.ndim(X_est) != 3 and np.ndim(X_true) != 3
    est, true = np.broadcast_arrays(est, true)
    return est, true, single


def _result(values: np.ndarray, single: bool):
    return float(values[0]) if single else values


def _relative(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """X_true⁻¹ X_est per sample: the estimate in the true object frame."""
    R_true_T = np.swapaxes(true[:, :3, :3], 1, 2)
    X = np.tile(np.eye(4), (len(est), 1, 1))
    X[:, :3, :3] = R_true_T @ est[:, :3, :3]
    X[:, :3, 3] = np.einsum("tij,tj->ti", R_true_T,
                            est[:, :3, 3] - true[:, :3, 3])
    return X


def pose_errors(X_est, X_true) -> dict:
    """Translation (mm) and rotation (deg) errors of estimates.

    Returns:
        {"translation_mm", "rotation_deg"}: floats for single poses, (T,)
        arrays for stacks. The rotation error is the angle of R_true⁻¹ R_est,
        from atan2 of its sine and cosine (accurate near 0 and 180 deg).
    """
    est, true, single = _pair(X_est, X_true)
    translation = np.linalg.norm(est[:, :3, 3] - true[:, :3, 3], axis=1)
    R = np.swapaxes(true[:, :3, :3], 1, 2) @ est[:, :3, :3]
    cosine = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
    axis = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                     R[:, 1, 0] - R[:, 0, 1]], axis=1)
    angle = np.arctan2(np.linalg.norm(axis, axis=1) / 2.0, cosine)
    return {"translation_mm": _result(1e3 * translation, single),
            "rotation_deg": _result(np.degrees(angle), single)}


def pose_error(X_est, X_true) -> dict:
    """:func:`pose_errors` of one estimate, as floats."""
    errors = pose_errors(as_matrices(X_est)[0], as_matrices(X_true)[0])
    return {key: float(value) for key, value in errors.items()}


def transform_error(X_est, X_true) -> tuple[float, float]:
    """(translation in m, rotation in rad) of one estimate: :func:`pose_error`
    in SI units."""
    error = pose_error(X_est, X_true)
    return 1e-3 * error["translation_mm"], float(np.radians(error["rotation_deg"]))


def _check_points(points_O) -> np.ndarray:
    points = np.asarray(points_O, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points_O must be (N, 3) with N >= 1, got shape "
                         f"{points.shape}")
    return points


def _points_in_true_frame(points_O, X_est, X_true):
    """(T, N, 3) model points at the estimate, in the true object frame."""
    points = _check_points(points_O)
    est, true, single = _pair(X_est, X_true)
    X = _relative(est, true)
    p = np.einsum("tij,nj->tni", X[:, :3, :3], points) + X[:, None, :3, 3]
    return points, p, single


def add(points_O, X_est, X_true):
    """ADD (mm): the mean distance between corresponding model points at the
    estimate and at the true pose."""
    points, p, single = _points_in_true_frame(points_O, X_est, X_true)
    return _result(1e3 * np.linalg.norm(p - points, axis=2).mean(axis=1),
                   single)


def add_s(points_O, X_est, X_true, surface: ModelIndex | None = None):
    """ADD-S (mm): the mean distance from each model point at the estimate to
    the model at the true pose (symmetry-aware).

    The distances are measured in the true object frame, where the model
    stands still, so all samples share one nearest-neighbour query.

    Args:
        points_O: (N, 3) model points in O.
        X_est, X_true: the estimates and true poses of O.
        surface: the model's index (dense points with normals): the distance
            is then to the surface the points sample (the nearest sample's
            tangent plane, :meth:`ModelIndex.surface_distances`), so the
            sampling density puts no floor under it: a can turned about its
            axis scores ~0, not half a sample spacing. Without it, to the
            nearest of ``points_O``.
    """
    points, p, single = _points_in_true_frame(points_O, X_est, X_true)
    flat = p.reshape(-1, 3)
    # Exact nearest neighbours: the same answer on any number of threads.
    if surface is None:
        distances, _ = cKDTree(points).query(flat, workers=-1)
    else:
        _, index = surface.tree.query(flat, workers=-1)
        distances = plane_distances(flat, surface.points_O[index],
                                    surface.normals_O[index], surface.spacing)
    return _result(1e3 * distances.reshape(p.shape[:2]).mean(axis=1), single)


# The share of a consistent estimator's errors inside its covariance's
# 99 % ellipsoid (the NEES test of Bar-Shalom, Li and Kirubarajan 2001,
# Sec. 5.4).
CONSISTENCY_LEVEL = 0.99


def _nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """e^T C^-1 e per sample ((T, k) errors, (T, k, k) covariances)."""
    return np.einsum("ti,ti->t", errors,
                     np.linalg.solve(covariances, errors[..., None])[..., 0])


def covariance_consistency(errors, covariances) -> dict:
    """How well covariances cover the errors they claim to describe.

    Args:
        errors: (T, 6) pose errors xi = [w; v] (rad, m) in the convention of
            the covariances (for this project's: X_true = X_est exp(xi), in
            O, ``pose_fitting.prior.pose_error(X_est, X_true)``).
        covariances: (T, 6, 6) the estimator's covariance of each error.

    Returns:
        ``{"samples", "median_nees", "within_99_percent",
        "rotation": {...}, "translation": {...}}``: the median NEES
        e^T C^-1 e (a consistent estimator's is chi-square with 6 degrees of
        freedom: median 5.35) and the share of samples inside the 99 %
        ellipsoid (0.99 for a consistent one; far less: overconfident), and
        the same for the rotation's and the translation's marginals (3
        degrees of freedom: median 2.37), each with ``"consistent_median"``
        beside it. Samples with a non-finite error or covariance are left
        out; None without any.

    Raises:
        ValueError: shapes other than (T, 6) and (T, 6, 6).
    """
    e = np.asarray(errors, float)
    C = np.asarray(covariances, float)
    if e.ndim != 2 or e.shape[1] != 6 or C.shape != (len(e), 6, 6):
        raise ValueError(f"errors must be (T, 6) and covariances (T, 6, 6), "
                         f"got {e.shape} and {C.shape}")
    finite = np.isfinite(e).all(axis=1) & np.isfinite(C).all(axis=(1, 2))
    e, C = e[finite], 0.5 * (C[finite] + np.swapaxes(C[finite], 1, 2))
    if not len(e):
        return None

    def part(block, dof):
        nees = _nees(e[:, block], C[:, block, block])
        return {"median_nees": round(float(np.median(nees)), 3),
                "consistent_median": round(float(chi2.median(dof)), 2),
                "within_99_percent": round(float(np.mean(
                    nees <= chi2.ppf(CONSISTENCY_LEVEL, dof))), 3)}

    out = {"samples": int(len(e)), **part(slice(0, 6), 6)}
    out["rotation"] = part(slice(0, 3), 3)
    out["translation"] = part(slice(3, 6), 3)
    return out


def error_correlation_time(errors, times) -> float | None:
    """How long a stream's translation errors remember themselves (s): the
    first lag at which their autocorrelation (the errors less their mean,
    averaged over the pairs of samples that far apart, in bins of the
    median sample spacing, over their variance) falls below 1/e. None when
    it never does within the samples (or there are fewer than three).

    Args:
        errors: (K, 6) pose errors [w; v] (only v is used).
        times: (K,) their times (s), increasing.
    """
    v = np.asarray(errors, float)[:, 3:]
    t = np.asarray(times, float)
    if v.ndim != 2 or len(v) != len(t):
        raise ValueError(f"errors (K, 6) and times (K,) must match, got "
                         f"{np.shape(errors)} and {np.shape(times)}")
    finite = np.isfinite(v).all(axis=1) & np.isfinite(t)
    v, t = v[finite], t[finite]
    if len(t) < 3 or np.any(np.diff(t) <= 0):
        return None
    v = v - v.mean(axis=0)
    variance = float(np.mean(np.sum(v * v, axis=1)))
    if variance == 0:
        return None
    step = float(np.median(np.diff(t)))
    i, j = np.triu_indices(len(t), k=1)
    lag_bins = np.rint((t[j] - t[i]) / step).astype(int)
    products = np.sum(v[i] * v[j], axis=1)
    sums = np.bincount(lag_bins, weights=products)
    counts = np.bincount(lag_bins)
    for k in range(1, len(sums)):
        if counts[k] and sums[k] / counts[k] / variance < math.exp(-1.0):
            return k * step
    return None
