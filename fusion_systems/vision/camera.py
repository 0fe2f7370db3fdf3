"""The simulated RGB-D camera: a Kinect-v1-like ``CameraConfig`` and its pose.

The camera stands beside the arm's base (the arm is welded at the origin of
W, the robot base frame) and looks down at the table at about 45 degrees
from about 0.6 m, so that the objects around ``(0.5, 0, 0)`` show their
textured sides and the checkerboard lying near ``(0.45, -0.28, 0)`` is in
view.  ``default_X_WC()`` gives that pose: the camera centre at
``(0.10, -0.20, 0.52)`` in W (0.63 m from the objects, 45 deg down), its
optical axis (+z of C; +y of C points down in the image) through
``DEFAULT_CAMERA_TARGET_W = (0.49, -0.11, 0.03)``.

Colour and depth share one optical frame (``X_BC = X_BD = I``), i.e. the
depth image is registered to the colour image as a Kinect's registered mode
gives it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraConfig, CameraInfo

# Kinect v1: 640 x 480 at 30 Hz, about 57 deg x 43 deg field of view.
KINECT_WIDTH = 640
KINECT_HEIGHT = 480
KINECT_HORIZONTAL_FOV_DEG = 57.0
KINECT_FPS = 30.0

# Where the camera stands and what it looks at (W = robot base frame).
DEFAULT_CAMERA_POSITION_W = np.array([0.10, -0.20, 0.52])
DEFAULT_CAMERA_TARGET_W = np.array([0.49, -0.11, 0.03])


@dataclasses.dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the colour (and registered depth) image.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix (OpenCV convention)."""
        return np.array([[self.fx, 0.0, self.cx],
                         [0.0, self.fy, self.cy],
                         [0.0, 0.0, 1.0]])

    @property
    def camera_info(self) -> CameraInfo:
        """The same intrinsics as a pydrake ``CameraInfo``."""
        return CameraInfo(width=self.width, height=self.height,
                          focal_x=self.fx, focal_y=self.fy,
                          center_x=self.cx, center_y=self.cy)

    @classmethod
    def from_camera_info(cls, info: CameraInfo) -> "CameraIntrinsics":
        return cls(width=info.width(), height=info.height(),
                   fx=info.focal_x(), fy=info.focal_y(),
                   cx=info.center_x(), cy=info.center_y())

    @classmethod
    def from_config(cls, config: CameraConfig) -> "CameraIntrinsics":
        color, _ = config.MakeCameras()
        return cls.from_camera_info(color.core().intrinsics())


