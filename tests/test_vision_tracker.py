"""The depth tracker (fusion_systems.tracking.tracker) on a synthetic depth
image of a box, part of it hidden by a "finger"."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from conftest import box_model
from fusion_systems.metrics import transform_error
from fusion_systems.tracking import TrackingModel, track_object
from fusion_systems.tracking.tracker import (TrackResult, fit_table_plane,
                                             with_recognition_turn)
from fusion_systems.vision.camera import CameraIntrinsics, look_at

INTRINSICS = CameraIntrinsics(width=320, height=240, fx=262.5, fy=262.5,
                              cx=159.5, cy=119.5)
X_WC = look_at(np.array([0.0, -0.6, 0.5]), np.array([0.0, 0.0, 0.05]))
X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.0, 0.0, 0.05])


def _ray_cast(X_WB, half):
    """Depth (m) of each pixel's ray hitting the box of half sides ``half``
    at X_WB (slab method), inf where it misses."""
    v, u = np.mgrid[0:INTRINSICS.height, 0:INTRINSICS.width]
    d_C = np.stack([(u - INTRINSICS.cx) / INTRINSICS.fx,
                    (v - INTRINSICS.cy) / INTRINSICS.fy,
                    np.ones(u.shape)], axis=-1)  # z = 1: t is the depth
    X_BC = X_WB.inverse() @ X_WC
    d_B = d_C @ X_BC.rotation().matrix().T
    o_B = X_BC.translation()
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o_B) / d_B, (half - o_B) / d_B
    near = np.minimum(t1, t2).max(axis=-1)
    far = np.maximum(t1, t2).min(axis=-1)
    return np.where((near <= far) & (near > 0), near, np.inf)


@pytest.fixture(scope="module")
def scene():
    model = TrackingModel.of(*box_model(n=20000))
    box = _ray_cast(X_WO, np.array([0.03, 0.02, 0.05]))
    # A finger-sized box in front of the object's near face.
    finger_depth = _ray_cast(X_WO @ RigidTransform([0.0, -0.035, 0.0]),
                             np.array([0.01, 0.01, 0.04]))
    finger = finger_depth < box
    depth = np.minimum(box, finger_depth)
    assert finger.sum() > 100  # the finger hides part of the object
    rng = np.random.default_rng(0)
    depth = depth + 0.001 * rng.standard_normal(depth.shape)
    return model, depth, finger


def test_tracks_from_a_nearby_prediction_with_the_hand_masked(scene):
    model, depth, finger = scene
    predicted = X_WO @ RigidTransform(RollPitchYaw(0.03, -0.02, 0.04),
                                      [0.006, -0.004, 0.003])
    result = track_object(depth, INTRINSICS, X_WC, model, predicted,
                          exclude=finger)
    assert result.valid, result.status
    translation, rotation = transform_error(result.X_WO, X_WO)
    # 6-7 mm and 3 deg off to start; 1 mm of depth noise on 2 faces seen.
    assert translation < 0.0015 and rotation < np.radians(1.0)
    sigma = np.sqrt(np.diag(result.covariance))
    assert np.all(sigma[3:] < 0.005) and np.all(np.isfinite(sigma))
    again = track_object(depth, INTRINSICS, X_WC, model, predicted,
                         exclude=finger)
    np.testing.assert_array_equal(again.X_WO.GetAsMatrix4(),
                                  result.X_WO.GetAsMatrix4())


def test_the_unmasked_hand_pulls_the_estimate(scene):
    """Why the hand is masked: its points pair with the model's near face."""
    model, depth, finger = scene
    predicted = X_WO @ RigidTransform([0.006, -0.004, 0.003])
    masked = track_object(depth, INTRINSICS, X_WC, model, predicted,
                          exclude=finger)
    unmasked = track_object(depth, INTRINSICS, X_WC, model, predicted)
    masked_error = transform_error(masked.X_WO, X_WO)[0]
    unmasked_error = (np.inf if not unmasked.valid
                      else transform_error(unmasked.X_WO, X_WO)[0])
    assert masked_error < unmasked_error


def test_leaves_the_table_out():
    """A box standing on a table: the table's points would pull the model
    down; with the table's plane (found in the image) they are left out."""
    model = TrackingModel.of(*box_model(n=20000))
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.0, 0.0, 0.05])
    box = _ray_cast(X_WB, np.array([0.03, 0.02, 0.05]))
    table = _ray_cast(RigidTransform([0.0, 0.0, -0.01]),
                      np.array([0.5, 0.5, 0.01]))
    depth = np.minimum(box, table)
    plane = fit_table_plane(depth, INTRINSICS, threshold=0.004)
    p_WC = X_WC.translation()
    n_W = X_WC.rotation().multiply(plane[0])
    # The plane is the table top z = 0 (its normal up, towards the camera).
    np.testing.assert_allclose(n_W, [0, 0, 1], atol=1e-3)
    assert abs(plane[1] + n_W @ -p_WC) < 1e-3
    predicted = X_WB @ RigidTransform([0.004, 0.003, -0.004])
    result = track_object(depth, INTRINSICS, X_WC, model, predicted,
                          table_plane_C=plane)
    assert result.valid, result.status
    assert transform_error(result.X_WO, X_WB)[0] < 0.0015


def test_says_when_it_lost_the_object(scene):
    model, depth, finger = scene
    far = X_WO @ RigidTransform([0.2, 0.0, 0.0])
    lost = track_object(depth, INTRINSICS, X_WC, model, far, exclude=finger)
    assert not lost.valid and lost.status.startswith("lost:")
    assert lost.X_WO is None
    empty = track_object(np.zeros_like(depth), INTRINSICS, X_WC, model, X_WO)
    assert not empty.valid and "depth points" in empty.status
    with pytest.raises(ValueError, match="depth must be"):
        track_object(depth[:10], INTRINSICS, X_WC, model, X_WO)


def test_a_track_from_a_recognition_can_keep_the_recognition_s_turn():
    # The can's axis along O's z through its origin; ICP turned the
    # recognition 3 deg about it and moved it 2 mm and 1 deg across.
    u = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    X_rec = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.5, 0.0, 0.06])
    across = RigidTransform(RollPitchYaw(np.radians(1.0), 0.0, 0.0), [0.002, 0.0, 0.0])
    turned = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(3.0)), np.zeros(3))
    track_sigmas = np.array([0.01, 0.01, 0.005, 0.001, 0.001, 0.001])
    track = TrackResult(True, "tracked", X_WO=X_rec @ turned @ across,
                        covariance=np.diag(track_sigmas**2))
    recognition_sigmas = np.array([0.02, 0.02, 0.05, 0.003, 0.003, 0.003])
    kept = with_recognition_turn(track, X_rec, np.diag(recognition_sigmas**2), u)
    # The turn is the recognition's, to first order (the 2 mm shift was
    # made in the turned frame: 0.1 mm); what else ICP moved is kept.
    translation, rotation = transform_error(kept.X_WO, X_rec @ across)
    assert translation < 2e-4 and np.degrees(rotation) < 0.1
    # Its variance is the recognition's; the other sigmas the track's.
    np.testing.assert_allclose(np.sqrt(np.diag(kept.covariance)),
                               np.r_[track_sigmas[:2], 0.05, track_sigmas[3:]],
                               rtol=1e-9)
    # A lost track stays lost; a recognition without a variance is refused.
    lost = TrackResult(False, "lost: 3 points paired")
    assert with_recognition_turn(lost, X_rec, np.eye(6), u) is lost
    with pytest.raises(ValueError, match="covariance_recognition"):
        with_recognition_turn(track, X_rec, np.diag(np.full(6, np.inf)), u)
