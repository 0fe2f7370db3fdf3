"""The object catalogue: the table, the graspable objects and the checkerboard.

Every object has a frame O with its origin at the centre of its footprint on
its base (bottom face) and +z up along its height when it stands upright. The
graspable objects are "can" (a 330 ml soda can, ``models/objects/can/``) and
the YCB scans present in ``models/ycb/`` (shipped: the ones the scenarios
use) or ``../shared/data/ycb/``; a YCB scan's frame O is its
scan frame shifted so that the xy bounding-box centre and the minimum z are
the origin (rotation unchanged).

In a plant, each object is one free body named :data:`OBJECT_BODY_NAME`
(``"object"``) in its own model instance (named after the object unless told
otherwise), so ``plant.GetBodyByName("object", instance)`` finds it; its body
frame is O.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import trimesh
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from fusion_systems.paths import MODELS_DIR, YCB_MODELS_DIR, make_parser, ycb_dirs, ycb_mesh_path

OBJECT_BODY_NAME = "object"

# A 330 ml soda can: 66 mm across, 115 mm tall.
CAN_RADIUS = 0.033
CAN_HEIGHT = 0.115
CAN_SDF_URL = "package://fusion_systems/objects/can/can.sdf"
TABLE_SDF_URL = "package://fusion_systems/table/table.sdf"
CHECKERBOARD_SDF_URL = "package://fusion_systems/checkerboard/checkerboard.sdf"

# Published YCB masses (Calli et al. 2015), kg; the can is full.
OBJECT_MASSES = {
    "can": 0.35,
    "002_master_chef_can": 0.414,
    "003_cracker_box": 0.411,
    "005_tomato_soup_can": 0.349,
    "006_mustard_bottle": 0.603,
    "007_tuna_fish_can": 0.171,
    "010_potted_meat_can": 0.370,
    "035_power_drill": 0.895,
}

# Contact parameters of the objects' collision geometry (point contact).
STATIC_FRICTION = 0.8
DYNAMIC_FRICTION = 0.6
POINT_STIFFNESS = 1e6  # N/m
HUNT_CROSSLEY_DISSIPATION = 1.0  # s/m

# The table's top face is z = 0 in W; its box spans x in [0.15, 0.95],
# y in [-0.5, 0.5]. The table body's frame is at the top face's centre.
X_WTable = RigidTransform([0.55, 0.0, 0.0])


def _ycb_ids() -> tuple[str, ...]:
    """The YCB objects with a known mass found in ``models/ycb`` or the
    shared data."""
    return tuple(sorted(name for name in OBJECT_MASSES
                        if any((d / name / "textured.obj").is_file()
                               for d in ycb_dirs())))


OBJECT_NAMES: tuple[str, ...] = ("can",) + _ycb_ids()
# The objects a scenario can simulate: the can and the scans shipped in
# models/ycb (an SDFormat model's package:// URLs resolve only there).
SIMULATED_OBJECT_NAMES: tuple[str, ...] = ("can",) + tuple(
    name for name in _ycb_ids() if (YCB_MODELS_DIR / name / "textured.obj").is_file())


def _check_name(name: str) -> None:
    if name not in OBJECT_NAMES:
        raise ValueError(
            f"name must be one of {OBJECT_NAMES}, got {name!r}")


@functools.lru_cache(maxsize=None)
def _ycb_scan(name: str) -> tuple[trimesh.Trimesh, np.ndarray]:
    """The scan in its own frame and p_ScanO, the position of O in it."""
    scan = trimesh.load(ycb_mesh_path(name), force="mesh", process=False)
    lower, upper = scan.bounds
    p_ScanO = np.array([(lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2,
                        lower[2]])
    return scan, p_ScanO


@functools.lru_cache(maxsize=None)
def _mesh_O(name: str) -> trimesh.Trimesh:
    if name == "can":
        mesh = trimesh.creation.cylinder(radius=CAN_RADIUS, height=CAN_HEIGHT,
                                         sections=256)
        mesh.apply_translation([0.0, 0.0, CAN_HEIGHT / 2])
        return mesh
    scan, p_ScanO = _ycb_scan(name)
    mesh = trimesh.Trimesh(scan.vertices - p_ScanO, scan.faces, process=False)
    return mesh


def object_mesh(name: str) -> trimesh.Trimesh:
    """The object's surface mesh in its frame O (a copy; untextured).

    The can is a 256-sided closed cylinder; a YCB object is its scan.
    """
    _check_name(name)
    return _mesh_O(name).copy()


def object_surface_points(name: str, n: int = 30000, seed: int = 0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform random points on the object's surface, with normals.

    The can is sampled on the exact cylinder (side and both caps), the YCB
    objects on their scanned mesh with the face normals.

    Args:
        name: one of :data:`OBJECT_NAMES`.
        n: number of points.
        seed: seed of the random generator; equal seeds give equal points.

    Returns:
        ``(points_O, normals_O)``: (n, 3) positions in O and (n, 3) unit
        outward normals.
    """
    _check_name(name)
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if name != "can":
        mesh = _mesh_O(name)
        points, faces = trimesh.sample.sample_surface(mesh, int(n), seed=seed)
        return np.asarray(points, float), mesh.face_normals[faces].copy()
    rng = np.random.default_rng(seed)
    r, h = CAN_RADIUS, CAN_HEIGHT
    areas = np.array([2 * np.pi * r * h, np.pi * r**2, np.pi * r**2])
    part = rng.choice(3, size=int(n), p=areas / areas.sum())
    theta = rng.uniform(0.0, 2 * np.pi, n)
    radial = np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)
    # Side: uniform in angle and height. Caps: uniform in area (sqrt radius).
    rho = np.where(part == 0, r, r * np.sqrt(rng.uniform(0.0, 1.0, n)))
    z = np.select([part == 0, part == 1], [rng.uniform(0.0, h, n), h], 0.0)
    points = radial * rho[:, None]
    points[:, 2] = z
    normals = np.where((part == 0)[:, None], radial, 0.0)
    normals[:, 2] = np.select([part == 1, part == 2], [1.0, -1.0], 0.0)
    return points, normals


