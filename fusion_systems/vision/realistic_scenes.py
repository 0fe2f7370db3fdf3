"""Realistic test scenes for the vision benchmark: resting poses anywhere in
view, distractors, the hand-arm at its pre-grasp, other lights.

Each part is drawn from a seeded generator; the benchmark
(``benchmarks/vision.py``) combines them into named conditions:

- ``resting_poses``: an object's stable resting orientations on the table
  (a can upright, upside down and lying on its side; a box on each face):
  the faces of its convex hull on which it stays (its centre of mass
  projects inside the face), one per distinct face normal;
- ``distinct_resting_poses``: the resting poses an acquisition session
  puts the object in, each showing the camera a side the others hide;
- ``pose_in_view``: a resting pose, turned about the vertical by a uniform
  yaw, at a uniform place on the table where the whole object is in the
  camera's image;
- ``distractors``: 2-4 other catalogue objects at resting poses around it,
  half of them between it and the camera (partial occluders), none
  touching it or each other;
- ``pre_grasp_q``: the hand-arm's joint angles with the open hand around
  the object, the palm at the side grasp's pose
  (``grasping.poses.plan_side_grasp``, the robot's own IK), as at the end of
  the controller's approach, before the fingers close: the fingers and the
  palm then hide part of the object;
- ``light_rigs``: lights unlike the acquisition's (VTK's white headlight at
  the camera): a warm or cool key light in W from a random direction above
  the table and a weaker tinted fill light at the camera, with shadows.
"""

from __future__ import annotations

import functools

import numpy as np
from pydrake.geometry import LightParameter, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial import ConvexHull

from fusion_systems import hand
from fusion_systems.grasping.kinematics import HandArmKinematics, palm_axes_for
from fusion_systems.grasping.poses import (MIN_GRASP_HEIGHT, ObjectShape,
                                           object_shape, plan_side_grasp)
from fusion_systems.objects import object_mesh
from fusion_systems.vision.camera import CameraIntrinsics

# Where on the table an object may be put (W, m): in front of the arm, the
# camera's view of the table.
TABLE_REGION_W = ((0.33, -0.22), (0.70, 0.18))
# The object's image must stay this far inside the image border (pixels).
IMAGE_MARGIN_PX = 10
# Gap between a distractor and its neighbours' footprint circles (m).
DISTRACTOR_GAP_M = (0.015, 0.06)


@functools.lru_cache(maxsize=None)
def resting_poses(name: str, *, min_area_fraction: float = 0.01
                  ) -> tuple[RotationMatrix, ...]:
    """The object's stable resting orientations R_WO (yaw 0), the upright
    one first.

    A face of the convex hull is a resting face if the centre of mass
    projects inside it (a thin side strip of the can counts); resting faces
    within 10 deg of each other's normal are one resting pose (a few of
    the can's side strips are one "lying down"), kept if their area is at
    least ``min_area_fraction`` of the hull's.
    """
    mesh = object_mesh(name)
    hull = mesh.convex_hull
    com = mesh.center_mass if mesh.is_watertight else hull.center_mass
    # Facets (coplanar faces merged) and the faces outside every facet.
    in_facet = np.zeros(len(hull.faces), bool)
    regions = []
    for facet, normal in zip(hull.facets, hull.facets_normal):
        in_facet[facet] = True
        regions.append((normal, hull.area_faces[facet].sum(),
                        hull.vertices[np.unique(hull.faces[facet])]))
    for face in np.flatnonzero(~in_facet):
        regions.append((hull.face_normals[face], hull.area_faces[face],
                        hull.vertices[hull.faces[face]]))
    stable = [(n, a) for n, a, v in regions if _com_inside(v, n, com)]
    # Group the stable faces by normal (largest first); a group is a resting
    # pose if its faces' area is large enough.
    poses, normals = [], []
    for normal, _ in sorted(stable, key=lambda r: -r[1]):
        if any(n @ normal > np.cos(np.radians(10)) for n in normals):
            continue
        group = sum(a for n, a in stable if n @ normal > np.cos(np.radians(10)))
        if group >= min_area_fraction * hull.area:
            normals.append(normal)
            poses.append(_rotation_to_down(normal))
    upright = [i for i, n in enumerate(normals) if n[2] < -np.cos(np.radians(10))]
    order = upright + [i for i in range(len(poses)) if i not in upright]
    return tuple(poses[i] for i in order)


