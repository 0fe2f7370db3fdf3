"""The arm's joint zeros calibrated against the camera: the fit alone on
synthetic corners, the model's correction, and the rendered session."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from fusion_systems import hand
from fusion_systems.contact_sensing.configs import (
    DYNAMIXEL_X_RESOLUTION, JOINT_ANGLE_NOISE_STD, JOINT_OFFSET_ERROR_STD,
    LINK_POSITION_ERROR_STD, MOUNT_ANGLE_ERROR_STD, MOUNT_POSITION_ERROR_STD,
    ArmCalibrationConfig, JointEncoderConfig, KinematicErrorConfig)
from fusion_systems.grasping.arm_calibration import (ArmCalibrationError,
                                                     BoardView,
                                                     calibrate_joint_zeros)
from fusion_systems.grasping.kinematics import HandArmKinematics, palm_axes_for
from fusion_systems.grasping.simulated_arm_calibration import (
    P_WP_REFERENCE, X_PBOARD_NOMINAL, CalibrateArm)
from fusion_systems.metrics import transform_error
from fusion_systems.objects import CHECKERBOARD
from fusion_systems.vision.camera import (CameraIntrinsics, camera_X_WC,
                                          kinect_camera_config, look_at)
from fusion_systems.vision.scene import render_scene

CAMERA = kinect_camera_config()
K = CameraIntrinsics.from_config(CAMERA).K
X_WC = camera_X_WC(CAMERA)
# The middle of the session's configurations.
Q_REFERENCE = HandArmKinematics().solve_palm(
    np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS]),
    p_WQ=P_WP_REFERENCE, axes=palm_axes_for(RotationMatrix())).q


def _model(seed, *, links=True):
    return HandArmKinematics(kinematic_error=KinematicErrorConfig(
        LINK_POSITION_ERROR_STD if links else 0.0, JOINT_OFFSET_ERROR_STD,
        seed=seed))


def _configurations(count, seed):
    rng = np.random.default_rng(seed)
    q = np.tile(Q_REFERENCE, (count, 1))
    q[:, :4] += rng.uniform(-0.3, 0.3, (count, 4))
    return q


def _views(real, X_PBoard, configurations, noise_px, seed):
    """The board's corners as the camera sees them on the real arm."""
    rng = np.random.default_rng(seed)
    views = []
    for q in configurations:
        p_W = (real.palm_pose(q) @ X_PBoard).multiply(CHECKERBOARD.corners_Board().T)
        uvw = K @ X_WC.inverse().multiply(p_W)
        corners = (uvw[:2] / uvw[2]).T + rng.normal(0, noise_px, (p_W.shape[1], 2))
        views.append(BoardView(q=q, corners_px=corners))
    return views


def _palm_error_mm(model, real, configurations):
    return 1e3 * np.median([transform_error(model.palm_pose(q), real.palm_pose(q))[0]
                            for q in configurations])


def _fit(views, model):
    return calibrate_joint_zeros(
        views, model, X_WC=X_WC, K=K, X_PBoard_nominal=X_PBOARD_NOMINAL,
        joint_zero_sigma=JOINT_OFFSET_ERROR_STD,
        mount_position_sigma=MOUNT_POSITION_ERROR_STD,
        mount_angle_sigma=MOUNT_ANGLE_ERROR_STD)


@pytest.mark.parametrize("seed", [1, 3])
def test_the_fit_finds_the_joint_zeros_the_corners_show(seed):
    # Joint-zero errors only (no link errors), the real mount off its design
    # by its tolerance, corners with 0.3 px of noise: after the correction
    # the model's palm is where the real one is, on configurations the fit
    # never saw.
    real, model = HandArmKinematics(), _model(seed, links=False)
    X_PBoard = X_PBOARD_NOMINAL @ RigidTransform(
        RotationMatrix.MakeXRotation(MOUNT_ANGLE_ERROR_STD), [2.5e-4, -2.5e-4, 0])
    views = _views(real, X_PBoard, _configurations(20, seed), 0.3, seed)
    held_out = _configurations(30, seed + 100)
    before = _palm_error_mm(model, real, held_out)
    result = _fit(views, model)
    model.correct_joint_zeros(result.joint_offsets)
    after = _palm_error_mm(model, real, held_out)
    # Measured: 3.71 -> 0.13 mm (seed 1), 2.86 -> 0.21 mm (seed 3).
    assert before > 2.0
    assert after < 0.3
    assert result.views == 20 and result.reprojection_rms_px < 0.6
    assert result.reprojection_rms_px < result.initial_reprojection_rms_px
    # The zeros the model was off by, except where the mount's angle about
    # the wrist's axis shares the wrist's (the prior splits the two).
    true = {j: -a for j, (_, a) in model.joint_errors.items() if j in hand.ARM_JOINTS}
    for joint in ("arm_yaw", "arm_shoulder"):
        assert result.joint_offsets[joint] == pytest.approx(
            true[joint], abs=math.radians(0.05))


