"""The robot's own pixels in a depth image, found as a real robot finds them
(a robot self-filter): the hand-arm's visual model, placed by the robot's
own kinematic model at its measured joint angles and seen through its
believed camera pose, is registered on the depth points around it, and the
points within a padding of the registered surface are the robot's.

The registration is needed because the camera's calibration error moves
the whole robot in the image, by centimetres in the scenarios; the
kinematic model's error (millimetres) is left to the padding. The
registration only places the mask: the object's estimates keep the believed
camera pose, whose error touch is there to correct.
"""

import dataclasses

import numpy as np
import trimesh
from pydrake.geometry import Box, Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from fusion_systems.vision.camera import CameraIntrinsics, window_points
from fusion_systems.vision.geometry import icp_point_to_plane, voxel_downsample

__all__ = ["RobotSurface", "SelfFilterConfig", "robot_pixels"]


@dataclasses.dataclass
class SelfFilterConfig:
    """Settings of :func:`robot_pixels` (m)."""

    # Depth points this close to the registered robot surface are the
    # robot's: the kinematic model's error at the fingertips (about 5 mm,
    # benchmarks/reality_gap.py) and the Kinect's depth noise at 1 m
    # (2.85 mm, Khoshelham & Oude Elberink 2012).
    padding: float = 0.008
    # Spacing of the points sampled on the visual model.
    spacing: float = 0.004
    # The first registration pairs points within these distances, coarse
    # to fine: the first covers the calibration error's displacement of the
    # robot in the image (3 cm and 2 degrees at 1 m in the scenarios). Later
    # ones start from the last and use the finest (the camera stays put, so
    # the displacement does; coarse pairs would reach the held object).
    icp_thresholds: list[float] = dataclasses.field(
        default_factory=lambda: [0.06, 0.03, 0.015, 0.008])
    # Registration voxel size; fewer paired points than this and the
    # registration is not updated.
    voxel: float = 0.005
    min_points: int = 50
    # Points within this height of the table's plane are left out.
    table_clearance: float = 0.006

    def __post_init__(self):
        for name in ("padding", "spacing", "voxel", "table_clearance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"self_filter.{name} must be positive, got "
                                 f"{value!r}")
        if not (self.icp_thresholds
                and all(np.isfinite(t) and t > 0 for t in self.icp_thresholds)):
            raise ValueError("self_filter.icp_thresholds must be positive "
                             f"distances, got {self.icp_thresholds!r}")
        if not (isinstance(self.min_points, int) and self.min_points >= 6):
            raise ValueError("self_filter.min_points must be an int >= 6, got "
                             f"{self.min_points!r}")


def _mesh_of(shape) -> trimesh.Trimesh:
    if isinstance(shape, Sphere):
        return trimesh.creation.icosphere(subdivisions=3, radius=shape.radius())
    if isinstance(shape, Capsule):
        return trimesh.creation.capsule(height=shape.length(), radius=shape.radius())
    if isinstance(shape, Cylinder):
        return trimesh.creation.cylinder(radius=shape.radius(), height=shape.length())
    if isinstance(shape, Box):
        return trimesh.creation.box(extents=shape.size())
    raise ValueError(f"the robot's visual model: {type(shape).__name__} is not "
                     "supported (Sphere, Capsule, Cylinder, Box)")


@dataclasses.dataclass(frozen=True)
class RobotSurface:
    """Points and outward normals sampled on the robot's visual model, in
    each body's frame: ``bodies[k]`` carries ``points_B[k]``, ``normals_B[k]``."""

    bodies: tuple
    points_B: tuple
    normals_B: tuple

    @classmethod
    def of(cls, plant, scene_graph, model, *, spacing: float,
           seed: int = 0) -> "RobotSurface":
        """Samples the visual geometries of ``model``'s bodies in ``plant``
        (registered with ``scene_graph``) at random, one point per
        ``spacing``^2 of surface on average, seeded."""
        inspector = scene_graph.model_inspector()
        bodies, points, normals = [], [], []
        for index in plant.GetBodyIndices(model):
            body = plant.get_body(index)
            p, n = [], []
            for geometry in plant.GetVisualGeometriesForBody(body):
                mesh = _mesh_of(inspector.GetShape(geometry))
                count = max(8, int(np.ceil(mesh.area / spacing ** 2)))
                p_G, faces = trimesh.sample.sample_surface(mesh, count,
                                                           seed=seed)
                X_BG = inspector.GetPoseInFrame(geometry)
                p.append(X_BG.multiply(p_G.T).T)
                n.append((X_BG.rotation().matrix() @ mesh.face_normals[faces].T).T)
            if p:
                bodies.append(body)
                points.append(np.vstack(p))
                normals.append(np.vstack(n))
        if not bodies:
            raise ValueError("the robot's model has no visual geometry")
        return cls(tuple(bodies), tuple(points), tuple(normals))

    def in_world(self, plant, context) -> tuple[np.ndarray, np.ndarray]:
        """The surface in W at the positions in ``context``."""
        p, n = [], []
        for body, p_B, n_B in zip(self.bodies, self.points_B, self.normals_B):
            X_WB = body.EvalPoseInWorld(context)
            p.append(X_WB.multiply(p_B.T).T)
            n.append((X_WB.rotation().matrix() @ n_B.T).T)
        return np.vstack(p), np.vstack(n)


