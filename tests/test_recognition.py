import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from conftest import needs_shared_data
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.camera import default_X_WC
from fusion_systems.vision.recognition import (STATUS_GEOMETRY, RecognitionOptions,
                                               recognise)
from fusion_systems.vision.reference_model import build_reference_model
from fusion_systems.vision.scene import Occluder, render_scene
from fusion_systems.vision.simulated_acquisition import (
    DEFAULT_X_WB_ACQUISITION, acquire_object, acquisition_camera_poses)

X_WO_CAN = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.51, 0.02, 0.0])


@pytest.fixture(scope="module")
def can_model():
    return build_reference_model("can")


@pytest.fixture(scope="module")
def can_view():
    return render_scene([("can", X_WO_CAN)])


def test_reference_model_keypoints_lie_on_the_can(can_model):
    assert len(can_model.descriptors) == len(can_model.keypoints_O) > 100
    radius = np.linalg.norm(can_model.keypoints_O[:, :2], axis=1)
    on_side = can_model.keypoints_O[:, 2] < 0.11
    np.testing.assert_allclose(radius[on_side], 0.033, atol=0.004)
    h, w = can_model.colour_view.shape[:2]
    assert np.all((can_model.keypoints_px >= 0)
                  & (can_model.keypoints_px < [w, h]))


def test_can_is_recognised_and_posed(can_model, can_view):
    view = can_view
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=0)
    result = recognise(view.rgb, depth, view.intrinsics, [can_model], X_WC=view.X_WC)
    assert result.success, result.status
    assert result.model_name == "can"
    assert result.confidence >= 8
    assert np.linalg.norm(result.translation_W - X_WO_CAN.translation()) < 0.005
    # The can's axis (its symmetry axis) and, from the texture, its yaw.
    z_est, z_true = result.X_WO.rotation().col(2), X_WO_CAN.rotation().col(2)
    assert np.degrees(np.arccos(min(1.0, z_est @ z_true))) < 2.0
    R_err = X_WO_CAN.rotation().inverse() @ result.X_WO.rotation()
    assert np.degrees(R_err.ToAngleAxis().angle()) < 5.0
    np.testing.assert_allclose(np.linalg.norm(result.quaternion_wxyz), 1.0)
    assert result.lsq_rms_m <= result.ransac_rms_m + 1e-4
    assert result.depth_fitness > 0.8
    assert set(result.times_s) >= {"roi", "sift", "matching", "ransac",
                                   "least_squares"}


def test_calibration_error_moves_the_pose_with_the_camera(can_model, can_view):
    view = can_view
    X_WC_wrong = RigidTransform(view.X_WC.rotation(),
                                view.X_WC.translation() + [0.0, 0.02, 0.0])
    result = recognise(view.rgb, view.depth, view.intrinsics, [can_model],
                       X_WC=X_WC_wrong)
    assert result.success
    shift = result.translation_W - X_WO_CAN.translation()
    np.testing.assert_allclose(shift, [0.0, 0.02, 0.0], atol=0.004)


@needs_shared_data
def test_the_right_model_is_chosen(can_model, can_view):
    box = build_reference_model("003_cracker_box", n_views=4)
    result = recognise(can_view.rgb, can_view.depth, can_view.intrinsics,
                       [box, can_model], X_WC=can_view.X_WC)
    assert result.model_name == "can"
    assert result.matches["can"] > result.matches["003_cracker_box"]


def test_featureless_images_fail_with_a_status(can_model, can_view):
    view = can_view
    blank = np.zeros_like(view.rgb)
    result = recognise(blank, view.depth, view.intrinsics, [can_model], X_WC=view.X_WC)
    assert not result.success
    assert result.status in ("no features", "too few matches")
    assert result.X_WO is None and np.all(np.isnan(result.translation_W))
    no_depth = recognise(view.rgb, np.zeros_like(view.depth), view.intrinsics,
                         [can_model], X_WC=view.X_WC)
    assert no_depth.status == "no depth"
    with pytest.raises(ValueError, match="models"):
        recognise(view.rgb, view.depth, view.intrinsics, [], X_WC=view.X_WC)


def _few_features(view) -> np.ndarray:
    """The view with the can's texture painted over except one band, a
    fifth of its height: about six matches, four of them RANSAC inliers."""
    mask = view.mask_of("can")
    rows = np.nonzero(mask)[0]
    top = rows.min() + int(0.4 * np.ptp(rows))
    hide = mask.copy()
    hide[top:top + int(0.2 * np.ptp(rows))] = False
    rgb = view.rgb.copy()
    rgb[hide] = 128
    return rgb