def test_correcting_the_zeros_shifts_forward_and_inverse_kinematics():
    model, shifted = _model(2), _model(2)
    offsets = {"arm_shoulder": 0.01, "arm_wrist": -0.02}
    shifted.correct_joint_zeros(offsets)
    q = Q_REFERENCE.copy()
    q_plus = q.copy()
    q_plus[1] += 0.01
    q_plus[3] -= 0.02
    assert transform_error(shifted.palm_pose(q), model.palm_pose(q_plus))[0] < 1e-12
    # Contexts made afterwards and IK carry the correction too.
    assert shifted.CreateModelContext() is not None
    target = shifted.palm_pose(q).translation()
    solved = shifted.solve_palm(q, p_WQ=target)
    assert solved.success
    assert np.linalg.norm(shifted.palm_pose(solved.q).translation() - target) < 3e-4
    assert shifted.joint_zero_corrections == offsets
    with pytest.raises(ValueError, match="not a revolute joint"):
        shifted.correct_joint_zeros({"arm_elbo": 0.01})
    with pytest.raises(ValueError, match="finite"):
        shifted.correct_joint_zeros({"arm_elbow": float("nan")})


def test_the_fit_refuses_what_it_cannot_support():
    real, model = HandArmKinematics(), _model(1)
    views = _views(real, X_PBOARD_NOMINAL, _configurations(8, 0), 0.3, 0)
    with pytest.raises(ArmCalibrationError, match="at least 6"):
        _fit(views[:5], model)
    # Corners from another board pose than any mount near the design.
    wrong = _views(real, X_PBOARD_NOMINAL @ RigidTransform([0.05, 0.0, 0.0]),
                   _configurations(8, 0), 0.3, 0)
    with pytest.raises(ArmCalibrationError, match="prior standard deviations"):
        _fit(wrong, model)
    # Corners that no arm explains.
    scrambled = [BoardView(q=v.q, corners_px=v.corners_px[::-1]) for v in views]
    with pytest.raises(ArmCalibrationError, match="not trusted"):
        _fit(scrambled, model)
    with pytest.raises(ValueError, match=r"views\[0\].q"):
        _fit([BoardView(q=np.zeros(3), corners_px=views[0].corners_px)] + views, model)
    with pytest.raises(ValueError, match="joint_zero_sigma"):
        calibrate_joint_zeros(views, model, X_WC=X_WC, K=K,
                              X_PBoard_nominal=X_PBOARD_NOMINAL,
                              joint_zero_sigma=0.0, mount_position_sigma=1e-4,
                              mount_angle_sigma=1e-3)


ENCODERS = JointEncoderConfig(position_resolution=DYNAMIXEL_X_RESOLUTION,
                              position_noise_std=JOINT_ANGLE_NOISE_STD)


def test_the_rendered_session_brings_the_palm_within_a_millimetre():
    # The station's session: the board rendered on the real arm, found by
    # cv2 in the images, the encoders' noisy readings averaged; every
    # kinematic error source on (link errors stay: they are not fitted).
    model = _model(1)
    report = CalibrateArm(model, camera=CAMERA, X_WC=X_WC, encoders=ENCODERS,
                          config=ArmCalibrationConfig(seed=1))
    assert report.status.startswith("calibrated from")
    # Measured: 4.05 -> 0.77 mm, 0.43 -> 0.11 deg.
    assert report.palm_error_before_mm > 3.0
    assert report.palm_error_after_mm < 1.0
    assert report.palm_rotation_after_deg < 0.5 * report.palm_rotation_before_deg
    assert model.joint_zero_corrections == report.result.joint_offsets
    record = report.summary()
    assert set(record["joint_offsets_deg"]) == set(hand.ARM_JOINTS)


def test_the_hand_board_needs_the_hand():
    with pytest.raises(ValueError, match="hand_board needs hand_q"):
        render_scene([], hand_board=X_PBOARD_NOMINAL)


def test_a_session_that_sees_no_board_leaves_the_model_as_it_was():
    away = kinect_camera_config(X_WC=look_at(np.array([0.1, -0.2, 0.52]),
                                             np.array([-0.5, -1.0, 0.3])))
    model = _model(1)
    q = Q_REFERENCE
    before = model.palm_pose(q)
    report = CalibrateArm(model, camera=away, X_WC=camera_X_WC(away),
                          encoders=ENCODERS, config=ArmCalibrationConfig(seed=1, views=6))
    assert report.status.startswith("not calibrated: 0 board view(s)")
    assert report.result is None and report.summary()["joint_offsets_deg"] is None
    assert report.palm_error_after_mm == report.palm_error_before_mm
    assert transform_error(model.palm_pose(q), before)[0] == 0.0
    assert model.joint_zero_corrections == {}
