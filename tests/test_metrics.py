"""Pose errors, ADD and ADD-S, batched over time, against per-pose loops."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from scipy.spatial import cKDTree

from fusion_systems.metrics import (add, add_s, as_matrices, pose_error,
                                    pose_errors, poses_from_rows)
from fusion_systems.objects import object_surface_points
from fusion_systems.pose_fitting import model_index
from fusion_systems.visualization.timeseries import _pose_row


def _random_poses(rng, n, translation_m, angle_rad):
    return [RigidTransform(RollPitchYaw(rng.uniform(-angle_rad, angle_rad, 3)),
                           rng.uniform(-translation_m, translation_m, 3))
            for _ in range(n)]


def _loop_errors(X_est, X_true, points_O, surface):
    """The per-pose scoring the trials used before metrics.py."""
    rows = []
    for est, true in zip(X_est, X_true):
        dp = np.linalg.norm(est.translation() - true.translation())
        R = true.rotation().inverse() @ est.rotation()
        angle = R.ToAngleAxis().angle()
        p_OE = true.inverse().multiply(est.multiply(points_O.T)).T
        plane = 1e3 * np.mean(surface.surface_distances(p_OE))
        nearest, _ = cKDTree(true.multiply(points_O.T).T).query(
            est.multiply(points_O.T).T)
        rows.append([1e3 * dp, math.degrees(angle), plane,
                     1e3 * np.mean(nearest)])
    return np.array(rows)


@pytest.fixture(scope="module")
def can():
    points, normals = object_surface_points("can", n=20000, seed=0)
    return points[::10], model_index(points, normals)


def test_batched_errors_equal_the_per_pose_loop(can):
    points_O, surface = can
    rng = np.random.default_rng(4)
    X_true = [RigidTransform([0.5, 0.0, 0.0]) @ X
              for X in _random_poses(rng, 40, 0.01, 0.2)]
    X_est = [X @ dX for X, dX in zip(X_true, _random_poses(rng, 40, 0.02, 0.1))]
    expected = _loop_errors(X_est, X_true, points_O, surface)
    est = np.stack([X.GetAsMatrix4() for X in X_est])
    true = np.stack([X.GetAsMatrix4() for X in X_true])
    errors = pose_errors(est, true)
    np.testing.assert_allclose(errors["translation_mm"], expected[:, 0],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(errors["rotation_deg"], expected[:, 1],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(add_s(points_O, est, true, surface),
                               expected[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(add_s(points_O, est, true), expected[:, 3],
                               rtol=0, atol=1e-9)


def test_single_poses_give_floats(can):
    points_O, surface = can
    X_true = RigidTransform([0.5, 0.0, 0.0])
    X_est = RigidTransform(RotationMatrix.MakeZRotation(0.1),
                           [0.5, 0.003, 0.004])
    errors = pose_error(X_est, X_true)
    assert errors["translation_mm"] == pytest.approx(5.0, abs=1e-9)
    assert errors["rotation_deg"] == pytest.approx(math.degrees(0.1), abs=1e-9)
    assert isinstance(add(points_O, X_est, X_true), float)
    assert isinstance(add_s(points_O, X_est, X_true, surface), float)


def test_add_s_ignores_a_turn_about_the_axis_and_add_does_not(can):
    points_O, surface = can
    X_true = RigidTransform([0.5, 0.0, 0.0])
    X_turned = X_true @ RigidTransform(RotationMatrix.MakeZRotation(0.7))
    assert add_s(points_O, X_turned, X_true, surface) < 0.02
    # Each point moves by the chord 2 r sin(0.35) on the side (r = 33 mm).
    assert add(points_O, X_turned, X_true) > 10.0
    shift = RigidTransform([0.5, 0.0, 0.004])
    assert add(points_O, shift, X_true) == pytest.approx(4.0, abs=1e-9)


def test_rotation_error_is_accurate_near_zero_and_half_a_turn():
    tiny = RigidTransform(RotationMatrix.MakeXRotation(1e-7), [0, 0, 0])
    half = RigidTransform(RotationMatrix.MakeYRotation(math.pi - 1e-6))
    identity = np.eye(4)
    assert pose_error(tiny, identity)["rotation_deg"] == pytest.approx(
        math.degrees(1e-7), rel=1e-6)
    assert pose_error(half, identity)["rotation_deg"] == pytest.approx(
        math.degrees(math.pi - 1e-6), rel=1e-9)


def test_one_true_pose_broadcasts_against_many_estimates():
    rng = np.random.default_rng(1)
    est = np.stack([X.GetAsMatrix4() for X in _random_poses(rng, 5, 0.01, 0.1)])
    errors = pose_errors(est, RigidTransform())
    np.testing.assert_allclose(errors["translation_mm"],
                               1e3 * np.linalg.norm(est[:, :3, 3], axis=1))


def test_logged_rows_round_trip():
    rng = np.random.default_rng(2)
    poses = _random_poses(rng, 6, 0.1, 3.0)
    rows = np.array([_pose_row(X) for X in poses])
    np.testing.assert_allclose(poses_from_rows(rows),
                               np.stack([X.GetAsMatrix4() for X in poses]),
                               atol=1e-12)


def test_bad_shapes_are_refused(can):
    points_O, _ = can
    with pytest.raises(ValueError, match="poses"):
        as_matrices(np.eye(3))
    with pytest.raises(ValueError, match="X_est holds 2 poses"):
        pose_errors(np.stack([np.eye(4)] * 2), np.stack([np.eye(4)] * 3))
    with pytest.raises(ValueError, match="points_O"):
        add(points_O[:, :2], np.eye(4), np.eye(4))
    with pytest.raises(ValueError, match="rows"):
        poses_from_rows(np.zeros((3, 6)))


def test_trial_scores_add_s_on_a_stride_and_at_placing(can):
    from types import SimpleNamespace

    from fusion_systems.systems.pose_rectifier import NO_ESTIMATE
    from fusion_systems.grasping.phases import Phase
    from fusion_systems.trial import ADD_S_STRIDE, _errors

    points_O, surface = can
    rng = np.random.default_rng(3)
    n = 3 * ADD_S_STRIDE
    true = np.array([_pose_row(X) for X in _random_poses(rng, n, 0.01, 0.1)])
    est = np.array([_pose_row(X) for X in _random_poses(rng, n, 0.01, 0.1)])
    placing = ADD_S_STRIDE + 3
    log = SimpleNamespace(
        time=0.01 * np.arange(n), X_WO_true=true, X_WO_vision=est,
        X_WO_fused=est, valid=np.ones((n, 4)),
        phase=["transport" if k >= placing else "grasp" for k in range(n)],
        status=[NO_ESTIMATE] + ["fused"] * (n - 1))
    errors = _errors(log, points_O, RigidTransform(), surface,
                     placing=Phase.TRANSPORT)["vision"]
    assert np.isnan(errors["translation_mm"][0])
    assert np.isfinite(errors["translation_mm"][1:]).all()
    scored = np.flatnonzero(np.isfinite(errors["add_s_mm"]))
    assert list(scored) == [ADD_S_STRIDE, placing, 2 * ADD_S_STRIDE]
    assert errors["add_s_mm"][placing] == pytest.approx(add_s(
        points_O, poses_from_rows(est[placing:placing + 1])[0],
        poses_from_rows(true[placing:placing + 1])[0], surface), abs=1e-12)


def test_correlation_time_of_a_random_walk_and_of_white_noise():
    """White errors forget themselves at the first lag; a first-order
    Gauss-Markov error with time constant 1 s, sampled at 10 Hz, after
    about 1 s (its autocorrelation is exp(-lag / 1 s))."""
    from fusion_systems.metrics import error_correlation_time

    rng = np.random.default_rng(0)
    times = np.arange(2000) * 0.1
    white = rng.standard_normal((2000, 6))
    assert error_correlation_time(white, times) == pytest.approx(0.1)
    a = np.exp(-0.1 / 1.0)
    markov = np.zeros((2000, 6))
    for k in range(1, 2000):
        markov[k] = a * markov[k - 1] + np.sqrt(1 - a * a) * white[k]
    assert error_correlation_time(markov, times) == pytest.approx(1.0, abs=0.25)
    # A constant error never forgets itself; three samples are too few.
    assert error_correlation_time(np.ones((10, 6)), times[:10]) is None
    assert error_correlation_time(white[:2], times[:2]) is None
    with pytest.raises(ValueError, match="must match"):
        error_correlation_time(white, times[:5])
