"""The arm's joint zeros calibrated against the camera (pure: numpy, scipy,
Drake math; no Systems).

The robot mounts the calibration checkerboard on its hand at a designed pose
``X_PBoard`` (palm frame P), moves the arm through a set of configurations
in the camera's view, and at each records its encoders' angles ``q_i`` and
the board's inner corners ``u_ik`` in the image (``vision.calibration
.find_checkerboard``).  Its kinematic model's joint zeros are then corrected
by the offsets ``d`` that, with a small correction ``xi`` of the mount, best
explain the corners through the camera's checkerboard calibration ``X_WC``:

    min_{d, xi}  sum_ik |pi(X_CW FK(q_i + d) X_PBoard Exp(xi) p_k) - u_ik|^2 / s_px^2
                 + |d|^2 / s_d^2 + |xi|^2_(mount tolerance)

(``scipy.optimize.least_squares``), a MAP fit whose priors are the joint
zeros' and the mount's own tolerances.  The prior is needed: a turn of the
wrist and a turn of the mount about the wrist's axis move the board alike,
so the wrist's zero is known only as well as the mount's angle; the palm,
a few centimetres from that axis, is then off by that angle's lever there
only.  Link-length errors are not fitted: they stay in the model.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from scipy.optimize import least_squares

from fusion_systems import hand
from fusion_systems.objects import CHECKERBOARD, Checkerboard
from fusion_systems.pose_fitting.prior import error_transform
from fusion_systems.vision.calibration import CORNER_SIGMA_PX

# An arm calibration whose corners are off by more than this RMS (px) after
# the fit is not trusted: a mis-detected board or a model the joint zeros
# cannot explain.
MAX_REPROJECTION_RMS_PX = 2.0
# Fewer board views than this do not determine four zeros and a mount.
MIN_VIEWS = 6
# A fitted zero or mount correction beyond this many of its prior standard
# deviations is not the arm the priors describe: not trusted.
MAX_PRIOR_DEVIATIONS = 5.0


class ArmCalibrationError(RuntimeError):
    """Too few views, or corners the fit cannot explain."""


@dataclasses.dataclass(frozen=True)
class BoardView:
    """One arm configuration of the calibration.

    Attributes:
        q: the encoders' joint angles (rad, ``hand.ALL_JOINTS`` order).
        corners_px: (N, 2) the board's inner corners in the image, in
            ``Checkerboard.corners_Board`` order.
    """

    q: np.ndarray
    corners_px: np.ndarray


@dataclasses.dataclass(frozen=True)
class ArmCalibrationResult:
    """A fit of the arm's joint zeros.

    Attributes:
        joint_offsets: rad by arm joint: the model's FK at q + offset
            explains the views (``HandArmKinematics.correct_joint_zeros``).
        joint_offset_sigmas: their posterior standard deviations (rad).
        X_PBoard: the fitted mount.
        reprojection_rms_px: RMS corner residual after the fit (and
            ``initial_reprojection_rms_px`` before it, uncorrected).
        views: how many board views the fit used.
    """

    joint_offsets: dict
    joint_offset_sigmas: dict
    X_PBoard: RigidTransform
    reprojection_rms_px: float
    initial_reprojection_rms_px: float
    views: int


def calibrate_joint_zeros(views, kinematics, *, X_WC: RigidTransform,
                          K: np.ndarray, X_PBoard_nominal: RigidTransform,
                          joint_zero_sigma: float, mount_position_sigma: float,
                          mount_angle_sigma: float,
                          board: Checkerboard = CHECKERBOARD,
                          corner_sigma_px: float = CORNER_SIGMA_PX
                          ) -> ArmCalibrationResult:
    """Fits the arm's joint zeros to ``views`` (module doc).

    Args:
        views: the ``BoardView`` s.
        kinematics: the robot's model (``HandArmKinematics``), evaluated as
            it stands (uncorrected).
        X_WC: the camera's pose in W as its checkerboard calibration gives it.
        K: the camera's 3 x 3 intrinsic matrix.
        X_PBoard_nominal: the board's mount as designed.
        joint_zero_sigma: the zeros' prior standard deviation (rad).
        mount_position_sigma, mount_angle_sigma: the mount's tolerance as
            standard deviations (m per axis; rad per axis).
        board: the board's geometry.
        corner_sigma_px: each corner coordinate's noise.

    Raises:
        ValueError: on a malformed view or a non-positive sigma.
        ArmCalibrationError: with fewer than ``MIN_VIEWS`` views, corners
            the fit leaves off by more than ``MAX_REPROJECTION_RMS_PX``, or a
            correction beyond ``MAX_PRIOR_DEVIATIONS`` of its prior.
    """
    views = list(views)
    n_joints = len(hand.ALL_JOINTS)
    p_Board = board.corners_Board()
    for i, view in enumerate(views):
        if np.shape(view.q) != (n_joints,) or not np.all(np.isfinite(view.q)):
            raise ValueError(f"views[{i}].q must be {n_joints} finite angles")
        if np.shape(view.corners_px) != (len(p_Board), 2):
            raise ValueError(f"views[{i}].corners_px must be ({len(p_Board)}, 2)")
    for name, value in (("joint_zero_sigma", joint_zero_sigma),
                        ("mount_position_sigma", mount_position_sigma),
                        ("mount_angle_sigma", mount_angle_sigma),
                        ("corner_sigma_px", corner_sigma_px)):
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value!r}")
    if len(views) < MIN_VIEWS:
        raise ArmCalibrationError(
            f"{len(views)} board view(s); the fit needs at least {MIN_VIEWS}")
    arm = len(hand.ARM_JOINTS)
    X_CW = X_WC.inverse().GetAsMatrix4()
    measured = np.concatenate([v.corners_px for v in views])
    prior_scale = np.concatenate([
        np.full(arm, joint_zero_sigma), np.full(3, mount_angle_sigma),
        np.full(3, mount_position_sigma)])

    def corners(x):
        X_PBoard = (X_PBoard_nominal @ error_transform(x[arm:])).GetAsMatrix4()
        p_h = np.vstack([p_Board.T, np.ones(len(p_Board))])
        uv = []
        for view in views:
            q = np.array(view.q, float)
            q[:arm] += x[:arm]
            p_C = (X_CW @ kinematics.palm_pose(q).GetAsMatrix4() @ X_PBoard @ p_h)[:3]
            uvw = K @ p_C
            uv.append((uvw[:2] / uvw[2]).T)
        return np.concatenate(uv)

    def residuals(x):
        return np.concatenate([((corners(x) - measured) / corner_sigma_px).ravel(),
                               x / prior_scale])

    x0 = np.zeros(arm + 6)
    rms0 = float(np.sqrt(np.mean(np.sum((corners(x0) - measured) ** 2, axis=1))))
    fit = least_squares(residuals, x0, method="lm", x_scale=prior_scale)
    rms = float(np.sqrt(np.mean(np.sum((corners(fit.x) - measured) ** 2, axis=1))))
    if not rms <= MAX_REPROJECTION_RMS_PX:
        raise ArmCalibrationError(
            f"the board's corners stay {rms:.2f} px RMS off after the fit "
            f"(more than {MAX_REPROJECTION_RMS_PX} px): not trusted")
    deviations = np.abs(fit.x) / prior_scale
    if deviations.max() > MAX_PRIOR_DEVIATIONS:
        names = list(hand.ARM_JOINTS) + ["the mount's angle"] * 3 + \
            ["the mount's position"] * 3
        worst = int(np.argmax(deviations))
        raise ArmCalibrationError(
            f"the fit moved {names[worst]} by {deviations[worst]:.1f} of its "
            f"prior standard deviations (more than {MAX_PRIOR_DEVIATIONS}): "
            "not trusted")
    covariance = np.linalg.pinv(fit.jac.T @ fit.jac)
    sigmas = np.sqrt(np.diag(covariance))[:arm]
    return ArmCalibrationResult(
        joint_offsets={j: float(d) for j, d in zip(hand.ARM_JOINTS, fit.x[:arm])},
        joint_offset_sigmas={j: float(s) for j, s in zip(hand.ARM_JOINTS, sigmas)},
        X_PBoard=X_PBoard_nominal @ error_transform(fit.x[arm:]),
        reprojection_rms_px=rms, initial_reprojection_rms_px=rms0,
        views=len(views))