def distinct_resting_poses(name: str, *, min_angle_deg: float = 75.0
                           ) -> tuple[int, ...]:
    """Indices into ``resting_poses(name)`` of the poses a model database
    holds one acquisition of: the upright pose first, then each pose (in
    ``resting_poses``' order, largest faces first) whose face down is at
    least ``min_angle_deg`` from every chosen pose's: a box's six faces
    (its scan's normals a few degrees off square), the drill's four sides
    (two of them 78 deg apart), a can upright, upside down and lying on
    three or four sides about a quarter turn apart (a camera above sees
    about half of a lying can's side).

    Raises:
        ValueError: if ``min_angle_deg`` is not in (0, 180].
    """
    if not 0.0 < min_angle_deg <= 180.0:
        raise ValueError(f"min_angle_deg must be in (0, 180], got {min_angle_deg!r}")
    down_O = [R.matrix().T @ [0.0, 0.0, -1.0] for R in resting_poses(name)]
    chosen = []
    for i, n in enumerate(down_O):
        if all(n @ down_O[j] <= np.cos(np.radians(min_angle_deg)) + 1e-9
               for j in chosen):
            chosen.append(i)
    return tuple(chosen)


def _com_inside(vertices, normal, com, margin=1e-5) -> bool:
    x = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(normal, x)
    planar = np.column_stack([vertices @ x, vertices @ y])
    point = np.array([com @ x, com @ y])
    if len(planar) < 3:
        return False
    hull = ConvexHull(planar)
    # Inside by at least ``margin``: every edge's equation a.p + b <= -margin.
    return bool(np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= -margin))


def _rotation_to_down(normal) -> RotationMatrix:
    """The rotation taking ``normal`` (in O) to -z of W (the least turn)."""
    axis = np.cross(normal, [0.0, 0.0, -1.0])
    s, c = np.linalg.norm(axis), normal @ [0.0, 0.0, -1.0]
    if s < 1e-9:
        return RotationMatrix(np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0]))
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return RotationMatrix(np.eye(3) + s * K + (1 - c) * K @ K)


def is_upright(R_WO: RotationMatrix) -> bool:
    return bool(R_WO.col(2)[2] > np.cos(np.radians(10)))


def pose_on_table(name: str, R_WO: RotationMatrix, p_xy) -> RigidTransform:
    """The pose with rotation R_WO whose lowest point touches z = 0 at the
    horizontal position ``p_xy``, its footprint centred there."""
    points_W = object_shape(name).hull_O @ R_WO.matrix().T
    centre = 0.5 * (points_W.min(0) + points_W.max(0))
    return RigidTransform(R_WO, [p_xy[0] - centre[0], p_xy[1] - centre[1],
                                 -points_W[:, 2].min()])


def footprint_radius(name: str, R_WO: RotationMatrix) -> float:
    points_W = object_shape(name).hull_O @ R_WO.matrix().T
    centre = 0.5 * (points_W.min(0) + points_W.max(0))
    return float(np.max(np.linalg.norm((points_W - centre)[:, :2], axis=1)))


def in_image(name: str, X_WO: RigidTransform, X_WC: RigidTransform,
             intrinsics: CameraIntrinsics, margin: float = IMAGE_MARGIN_PX) -> bool:
    """Whether every hull vertex projects inside the image, ``margin``
    pixels from its border."""
    p_C = X_WC.inverse() @ (X_WO @ object_shape(name).hull_O.T)
    if np.any(p_C[2] <= 0.2):
        return False
    u = intrinsics.fx * p_C[0] / p_C[2] + intrinsics.cx
    v = intrinsics.fy * p_C[1] / p_C[2] + intrinsics.cy
    return bool(np.all((u > margin) & (u < intrinsics.width - margin)
                       & (v > margin) & (v < intrinsics.height - margin)))


def pose_in_view(name: str, R_WO: RotationMatrix, *, X_WC: RigidTransform,
                 intrinsics: CameraIntrinsics, rng: np.random.Generator,
                 attempts: int = 200) -> RigidTransform:
    """A resting orientation ``R_WO`` turned by a uniform yaw, at a uniform
    place of ``TABLE_REGION_W`` where the object is wholly in the image.

    Raises:
        ValueError: if no such place was found in ``attempts`` draws.
    """
    low, high = np.array(TABLE_REGION_W)
    for _ in range(attempts):
        R = RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi)) @ R_WO
        X_WO = pose_on_table(name, R, rng.uniform(low, high))
        if in_image(name, X_WO, X_WC, intrinsics):
            return X_WO
    raise ValueError(f"pose_in_view: no place on the table shows {name!r} whole")


