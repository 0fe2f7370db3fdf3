"""Frame-to-frame tracking of a known object in a depth image, between
recognitions.

:func:`track_object` registers the robot's (acquired) model on the depth
pixels around a predicted pose by point-to-plane ICP (numpy and a
single-worker ``cKDTree``, ``vision.geometry.icp_point_to_plane``: the same
image gives the same pose whatever the load), after removing the pixels the
robot knows are its own hand (``exclude``) and the table (its plane in the
camera frame, :func:`fit_table_plane`, found once: camera and table stay
put). It
needs no texture, so it follows the object while the fingers hide the
features recognition needs. It reports the registration's covariance
(``vision.uncertainty``: the depth noise along each point's normal, scaled
by the residuals) and says when it has lost the object: too few points,
residuals too large, a jump, or depth that sees through the pose.
"""


import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from fusion_systems.pose_fitting.prior import (blind_covariance, turn_coordinate,
                                              without_turn)
from fusion_systems.vision.camera import (CameraIntrinsics, depth_to_points,
                                         window_points)
from fusion_systems.vision.geometry import (fit_plane, icp_point_to_plane,
                                            voxel_downsample)
from fusion_systems.vision.recognition import depth_consistency
from fusion_systems.vision.uncertainty import (registration_covariance,
                                               surface_information)

__all__ = ["TrackResult", "TrackerConfig", "TrackingModel", "fit_table_plane",
           "prediction_window", "track_object", "with_recognition_turn"]


@dataclasses.dataclass
class TrackerConfig:
    """Settings of :func:`track_object` (m, rad)."""

    # Scene points farther than this from the model's bounding sphere at the
    # predicted pose are left out; ICP pairs within `icp_threshold`.
    margin: float = 0.02
    icp_threshold: float = 0.01
    # The scene is averaged into voxels this size before ICP.
    voxel: float = 0.003
    # Points within this height of the table plane are the table; the
    # plane's RANSAC inlier distance.
    table_clearance: float = 0.006
    plane_threshold: float = 0.004
    # Lost when fewer points pair, their RMS distance is larger, the pose
    # jumps farther from the prediction, or less of the model's visible
    # surface agrees with the depth (vision.recognition.depth_consistency).
    min_points: int = 40
    max_rms: float = 0.004
    max_jump_m: float = 0.03
    max_jump_rad: float = 0.35
    min_depth_fitness: float = 0.5
    # The depth noise sigma(z) = k z^2 (Kinect v1: k = 2.85e-3 / m,
    # Khoshelham & Oude Elberink 2012), for the covariance.
    depth_sigma_coefficient: float = 2.85e-3
    # Whether a track that starts from a new recognition keeps the
    # recognition's turn about the model's axis of revolution, when it has
    # one (pose_fitting.symmetry.revolution_twist: the can), and the
    # recognition's variance of it (with_recognition_turn). ICP on the depth
    # cannot see that turn, yet on the one-view model it moves it and claims
    # it through the model's shape, so the pose a filter takes as the
    # recognition's is turned by the depth the hand leaves visible (README,
    # "The turn the depth cannot see").
    keep_recognition_turn: bool = False

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool):
                continue
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"tracking.tracker.{field.name} must be "
                                 f"positive, got {value!r}")