def test_few_features_are_rescued_by_geometry(can_model, can_view):
    view = can_view
    rgb = _few_features(view)
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=0)
    plain = recognise(rgb, depth, view.intrinsics, [can_model], X_WC=view.X_WC,
                      options=RecognitionOptions(rescue=False))
    assert plain.status == "too few inliers"
    result = recognise(rgb, depth, view.intrinsics, [can_model], X_WC=view.X_WC)
    assert result.success and result.status == STATUS_GEOMETRY
    assert result.model_name == "can"
    assert 3 <= result.confidence < RecognitionOptions().min_inliers
    assert np.linalg.norm(result.translation_W - X_WO_CAN.translation()) < 0.003
    R_err = X_WO_CAN.rotation().inverse() @ result.X_WO.rotation()
    assert np.degrees(R_err.ToAngleAxis().angle()) < 3.0
    assert result.depth_fitness >= RecognitionOptions().rescue_min_depth_fitness


def test_rescue_does_not_take_a_similar_shape_for_the_model(can_model, can_view):
    # A depth check no pose passes sends every feature pose to the rescue:
    # the can's own depth is rescued, the depth of a square box as wide as
    # the can (which the depth check's 8 mm tolerance can pass) is not.
    options = RecognitionOptions(min_depth_fitness=1.0)
    view = can_view
    own = recognise(view.rgb, view.depth, view.intrinsics, [can_model],
                    X_WC=view.X_WC, options=options)
    assert own.status == STATUS_GEOMETRY
    for yaw in (0.0, 0.8):
        box = Occluder("box", (0.066, 0.066, 0.115), RigidTransform(
            RollPitchYaw(0.0, 0.0, yaw), X_WO_CAN.translation() + [0.0, 0.0, 0.0575]))
        depth = render_scene([], extra=[box]).depth
        result = recognise(view.rgb, depth, view.intrinsics, [can_model],
                           X_WC=view.X_WC, options=options)
        assert "rescue" in result.times_s
        assert not result.success and result.X_WO is None


def _turn_error_deg(X_WO_true: RigidTransform, result) -> np.ndarray:
    """The rotation error's rotation vector (deg) in the true O; its z is
    the upright can's turn about its axis."""
    aa = (X_WO_true.rotation().inverse() @ result.X_WO.rotation()).ToAngleAxis()
    return np.degrees(aa.angle() * aa.axis())


def test_icp_can_leave_the_turn_to_the_features():
    # A one-view model of the can, and a post in front of the can's left
    # edge: ICP of the model on the depth left visible turns the can
    # about its axis, which depth on a can cannot see.
    X_WC = acquisition_camera_poses(default_X_WC(),
                                    DEFAULT_X_WB_ACQUISITION.translation(), 1)
    model, _ = acquire_object("can", X_WC_believed=X_WC)
    X_WO = RigidTransform([0.5, 0.0, 0.0]) @ RigidTransform(
        np.array(model.metadata["X_BO"]))
    post = Occluder("box", (0.02, 0.02, 0.2), RigidTransform([0.45, -0.02, 0.1]))
    view = render_scene([("can", RigidTransform([0.5, 0.0, 0.0]))], extra=[post])
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=0)
    results = [recognise(view.rgb, depth, view.intrinsics, [model],
                         X_WC=view.X_WC, options=options)
               for options in (RecognitionOptions(), RecognitionOptions(icp=False),
                               RecognitionOptions(icp_keeps_feature_turn=True))]
    assert all(r.status == "ok" for r in results), [r.status for r in results]
    plain, features, kept = results
    assert plain.icp_used and kept.icp_used
    e_plain, e_features, e_kept = (_turn_error_deg(X_WO, r) for r in results)
    # ICP turned the can (by 2.8 deg here) ...
    assert abs(e_plain[2] - e_features[2]) > 1.0, (e_plain, e_features)
    # ... with the switch the turn is the features' least squares', and the
    # rest of ICP's correction (the tilt, the position) is kept.
    assert abs(e_kept[2] - e_features[2]) < 0.05, (e_kept, e_features)
    np.testing.assert_allclose(e_kept[:2], e_plain[:2], atol=0.02)
    np.testing.assert_allclose(kept.translation_W, plain.translation_W, atol=5e-4)