def distractors(name: str, X_WO: RigidTransform, candidates, *,
                p_WCamera: np.ndarray, rng: np.random.Generator,
                count: tuple[int, int] = (2, 4)) -> list[tuple[str, RigidTransform]]:
    """2-4 other objects (drawn from ``candidates``, without ``name``) at
    random resting poses beside the object at ``X_WO``; half of them, on
    average, between it and the camera."""
    others = [c for c in candidates if c != name]
    k = int(rng.integers(count[0], count[1] + 1))
    chosen = [others[i] for i in rng.choice(len(others), size=min(k, len(others)),
                                            replace=False)]
    placed = [(X_WO.translation()[:2], footprint_radius(name, X_WO.rotation()))]
    toward = p_WCamera[:2] - X_WO.translation()[:2]
    toward_angle = np.arctan2(toward[1], toward[0])
    result = []
    for other in chosen:
        poses = resting_poses(other)
        R = poses[int(rng.integers(len(poses)))]
        for _ in range(100):
            R_yaw = RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi)) @ R
            radius = footprint_radius(other, R_yaw)
            front = rng.uniform() < 0.5
            angle = (toward_angle + rng.uniform(-0.6, 0.6) if front
                     else rng.uniform(-np.pi, np.pi))
            distance = placed[0][1] + radius + rng.uniform(*DISTRACTOR_GAP_M)
            p = X_WO.translation()[:2] + distance * np.array([np.cos(angle), np.sin(angle)])
            gap = DISTRACTOR_GAP_M[0]
            if all(np.linalg.norm(p - q) > r + radius + gap for q, r in placed):
                placed.append((p, radius))
                result.append((other, pose_on_table(other, R_yaw, p)))
                break
    return result


@functools.lru_cache(maxsize=1)
def _kinematics() -> HandArmKinematics:
    return HandArmKinematics()


def pre_grasp_q(name: str, X_WO: RigidTransform, *,
                stand_off: float = 0.0) -> np.ndarray | None:
    """The hand-arm's joint angles (hand.ALL_JOINTS order) with the open
    hand around the object at ``X_WO``, the palm at the side grasp's pose
    (``grasping.poses.plan_side_grasp``) backed off by ``stand_off`` (the
    controller's pre-grasp backs off 7 cm, where from this camera the hand
    hides nothing of the object), the fingers not yet closed; None when the
    arm cannot reach it.  An object lower than a side grasp needs (lying
    down, the tuna can) gets the hand at its lowest pinch height,
    ``MIN_GRASP_HEIGHT``."""
    hull_W = X_WO @ object_shape(name).hull_O.T
    p = X_WO.translation()
    # The hull in a frame at the object's position, upright in W.
    hull = (hull_W - p[:, None]).T
    hull[:, 2] -= hull[:, 2].min()
    if hull[:, 2].max() < MIN_GRASP_HEIGHT + 0.011:
        hull = np.vstack([hull, [0.0, 0.0, MIN_GRASP_HEIGHT + 0.011]])
    try:
        grasp = plan_side_grasp(RigidTransform([p[0], p[1], 0.0]),
                                ObjectShape(name=name, hull_O=hull),
                                pregrasp_distance=stand_off)
    except ValueError:
        return None
    q_home = np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS])
    kinematics = _kinematics()
    X_WP = grasp.X_WP_pregrasp
    result = kinematics.solve_palm(q_home, p_WQ=X_WP.translation(),
                                   axes=palm_axes_for(X_WP.rotation()))
    if not result.success or result.position_error > 0.005:
        return None
    return result.q


def light_rigs(count: int, *, seed: int = 0) -> list[RenderEngineVtkParams]:
    """``count`` lighting set-ups unlike the acquisition's (VTK's white
    headlight at the camera, intensity 1): a key light, directional in W
    from a random direction 30-80 deg above the table, intensity 0.4-0.9,
    warm or cool; a weaker fill light at the camera (0.2-0.5, a room's
    bounced light, which keeps the side facing the camera from going black);
    shadows on. Drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    warm, cool = np.array([1.0, 0.85, 0.7]), np.array([0.8, 0.9, 1.0])
    rigs = []
    for _ in range(count):
        azimuth = rng.uniform(-np.pi, np.pi)
        elevation = rng.uniform(np.radians(30), np.radians(80))
        towards = -np.array([np.cos(elevation) * np.cos(azimuth),
                             np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        key = LightParameter(type="directional", frame="world", direction=towards,
                             intensity=float(rng.uniform(0.4, 0.9)),
                             color=Rgba(*(warm + rng.uniform() * (cool - warm)), 1.0))
        fill = LightParameter(type="directional", frame="camera",
                              direction=[0.0, 0.0, 1.0],
                              intensity=float(rng.uniform(0.2, 0.5)),
                              color=Rgba(*(warm + rng.uniform() * (cool - warm)), 1.0))
        rigs.append(RenderEngineVtkParams(lights=[key, fill], cast_shadows=True,
                                          shadow_map_size=1024))
    return rigs
