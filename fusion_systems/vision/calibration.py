"""Camera-to-robot calibration from the checkerboard lying on the table.

The board's pose in W (the robot base frame), ``X_WBoard``, is known (it is
part of the scene, ``fusion_systems.objects.CHECKERBOARD``).  From one RGB-D
frame:

1. ``cv2.findChessboardCorners`` finds the inner corners and
   ``cv2.cornerSubPix`` refines them;
2. ``cv2.solvePnP`` gives the board's pose in the camera, ``X_CBoard``; the
   two corner orderings OpenCV may report (the pattern turned by 180 deg)
   are told apart by the board's black corner square;
3. with depth, ``scipy.optimize.least_squares`` refines ``X_CBoard`` on the
   corners' reprojection error together with the distance of the board's
   depth points to its plane, each weighted by its noise (0.3 px, and the
   depth noise sigma(z)), which fixes the distance along the optical axis
   that PnP from a small board determines worst;
4. ``X_WC = X_WBoard X_CBoard^-1``.

``inject_calibration_error`` perturbs a calibration by a given translation
and rotation, the paper's "error in the range of centimetres".
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.optimize import least_squares

from fusion_systems.metrics import transform_error
from fusion_systems.objects import CHECKERBOARD, Checkerboard
from fusion_systems.vision.camera import CameraIntrinsics, depth_to_points
from fusion_systems.vision.depth_noise import axial_sigma

CORNER_SIGMA_PX = 0.3


class CalibrationError(RuntimeError):
    """The checkerboard could not be found or the solve failed."""


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """The camera pose found from the checkerboard.

    Attributes:
        X_WC: the camera's pose in W (depth-refined when depth was given).
        X_WC_pnp: the pose from PnP alone.
        corners_px: (N, 2) the sub-pixel corners, in ``corners_Board`` order.
        reprojection_rms_px: RMS corner reprojection error of ``X_WC``.
        plane_rms_m: RMS distance of the board's depth points to the board
            plane under ``X_WC`` (nan without depth).
        n_depth_points: how many depth points the refinement used.
        translation_error_m, rotation_error_rad: error of ``X_WC`` against
            the true pose, when it was given (else nan); likewise
            ``pnp_translation_error_m`` and ``pnp_rotation_error_rad``.
    """

    X_WC: RigidTransform
    X_WC_pnp: RigidTransform
    corners_px: np.ndarray
    reprojection_rms_px: float
    plane_rms_m: float
    n_depth_points: int
    translation_error_m: float = float("nan")
    rotation_error_rad: float = float("nan")
    pnp_translation_error_m: float = float("nan")
    pnp_rotation_error_rad: float = float("nan")


def _to_transform(rvec: np.ndarray, tvec: np.ndarray) -> RigidTransform:
    R, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return RigidTransform(RotationMatrix(R), np.asarray(tvec, float).ravel())


def _black_corner_first(gray: np.ndarray, X_CBoard: RigidTransform,
                        K: np.ndarray, board: Checkerboard) -> bool:
    """Whether the square at the board's (-x, +y) corner looks darker than
    the one at (+x, -y); in the board that square is black and, with an odd
    number of squares along x, the opposite one is white."""
    cols, rows = board.pattern_size
    s = board.square_size
    p_Board = np.array([[-cols / 2 * s, rows / 2 * s, 0.0],
                        [cols / 2 * s, -rows / 2 * s, 0.0]])
    p_C = X_CBoard.multiply(p_Board.T).T
    uv = (K @ p_C.T).T
    uv = np.rint(uv[:, :2] / uv[:, 2:]).astype(int)
    h, w = gray.shape
    if np.any(uv < 0) or np.any(uv[:, 0] >= w) or np.any(uv[:, 1] >= h):
        return True
    first, last = (float(gray[v, u]) for u, v in uv)
    return first <= last


def find_checkerboard(rgb: np.ndarray, intrinsics: CameraIntrinsics,
                      board: Checkerboard = CHECKERBOARD
                      ) -> tuple[np.ndarray, RigidTransform]:
    """The board's inner corners in ``rgb`` (sub-pixel, (N, 2), in
    ``board.corners_Board()`` order) and its pose in the camera from them
    (PnP), steps 1-2 of the module doc.

    Raises:
        CalibrationError: if the board is not found or PnP fails.
    """
    gray = cv2.cvtColor(np.ascontiguousarray(rgb[:, :, :3]), cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCorners(
        gray, board.pattern_size,
        flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        raise CalibrationError(
            f"checkerboard with {board.pattern_size} inner corners not found")
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
    corners = corners.reshape(-1, 2).astype(np.float64)
    K = intrinsics.K
    p_Board = board.corners_Board()
    for candidate in (corners, corners[::-1]):
        ok, rvec, tvec = cv2.solvePnP(p_Board, candidate, K, None,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            continue
        X = _to_transform(rvec, tvec)
        if _black_corner_first(gray, X, K, board):
            return candidate, X
    raise CalibrationError("solvePnP failed on the checkerboard corners")


def calibrate_camera(rgb: np.ndarray, depth: np.ndarray | None,
                     intrinsics: CameraIntrinsics, *,
                     board: Checkerboard = CHECKERBOARD,
                     X_WBoard: RigidTransform | None = None,
                     X_WC_true: RigidTransform | None = None) -> CalibrationResult:
    """Finds the camera's pose in W from the checkerboard in one RGB-D frame.

    Args:
        rgb: (H, W, 3|4) uint8 colour image.
        depth: (H, W) depth in metres registered to ``rgb`` (0/inf/nan for
            none), or None to use PnP alone.
        intrinsics: the camera (no lens distortion).
        board: the checkerboard's geometry.
        X_WBoard: its pose in W; ``board.X_WBoard`` if None.
        X_WC_true: the true camera pose, to report the errors.

    Raises:
        ValueError: on malformed images.
        CalibrationError: if the board is not found.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3|4) uint8, got {rgb.dtype} {rgb.shape}")
    if rgb.shape[:2] != (intrinsics.height, intrinsics.width):
        raise ValueError(f"rgb is {rgb.shape[:2]}, intrinsics say "
                         f"{(intrinsics.height, intrinsics.width)}")
    X_WBoard = board.X_WBoard if X_WBoard is None else X_WBoard
    corners, X_CBoard = find_checkerboard(rgb, intrinsics, board)
    X_CBoard_pnp = X_CBoard

    n_depth = 0
    plane_rms = float("nan")
    if depth is not None:
        X_CBoard, n_depth, plane_rms = _refine_with_depth(
            X_CBoard, corners, np.asarray(depth, float), intrinsics, board)
    X_WC = X_WBoard @ X_CBoard.inverse()
    X_WC_pnp = X_WBoard @ X_CBoard_pnp.inverse()
    p_C = X_CBoard.multiply(board.corners_Board().T).T
    uv = (intrinsics.K @ p_C.T).T
    reproj = np.sqrt(np.mean(np.sum((uv[:, :2] / uv[:, 2:] - corners) ** 2, 1)))
    errors = {}
    if X_WC_true is not None:
        errors = dict(zip(("translation_error_m", "rotation_error_rad"),
                          transform_error(X_WC, X_WC_true)))
        errors.update(zip(("pnp_translation_error_m", "pnp_rotation_error_rad"),
                          transform_error(X_WC_pnp, X_WC_true)))
    return CalibrationResult(X_WC=X_WC, X_WC_pnp=X_WC_pnp, corners_px=corners,
                             reprojection_rms_px=float(reproj),
                             plane_rms_m=plane_rms, n_depth_points=n_depth,
                             **errors)


