"""Acquisition through the believed camera pose, the scoring's X_BO, and K
views against one."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from conftest import needs_shared_data
from fusion_systems.objects import object_surface_points
from fusion_systems.vision.acquisition import chamfer_distance_mm
from fusion_systems.vision.calibration import inject_calibration_error
from fusion_systems.vision.camera import default_X_WC
from fusion_systems.vision.config import AcquisitionConfig
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.recognition import recognise
from fusion_systems.vision.scene import render_scene
from fusion_systems.vision.simulated_acquisition import (
    CARRIED_VIEW_ERROR as VIEW_ERROR, DEFAULT_X_WB_ACQUISITION, acquire_object,
    acquire_resting_poses, acquisition_camera_poses, carried_camera_beliefs)

# The Sweep scenario's largest calibration errors: 4.5 cm and 1.5 deg.
LARGE_ERROR = (0.045, np.radians(1.5))


def believed(views, error=(0.0, 0.0)):
    true = acquisition_camera_poses(default_X_WC(),
                                    DEFAULT_X_WB_ACQUISITION.translation(), views)
    return [inject_calibration_error(X, *error, seed=k) for k, X in enumerate(true)]


def chamfer_to_truth(name, model):
    X_BO = RigidTransform(np.array(model.metadata["X_BO"]))
    truth_B = object_surface_points(name, 20000)[0]
    return chamfer_distance_mm(X_BO.multiply(model.points_O.T).T, truth_B)


def test_camera_poses_circle_the_object():
    poses = acquisition_camera_poses(default_X_WC(), [0.5, 0.0, 0.0], 4)
    centre = np.array([0.5, 0.0])
    radii = [np.linalg.norm(X.translation()[:2] - centre) for X in poses]
    np.testing.assert_allclose(radii, radii[0])
    np.testing.assert_allclose([X.translation()[2] for X in poses],
                               poses[0].translation()[2])
    with pytest.raises(ValueError, match="views"):
        acquisition_camera_poses(default_X_WC(), [0.5, 0.0, 0.0], 0)


def test_miscalibrated_can_model_is_accurate_in_its_own_frame():
    # 3 cm and 2 deg of calibration error move X_WO_believed, not the model:
    # the scoring's X_BO (from the true camera pose) puts it on the can.
    error = (0.03, np.radians(2.0))
    model, report = acquire_object("can", X_WC_believed=believed(1, error))
    # Half a 2.5 mm voxel plus about 1 mm of Kinect noise at 0.6 m: 3 mm
    # (measured about 1.4 mm).
    assert chamfer_to_truth("can", model) < 3.0
    X_BO = RigidTransform(np.array(model.metadata["X_BO"]))
    assert np.linalg.norm(X_BO.translation()) < 0.004
    assert X_BO.rotation().col(2) @ [0, 0, 1] > np.cos(np.radians(2.0))
    # The believed frame is off by about the calibration error.
    offset = np.linalg.norm(report.X_WO_believed.translation()
                            - DEFAULT_X_WB_ACQUISITION.translation())
    assert offset > 0.01
    assert model.metadata["views"] == 1 and model.metadata["source"] == "acquired"


def test_acquired_model_recognises_the_can_elsewhere():
    model, _ = acquire_object("can", X_WC_believed=believed(1))
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.2), [0.52, 0.03, 0.0])
    view = render_scene([("can", X_WB)])
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=1)
    result = recognise(view.rgb, depth, view.intrinsics, [model], X_WC=view.X_WC)
    assert result.success, result.status
    # Compare in the body frame: X_WB_est = X_WO X_BO^-1.
    X_BO = RigidTransform(np.array(model.metadata["X_BO"]))
    X_WB_est = result.X_WO @ X_BO.inverse()
    assert np.linalg.norm(X_WB_est.translation() - X_WB.translation()) < 0.005


def test_acquisition_is_deterministic():
    a, _ = acquire_object("can", views=2, X_WC_believed=believed(2, VIEW_ERROR))
    b, _ = acquire_object("can", views=2, X_WC_believed=believed(2, VIEW_ERROR))
    np.testing.assert_array_equal(a.points_O, b.points_O)
    np.testing.assert_array_equal(a.keypoints_O, b.keypoints_O)


def test_bad_believed_poses_are_value_errors():
    with pytest.raises(ValueError, match="X_WC_believed"):
        acquire_object("can", views=2, X_WC_believed=believed(1))


@needs_shared_data
def test_four_views_beat_one_on_the_cracker_box():
    one, _ = acquire_object("003_cracker_box",
                            X_WC_believed=believed(1, VIEW_ERROR))
    four, report = acquire_object("003_cracker_box", views=4,
                                  X_WC_believed=believed(4, VIEW_ERROR))
    assert all(v.registration_accepted for v in report.views[1:])
    # Measured 2.5 mm and 1.7 mm: the other views carve the hidden back.
    assert chamfer_to_truth("003_cracker_box", four) < \
        chamfer_to_truth("003_cracker_box", one) - 0.4
    assert len(four.keypoints_O) > 2 * len(one.keypoints_O)


def test_a_view_too_far_off_to_register_is_left_out():
    """A second view whose believed pose is 6 cm off relative to the first
    (two cameras, each with centimetres of calibration error) cannot be
    registered; carving with it would cut the can down, so the model is the
    first view's alone."""
    one, _ = acquire_object("can", X_WC_believed=believed(1))
    poses = believed(2)
    poses[1] = inject_calibration_error(poses[1], 0.06, np.radians(3.0), seed=3)
    two, report = acquire_object("can", views=2, X_WC_believed=poses)
    assert not report.views[1].registration_accepted
    assert report.views[1].n_keypoints == 0 and report.views[1].n_voxels_carved == 0
    np.testing.assert_array_equal(two.points_O, one.points_O)
    height = two.points_O[:, 2].max() - two.points_O[:, 2].min()
    assert height == pytest.approx(0.115, abs=0.005)