def look_at(p_WC: np.ndarray, p_WT: np.ndarray) -> RigidTransform:
    """The camera pose X_WC with its optical axis (+z) from p_WC towards
    p_WT and its image "down" (+y) pointing as close to -z of W as possible.

    Raises:
        ValueError: if the points coincide or the view is straight down.
    """
    p_WC = np.asarray(p_WC, float)
    z = np.asarray(p_WT, float) - p_WC
    norm = np.linalg.norm(z)
    if norm < 1e-9:
        raise ValueError("look_at: p_WC and p_WT must differ")
    z /= norm
    x = np.cross([0.0, 0.0, -1.0], z)
    if np.linalg.norm(x) < 1e-6:
        raise ValueError("look_at: a vertical optical axis has no image 'down'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_WC)


def default_X_WC() -> RigidTransform:
    """The true pose of the camera's optical frame C in W (see module doc)."""
    return look_at(DEFAULT_CAMERA_POSITION_W, DEFAULT_CAMERA_TARGET_W)


def kinect_camera_config(*, name: str = "kinect",
                         X_WC: RigidTransform | None = None,
                         width: int = KINECT_WIDTH,
                         height: int = KINECT_HEIGHT,
                         horizontal_fov_deg: float = KINECT_HORIZONTAL_FOV_DEG,
                         fps: float = KINECT_FPS,
                         renderer_name: str = "vtk") -> CameraConfig:
    """A Kinect-v1-like ``CameraConfig``, mounted in W at ``X_WC``.

    Square pixels: fx = fy from the horizontal field of view (57 deg gives a
    vertical one of about 44 deg).  The depth range is 0.2-5 m (the default
    ``z_near`` of 0.1 m would be fine too; the camera is about 0.6 m away),
    clipping from 0.05 m.  Colour, depth and label images are all on.

    Args:
        name: the camera's name (``ApplyCameraConfig`` names the sensor
            ``rgbd_sensor_{name}``).
        X_WC: the camera pose in W; ``default_X_WC()`` if None.
        width, height: image size in pixels.
        horizontal_fov_deg: horizontal field of view.
        fps: publishing rate.
        renderer_name: the SceneGraph renderer to use.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"width and height must be positive, got {width}x{height}")
    if not 1.0 < horizontal_fov_deg < 179.0:
        raise ValueError(
            f"horizontal_fov_deg must be in (1, 179), got {horizontal_fov_deg}")
    focal = 0.5 * width / math.tan(math.radians(horizontal_fov_deg) / 2)
    X_WC = default_X_WC() if X_WC is None else X_WC
    X_PB = Transform(X_WC)
    X_PB.base_frame = "world"
    return CameraConfig(
        width=width, height=height,
        focal=CameraConfig.FocalLength(x=focal, y=focal),
        clipping_near=0.05, clipping_far=10.0, z_near=0.2, z_far=5.0,
        X_PB=X_PB, renderer_name=renderer_name, renderer_class="RenderEngineVtk",
        name=name, fps=fps, rgb=True, depth=True, label=True)


def camera_X_WC(config: CameraConfig) -> RigidTransform:
    """The colour camera's pose in W from a config whose ``X_PB`` is
    expressed in the world frame."""
    if config.X_PB.base_frame not in (None, "", "world"):
        raise ValueError(
            "config.X_PB must be in the world frame, got base_frame "
            f"{config.X_PB.base_frame!r}")
    return (config.X_PB.GetDeterministicValue()
            @ config.X_BC.GetDeterministicValue())


def backproject(depth: np.ndarray, intrinsics: CameraIntrinsics,
                pixels_uv: np.ndarray) -> np.ndarray:
    """Lifts pixels to 3D points in the camera frame C with their depth.

    Args:
        depth: (H, W) float depth in metres (z along the optical axis).
        intrinsics: the camera.
        pixels_uv: (K, 2) pixel coordinates (u, v), rounded to the nearest
            pixel to read the depth.

    Returns:
        (K, 3) points p_CP; rows whose depth is missing (0, inf or nan) are nan.
    """
    uv = np.asarray(pixels_uv, float).reshape(-1, 2)
    h, w = depth.shape[:2]
    cols = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
    z = np.asarray(depth, float).reshape(h, w)[rows, cols]
    z = np.where(np.isfinite(z) & (z > 0), z, np.nan)
    x = (uv[:, 0] - intrinsics.cx) / intrinsics.fx * z
    y = (uv[:, 1] - intrinsics.cy) / intrinsics.fy * z
    return np.column_stack([x, y, z])


def window_points(depth: np.ndarray, intrinsics: CameraIntrinsics,
                  window: tuple[slice, slice], keep: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels of ``window`` (rows, cols) with valid depth (and ``keep``,
    an (H, W) bool, true) as points in C: ``(p_C, v, u)``, (N, 3) and their
    rows and columns within the window."""
    rows, cols = window
    z = np.asarray(depth, float)[rows, cols]
    valid = np.isfinite(z) & (z > 0)
    if keep is not None:
        valid &= np.asarray(keep, bool)[rows, cols]
    v, u = np.nonzero(valid)
    z = z[v, u]
    p_C = np.column_stack([(u + cols.start - intrinsics.cx) / intrinsics.fx * z,
                           (v + rows.start - intrinsics.cy) / intrinsics.fy * z,
                           z])
    return p_C, v, u


def depth_to_points(depth: np.ndarray, intrinsics: CameraIntrinsics,
                    mask: np.ndarray | None = None) -> np.ndarray:
    """All pixels with valid depth (inside ``mask``) as points in C, (N, 3)."""
    depth = np.asarray(depth, float).reshape(intrinsics.height, intrinsics.width)
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= np.asarray(mask) != 0
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols]
    return np.column_stack([(cols - intrinsics.cx) / intrinsics.fx * z,
                            (rows - intrinsics.cy) / intrinsics.fy * z, z])