@dataclasses.dataclass(frozen=True)
class TrackingModel:
    """The model ICP registers: points and outward normals in O, with their
    KD-tree and bounding sphere."""

    points_O: np.ndarray
    normals_O: np.ndarray
    tree: cKDTree
    centre_O: np.ndarray
    radius: float

    @classmethod
    def of(cls, points_O, normals_O) -> "TrackingModel":
        points = np.asarray(points_O, float)
        normals = np.asarray(normals_O, float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 10:
            raise ValueError(f"points_O must be (N >= 10, 3), got {points.shape}")
        if normals.shape != points.shape:
            raise ValueError(f"normals_O must be {points.shape}, got {normals.shape}")
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        return cls(points, normals, cKDTree(points), centre,
                   float(np.max(np.linalg.norm(points - centre, axis=1))))


@dataclasses.dataclass(frozen=True)
class TrackResult:
    """What :func:`track_object` found.

    Attributes:
        valid: whether the object was tracked.
        status: "tracked" or why it was lost.
        X_WO: the registered pose (None when lost).
        covariance: (6, 6) its registration error's covariance, [w; v] in O
            (without the camera calibration's; None when lost).
        points: scene points used; rms_m, fitness: ICP's inlier RMS
            point-to-plane distance and paired fraction; depth_fitness: see
            ``TrackerConfig.min_depth_fitness``.
    """

    valid: bool
    status: str
    X_WO: RigidTransform | None = None
    covariance: np.ndarray | None = None
    points: int = 0
    rms_m: float = float("nan")
    fitness: float = float("nan")
    depth_fitness: float = float("nan")


def fit_table_plane(depth: np.ndarray, intrinsics: CameraIntrinsics, *,
                    threshold: float, seed: int = 0) -> tuple[np.ndarray, float] | None:
    """The dominant plane n . p_C + d = 0 of a depth image (the table), its
    normal towards the camera, by seeded RANSAC on every sixth pixel; None
    when too few pixels have depth."""
    sub = np.zeros(depth.shape, bool)
    sub[::6, ::6] = True
    points = depth_to_points(depth, intrinsics, sub)
    if len(points) < 100:
        return None
    n, d, _ = fit_plane(points, threshold=threshold, iterations=200,
                        rng=np.random.default_rng(seed))
    return (-n, -d) if d < 0 else (n, d)


def prediction_window(intrinsics: CameraIntrinsics, X_WC: RigidTransform,
                      model: TrackingModel, X_WO_predicted: RigidTransform,
                      margin: float) -> tuple[slice, slice]:
    """The image rows and columns the model's bounding sphere (plus
    ``margin``) covers at the predicted pose: the only pixels the tracker
    reads (empty when the sphere is behind the camera)."""
    X_CO = X_WC.inverse() @ X_WO_predicted
    centre = X_CO.multiply(model.centre_O)
    radius = model.radius + margin
    if centre[2] <= radius:
        return slice(0, 0), slice(0, 0)
    u = intrinsics.fx * centre[0] / centre[2] + intrinsics.cx
    v = intrinsics.fy * centre[1] / centre[2] + intrinsics.cy
    half = intrinsics.fx * radius / (centre[2] - radius)
    rows = slice(int(np.clip(np.floor(v - half), 0, intrinsics.height)),
                 int(np.clip(np.ceil(v + half) + 1, 0, intrinsics.height)))
    cols = slice(int(np.clip(np.floor(u - half), 0, intrinsics.width)),
                 int(np.clip(np.ceil(u + half) + 1, 0, intrinsics.width)))
    return rows, cols


def _scene_points(depth, intrinsics, X_WC, X_WO_predicted, T_CO, model,
                  exclude, table_plane_C, config) -> np.ndarray:
    """The depth points near the predicted pose, without the robot's own
    pixels and the table, in C."""
    rows, cols = prediction_window(intrinsics, X_WC, model, X_WO_predicted,
                                   config.margin)
    p_C, _, _ = window_points(depth, intrinsics, (rows, cols),
                              None if exclude is None
                              else ~np.asarray(exclude, bool))
    centre_C = T_CO[:3, :3] @ model.centre_O + T_CO[:3, 3]
    p_C = p_C[np.linalg.norm(p_C - centre_C, axis=1)
              < model.radius + config.margin]
    if table_plane_C is not None and len(p_C):
        n, d = table_plane_C
        p_C = p_C[p_C @ n + d > config.table_clearance]
    return voxel_downsample(p_C, config.voxel) if len(p_C) else p_C


def track_object(depth: np.ndarray, intrinsics: CameraIntrinsics,
                 X_WC: RigidTransform, model: TrackingModel,
                 X_WO_predicted: RigidTransform, *,
                 exclude: np.ndarray | None = None,
                 table_plane_C: tuple[np.ndarray, float] | None = None,
                 config: TrackerConfig | None = None) -> TrackResult:
    """Registers ``model`` on ``depth`` from the predicted pose.

    Args:
        depth: (H, W) depth (m); 0, nan or inf for no return.
        intrinsics: the camera's.
        X_WC: the camera's pose as the robot believes it.
        model: the model (:meth:`TrackingModel.of`).
        X_WO_predicted: where the object is expected (the last estimate).
        exclude: (H, W) bool, the pixels to leave out (the robot's hand).
        table_plane_C: (n, d), the table's plane in C (n towards the
            camera; :func:`fit_table_plane`), whose points are left out; or
            None.
        config: the settings.

    Returns:
        A :class:`TrackResult`; never raises on a bad frame (lost says why).

    Raises:
        ValueError: ``depth`` or ``exclude`` not the camera's size.
    """
    config = TrackerConfig() if config is None else config
    depth = np.asarray(depth, float)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth must be {(intrinsics.height, intrinsics.width)},"
                         f" got {depth.shape}")
    if exclude is not None and np.shape(exclude) != depth.shape:
        raise ValueError(f"exclude must be {depth.shape}, got {np.shape(exclude)}")
    T_CO = (X_WC.inverse() @ X_WO_predicted).GetAsMatrix4()
    scene = _scene_points(depth, intrinsics, X_WC, X_WO_predicted, T_CO, model,
                          exclude, table_plane_C, config)
    if len(scene) < config.min_points:
        return TrackResult(False, f"lost: {len(scene)} depth points near the "
                           f"prediction, need {config.min_points}",
                           points=len(scene))
    T, rms, fitness = icp_point_to_plane(
        scene, T_CO, model.tree, model.points_O, model.normals_O,
        threshold=config.icp_threshold)
    if T is None:
        return TrackResult(False, "lost: ICP paired too few points",
                           points=len(scene))
    paired = int(round(fitness * len(scene)))
    X_CO = RigidTransform(T)
    jump = X_WO_predicted.inverse() @ X_WC @ X_CO
    jump_rad = jump.rotation().ToAngleAxis().angle()
    depth_fitness = depth_consistency(T, model, depth, intrinsics)
    stats = dict(points=paired, rms_m=rms, fitness=fitness,
                 depth_fitness=depth_fitness)
    for lost, why in (
            (paired < config.min_points,
             f"{paired} points paired, need {config.min_points}"),
            (rms > config.max_rms, f"RMS {rms * 1e3:.1f} mm"),
            (np.linalg.norm(jump.translation()) > config.max_jump_m,
             f"jumped {np.linalg.norm(jump.translation()) * 1e3:.0f} mm"),
            (jump_rad > config.max_jump_rad,
             f"turned {np.degrees(jump_rad):.0f} deg"),
            (depth_fitness < config.min_depth_fitness,
             f"depth agrees with {depth_fitness:.2f} of the visible model")):
        if lost:
            return TrackResult(False, f"lost: {why}", **stats)
    covariance = registration_covariance(surface_information(
        T, scene, model.points_O, model.normals_O, model.tree,
        threshold=config.icp_threshold,
        depth_sigma_coefficient=config.depth_sigma_coefficient))
    return TrackResult(True, "tracked", X_WO=X_WC @ X_CO,
                       covariance=covariance, **stats)