def robot_pixels(depth: np.ndarray, intrinsics: CameraIntrinsics,
                 X_WC: RigidTransform, p_WR: np.ndarray, n_WR: np.ndarray,
                 window: tuple[slice, slice], *, T_init: np.ndarray | None = None,
                 table_plane_C: tuple[np.ndarray, float] | None = None,
                 register: bool = True, config: SelfFilterConfig | None = None
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """The robot's pixels in ``window`` of ``depth``.

    Args:
        depth: (H, W) depth (m); 0, nan or inf for no return.
        intrinsics: the camera's.
        X_WC: the camera's pose as the robot believes it.
        p_WR, n_WR: the robot's surface points and normals in W, where its
            kinematic model puts them (:meth:`RobotSurface.in_world`).
        window: the (rows, cols) to look at.
        T_init: 4x4, the last registration (the robot as seen = T_init
            times the robot as believed, in C), refined at the finest
            threshold; None for none yet (registered coarse to fine from
            the identity).
        table_plane_C: (n, d), the table's plane in C (n towards the
            camera), whose points the registration leaves out; or None.
        register: False masks at ``T_init`` (the identity when None)
            without registering (to measure what the registration buys).
        config: the settings.

    Returns:
        ``(mask, T, paired)``: (H, W) bool, the robot's pixels (only inside
        ``window``); the registration (``T_init`` when too few points
        paired: None until a first one); the points it paired at the finest
        threshold.
    """
    config = SelfFilterConfig() if config is None else config
    mask = np.zeros(depth.shape, bool)
    p_C, v, u = window_points(depth, intrinsics, window)
    if not len(v):
        return mask, T_init, 0
    X_CW = X_WC.inverse()
    p_CR = X_CW.multiply(np.asarray(p_WR, float).T).T
    n_CR = (X_CW.rotation().matrix() @ np.asarray(n_WR, float).T).T
    # Only the robot's side facing the camera, near the window's points,
    # can be seen in it.
    reach = config.icp_thresholds[0]
    near = (np.all((p_CR > p_C.min(axis=0) - reach)
                   & (p_CR < p_C.max(axis=0) + reach), axis=1)
            & (np.einsum("ij,ij->i", n_CR, p_CR) < 0))
    if not register:
        T_mask = np.eye(4) if T_init is None else np.asarray(T_init, float)
        return _mask_near(mask, p_C, v, u, window, p_CR[near], T_mask,
                          config.padding), T_init, 0
    if near.sum() < config.min_points:
        return mask, T_init, 0
    p_CR, n_CR = p_CR[near], n_CR[near]
    tree = cKDTree(p_CR)
    scene = p_C
    if table_plane_C is not None:
        n, d = table_plane_C
        scene = scene[scene @ n + d > config.table_clearance]
    scene = voxel_downsample(scene, config.voxel)
    T = np.eye(4) if T_init is None else np.array(T_init, float)
    paired = 0
    thresholds = (config.icp_thresholds if T_init is None
                  else config.icp_thresholds[-1:])
    for threshold in thresholds:
        T_next, _, fitness = icp_point_to_plane(scene, T, tree, p_CR, n_CR,
                                                threshold=threshold)
        if T_next is None:
            break
        paired = int(round(fitness * len(scene)))
        if paired < config.min_points:
            break
        T = T_next
    if paired < config.min_points:
        T = T_init
    T_mask = np.eye(4) if T is None else T
    return (_mask_near(mask, p_C, v, u, window, p_CR, T_mask, config.padding),
            T, paired)


def _mask_near(mask, p_C, v, u, window, p_CR, T, padding):
    """Marks in ``mask`` the window's pixels (v, u; their points p_C)
    within ``padding`` of the robot's points p_CR moved by T."""
    if not len(p_CR):
        return mask
    seen = p_CR @ T[:3, :3].T + T[:3, 3]
    distance, _ = cKDTree(seen).query(p_C, distance_upper_bound=padding)
    robot = np.isfinite(distance)
    rows, cols = window
    mask[v[robot] + rows.start, u[robot] + cols.start] = True
    return mask