_YCB_SDF = """<?xml version="1.0"?>
<!-- {name} (YCB, CC-BY 4.0: see models/ycb/LICENSE.txt), {mass} kg.
     Frame O: the centre of the scan's footprint at its lowest point.
     Made by fusion_systems.objects.ycb_sdf. -->
<sdf version="1.9">
  <model name="{name}">
    <link name="{body}">
      <inertial>
        <pose>{com[0]:.6f} {com[1]:.6f} {com[2]:.6f} 0 0 0</pose>
        <mass>{mass}</mass>
        <inertia>
          <ixx>{I[0][0]:.9g}</ixx><iyy>{I[1][1]:.9g}</iyy><izz>{I[2][2]:.9g}</izz>
          <ixy>{I[0][1]:.9g}</ixy><ixz>{I[0][2]:.9g}</ixz><iyz>{I[1][2]:.9g}</iyz>
        </inertia>
      </inertial>
      <visual name="{name}_visual">
        <pose>{off[0]:.6f} {off[1]:.6f} {off[2]:.6f} 0 0 0</pose>
        <geometry>
          <mesh><uri>{mesh_uri}</uri></mesh>
        </geometry>
      </visual>
      <collision name="{name}_collision">
        <pose>{off[0]:.6f} {off[1]:.6f} {off[2]:.6f} 0 0 0</pose>
        <geometry>
          <mesh><uri>{mesh_uri}</uri></mesh>
        </geometry>
        <drake:proximity_properties>
          <drake:mu_static>{mu_s}</drake:mu_static>
          <drake:mu_dynamic>{mu_d}</drake:mu_dynamic>
          <drake:point_contact_stiffness>{k:g}</drake:point_contact_stiffness>
          <drake:hunt_crossley_dissipation>{d}</drake:hunt_crossley_dissipation>
          <!-- Rigid hydroelastic: compliant fingertips (hand_arm_compliant.sdf,
               under hydroelastic_with_fallback) touch the scan itself over
               a patch; point contact uses the scan's convex hull. -->
          <drake:rigid_hydroelastic/>
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
"""


def ycb_sdf(name: str, mesh_uri: str) -> str:
    """The SDFormat model of a scanned YCB object: one free body
    :data:`OBJECT_BODY_NAME` whose frame is O, the published mass with the
    inertia of the scan (its convex hull when the scan is open), the textured
    scan as its visual and as its collision geometry, with the catalogue's
    contact parameters; the scan at ``mesh_uri``.

    Rigid hydroelastic, the scan itself is what the compliant fingertips and
    the hydroelastic table touch, so a finger meets the surface the camera
    sees: its convex hull (Drake's stand-in for a mesh in point contact,
    which the `Ideal` world's point contact still uses) stood up to 8.2 mm
    proud of the cracker box's scan and 8.8 mm of the mustard bottle's.
    """
    mesh = object_mesh(name)
    solid = mesh if mesh.is_watertight else mesh.convex_hull
    mass = OBJECT_MASSES[name]
    # trimesh's inertia is about the centre of mass, at unit density.
    I_Bcm = solid.moment_inertia * (mass / solid.volume)
    _, p_ScanO = _ycb_scan(name)
    return _YCB_SDF.format(
        name=name, body=OBJECT_BODY_NAME, mass=mass, com=solid.center_mass,
        I=I_Bcm, off=-p_ScanO, mesh_uri=mesh_uri, mu_s=STATIC_FRICTION,
        mu_d=DYNAMIC_FRICTION, k=POINT_STIFFNESS, d=HUNT_CROSSLEY_DISSIPATION)


def object_sdf_url(name: str) -> str:
    """The ``package://`` URL of the object's SDFormat model (YCB objects'
    are made by ``models/objects/generate_ycb.py``)."""
    if name not in SIMULATED_OBJECT_NAMES:
        raise ValueError(f"name must be one of the simulated objects "
                         f"{SIMULATED_OBJECT_NAMES}, got {name!r}")
    if name == "can":
        return CAN_SDF_URL
    return f"package://fusion_systems/objects/{name}/{name}.sdf"