def true_poses(views=4):
    return acquisition_camera_poses(default_X_WC(),
                                    DEFAULT_X_WB_ACQUISITION.translation(), views)


def test_a_carried_camera_shares_the_first_views_error():
    """The robot carries its camera round the object: each later view is the
    first view's belief moved as the camera truly moved, off by the arm's
    kinematic error alone (CARRIED_VIEW_ERROR), whatever the calibration's."""
    true = true_poses()
    first = inject_calibration_error(true[0], *LARGE_ERROR, seed=6)
    believed = carried_camera_beliefs(first, true, seed=6)
    assert believed[0] is first and len(believed) == 4
    for X_true, X_believed in zip(true[1:], believed[1:]):
        moved = first @ true[0].inverse() @ X_true
        assert np.linalg.norm(X_believed.translation() - moved.translation()) \
            == pytest.approx(VIEW_ERROR[0])
        assert (moved.rotation().inverse() @ X_believed.rotation()).ToAngleAxis(
            ).angle() == pytest.approx(VIEW_ERROR[1])
    model, report = acquire_object("can", views=4, X_WC_believed=believed)
    # The views beside the first are registered (the one opposite, which
    # barely overlaps them, may not be) and the model keeps the can's
    # 115 x 66 mm. ICP does not take the arm's 5 mm out: over six error
    # draws the four-view can is 1.3-3.3 mm (Chamfer) off the truth, the
    # one-view can 0.9 mm; measured 3.3 mm here.
    assert report.views[1].registration_accepted
    assert report.views[3].registration_accepted
    extent = model.points_O.max(axis=0) - model.points_O.min(axis=0)
    np.testing.assert_allclose(extent, [0.066, 0.066, 0.115], atol=0.006)
    assert chamfer_to_truth("can", model) < 4.0


def test_carried_camera_beliefs_refuse_bad_poses():
    with pytest.raises(ValueError, match="non-empty sequence"):
        carried_camera_beliefs(default_X_WC(), [])
    with pytest.raises(ValueError, match="X_WC_believed_first"):
        carried_camera_beliefs(np.eye(4), true_poses())


def test_views_that_would_carve_the_can_away_are_left_out():
    """4.5 cm and 1.5 deg of error in each view's own camera frame (a
    hand-eye error, not a calibration the views share) put the views 5-9 cm
    apart. ICP pairs their tables and keeps corrections that carve the can
    down to a fraction of itself; the views contradict the first, and the
    model is the first view's alone."""
    X_WC = true_poses()
    E = X_WC[0].inverse() @ inject_calibration_error(X_WC[0], *LARGE_ERROR, seed=6)
    hand_eye = [X @ E for X in X_WC]
    one, _ = acquire_object("can", X_WC_believed=hand_eye[:1])
    guarded, report = acquire_object("can", views=4, X_WC_believed=hand_eye)
    assert all(v.registration_contradiction > 0.5 and not v.registration_accepted
               for v in report.views[1:])
    np.testing.assert_array_equal(guarded.points_O, one.points_O)
    # Without the guard (every registration ICP keeps is carved with).
    carved, _ = acquire_object(
        "can", views=4, X_WC_believed=hand_eye,
        config=AcquisitionConfig(registration_max_contradiction=1.0))
    assert len(carved.points_O) < 0.25 * len(one.points_O)


def test_can_acquired_in_each_resting_pose():
    """One model per distinct resting pose, named for it, each as accurate
    in its own frame as the upright one (the scoring's X_BO follows the
    pose)."""
    acquired = acquire_resting_poses("can", views=2, X_WC_believed=believed(2))
    names = [model.name for model, _ in acquired]
    assert names[0] == "can@rest0" and len(set(names)) == len(names) >= 5
    for model, _ in acquired:
        assert model.metadata["object"] == "can"
        assert model.name == f"can@rest{model.metadata['resting_pose']}"
        assert chamfer_to_truth("can", model) < 2.5
    with pytest.raises(TypeError, match="X_WB"):
        acquire_resting_poses("can", X_WB=DEFAULT_X_WB_ACQUISITION,
                              X_WC_believed=believed(1))