def _refine_with_depth(X_CBoard: RigidTransform, corners: np.ndarray,
                       depth: np.ndarray, intrinsics: CameraIntrinsics,
                       board: Checkerboard):
    """Joint least squares on the corner reprojection and the board plane."""
    cols, rows = board.pattern_size
    s = board.square_size
    # Depth points inside the corner grid (well inside the board's edges).
    outline_Board = np.array([[-(cols - 1) / 2, -(rows - 1) / 2, 0],
                              [(cols - 1) / 2, -(rows - 1) / 2, 0],
                              [(cols - 1) / 2, (rows - 1) / 2, 0],
                              [-(cols - 1) / 2, (rows - 1) / 2, 0]]) * s
    p_C = X_CBoard.multiply(outline_Board.T).T
    uv = (intrinsics.K @ p_C.T).T
    polygon = np.rint(uv[:, :2] / uv[:, 2:]).astype(np.int32)
    mask = np.zeros((intrinsics.height, intrinsics.width), np.uint8)
    cv2.fillConvexPoly(mask, polygon, 1)
    points_C = depth_to_points(depth, intrinsics, mask)
    if len(points_C) < 50:
        return X_CBoard, 0, float("nan")
    sigma_z = np.maximum(axial_sigma(points_C[:, 2]), 1e-4)
    p_Board = board.corners_Board()
    K = intrinsics.K

    def residuals(x):
        X = _to_transform(x[:3], x[3:])
        q = X.multiply(p_Board.T).T
        uvq = (K @ q.T).T
        reproj = (uvq[:, :2] / uvq[:, 2:] - corners).ravel() / CORNER_SIGMA_PX
        # Board-frame z of the depth points: their distance to the plane.
        z_Board = X.inverse().multiply(points_C.T).T[:, 2]
        return np.concatenate([reproj, z_Board / sigma_z])

    rvec, _ = cv2.Rodrigues(X_CBoard.rotation().matrix())
    x0 = np.concatenate([rvec.ravel(), X_CBoard.translation()])
    solution = least_squares(residuals, x0, loss="huber", f_scale=3.0)
    X = _to_transform(solution.x[:3], solution.x[3:])
    z_Board = X.inverse().multiply(points_C.T).T[:, 2]
    return X, len(points_C), float(np.sqrt(np.mean(z_Board ** 2)))


def inject_calibration_error(X_WC: RigidTransform, translation_m: float,
                             rotation_rad: float, seed: int | None = 0
                             ) -> RigidTransform:
    """Perturbs a camera pose by exactly ``translation_m`` (a random
    direction) and ``rotation_rad`` (about a random axis through the camera
    centre), seeded.

    Returns:
        The perturbed X_WC: its centre ``translation_m`` from the given one
        and its orientation ``rotation_rad`` away.
    """
    if not (translation_m >= 0 and rotation_rad >= 0):
        raise ValueError("translation_m and rotation_rad must be >= 0, got "
                         f"{translation_m}, {rotation_rad}")
    rng = np.random.default_rng(seed)
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    R_delta, _ = cv2.Rodrigues(axis * rotation_rad)
    return RigidTransform(RotationMatrix(R_delta) @ X_WC.rotation(),
                          X_WC.translation() + translation_m * direction)