def AddObject(plant: MultibodyPlant, name: str, *,
              model_instance_name: str | None = None) -> ModelInstanceIndex:
    """Adds a graspable object as a free body to ``plant`` (before Finalize).

    The body is named :data:`OBJECT_BODY_NAME`; its frame is the object
    frame O. It carries the textured mesh as its visual (illustration and
    perception), the real mass with inertia from the shape, and collision
    geometry for point contact (the can: a cylinder; a YCB object: the convex
    hull of its scan) with friction 0.8 / 0.6, stiffness 1e6 N/m and
    Hunt-Crossley dissipation 1 s/m.

    Args:
        plant: the plant, not yet finalised.
        name: one of :data:`OBJECT_NAMES`.
        model_instance_name: name of the new model instance (default: name).

    Returns:
        The new model instance.
    """
    _check_name(name)
    parser = make_parser(plant)
    # Parse under a free name, so that a second copy does not clash.
    parser.SetAutoRenaming(True)
    if name in SIMULATED_OBJECT_NAMES:
        (instance,) = parser.AddModels(url=object_sdf_url(name))
    else:  # a scan only in the shared data: its model names the file
        (instance,) = parser.AddModelsFromString(
            ycb_sdf(name, ycb_mesh_path(name).as_uri()), "sdf")
    plant.RenameModelInstance(
        instance, name if model_instance_name is None else model_instance_name)
    return instance


def AddTable(plant: MultibodyPlant) -> ModelInstanceIndex:
    """Adds the table (``models/table/table.sdf``), welded with its top face at
    z = 0 in W, spanning x in [0.15, 0.95] and y in [-0.5, 0.5]."""
    (instance,) = make_parser(plant).AddModels(url=TABLE_SDF_URL)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName("table", instance), X_WTable)
    return instance


@dataclasses.dataclass(frozen=True)
class Checkerboard:
    """A flat checkerboard lying on the table.

    The board frame B has its origin at the centre of the printed top face,
    +x along the board's long side (``pattern_size[0]`` inner corners per
    row), +y along its short side and +z out of the printed face. The board
    has ``(cols + 1) x (rows + 1)`` black and white squares inside a white
    border one square wide; the square at the board's -x, +y corner is black.

    Attributes:
        pattern_size: inner corners (cols, rows), as cv2 takes it.
        square_size: side of a square, m.
        X_WBoard: the board's default pose in W.
    """

    pattern_size: tuple[int, int] = (8, 5)
    square_size: float = 0.025
    X_WBoard: RigidTransform = dataclasses.field(
        default_factory=lambda: RigidTransform([0.45, -0.28, 0.0005]))

    @property
    def board_size(self) -> tuple[float, float]:
        """Printed area including the border (length along x, along y), m."""
        cols, rows = self.pattern_size
        return ((cols + 3) * self.square_size, (rows + 3) * self.square_size)

    def corners_Board(self) -> np.ndarray:
        """The inner corners p_BoardCorner, (cols * rows, 3), in the order
        cv2.findChessboardCorners reports them in an upright view (image
        right along +x_Board, image up along +y_Board): row by row from the
        +y edge to the -y edge, each row from -x to +x. Corner k = j * cols + i
        is at ((i - (cols - 1) / 2) s, ((rows - 1) / 2 - j) s, 0).

        cv2 does not tell the board's two ends apart: in a view turned by
        more than about 90 degrees from upright it may report the reverse
        order; compare the first detected corner with the projection of
        corners_Board()[0] (or flip) before solving PnP."""
        cols, rows = self.pattern_size
        i, j = np.meshgrid(np.arange(cols), np.arange(rows))
        s = self.square_size
        return np.stack([(i.ravel() - (cols - 1) / 2) * s,
                         ((rows - 1) / 2 - j.ravel()) * s,
                         np.zeros(cols * rows)], axis=1)


CHECKERBOARD = Checkerboard()


def AddCheckerboard(plant: MultibodyPlant,
                    X_WBoard: RigidTransform | None = None, *,
                    parent=None, model_name: str | None = None
                    ) -> ModelInstanceIndex:
    """Adds the visual-only checkerboard of :data:`CHECKERBOARD`
    (``models/checkerboard/checkerboard.sdf``), welded to ``parent``
    (default: the world frame) with ``X_WBoard`` its pose in that frame
    (default ``CHECKERBOARD.X_WBoard``), as the model instance
    ``model_name`` (default: the file's, "checkerboard")."""
    X_WBoard = CHECKERBOARD.X_WBoard if X_WBoard is None else X_WBoard
    parser = make_parser(plant)
    if model_name is None:
        (instance,) = parser.AddModels(url=CHECKERBOARD_SDF_URL)
    else:
        sdf = (MODELS_DIR / "checkerboard" / "checkerboard.sdf").read_text()
        (instance,) = parser.AddModelsFromString(
            sdf.replace('<model name="checkerboard">',
                        f'<model name="{model_name}">'), "sdf")
    plant.WeldFrames(plant.world_frame() if parent is None else parent,
                     plant.GetFrameByName("checkerboard", instance), X_WBoard)
    return instance