def with_recognition_turn(result: TrackResult, X_WO_recognition: RigidTransform,
                          covariance_recognition: np.ndarray,
                          u: np.ndarray) -> TrackResult:
    """A track that started from a recognition, with the recognition's turn
    along the twist ``u`` (in O, ``symmetry.revolution_twist``): the
    track's change of that turn taken out of its pose
    (``prior.without_turn``), and its covariance's depth made blind to the
    turn with the recognition's variance of it there
    (``prior.blind_covariance``). Everything else the depth saw is kept.
    A lost track is returned as it is.

    Raises:
        ValueError: ``covariance_recognition`` not a finite 6 x 6 whose
            variance of the turn is positive.
    """
    if not result.valid:
        return result
    covariance = np.asarray(covariance_recognition, float)
    turn = turn_coordinate(np.asarray(u, float))
    variance = (float(turn @ covariance @ turn) if covariance.shape == (6, 6)
                and np.all(np.isfinite(covariance)) else float("nan"))
    if not variance > 0:
        raise ValueError("covariance_recognition must be a finite 6 x 6 with a "
                         f"positive variance of the turn, got shape "
                         f"{covariance.shape} and variance {variance!r}")
    return dataclasses.replace(
        result, X_WO=without_turn(X_WO_recognition, result.X_WO, u),
        covariance=blind_covariance(result.covariance, u, variance))
