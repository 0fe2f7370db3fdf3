"""Renders the table scene once through Drake's ``RgbdSensor``.

``render_scene`` builds a small Diagram (plant + scene graph with the VTK
renderer, the table, optionally the checkerboard, the objects as free
bodies, optional occluders) and renders colour, depth and label images from
the camera.  Built diagrams are cached per set of geometry (and lights),
so a benchmark that renders the same objects at many poses pays the build
and the first render (about 0.5 s) once.  The lights are Drake's
``RenderEngineVtkParams`` (default: VTK's headlight at the camera), and the
hand-arm (``models/hand_arm``) can stand in the scene at given joint angles.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
from typing import Callable, Sequence

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import (Box, Cylinder, MakeRenderEngineVtk,
                              RenderEngineVtkParams)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from fusion_systems import hand as hand_arm_model
from fusion_systems import objects as catalogue
from fusion_systems.vision.camera import (CameraIntrinsics, camera_X_WC,
                                          kinect_camera_config)

TABLE_NAME = "table"
HAND_ARM_NAME = "hand_arm"
CHECKERBOARD_NAME = "checkerboard"
HAND_CHECKERBOARD_NAME = "hand_checkerboard"
OCCLUDER_NAME = "occluder"


@dataclasses.dataclass(frozen=True)
class Occluder:
    """A plain coloured shape in front of the objects (e.g. a finger).

    Attributes:
        shape: ``"box"`` (size = (x, y, z) lengths) or ``"cylinder"``
            (size = (radius, length), axis along +z of its frame G).
        size: the dimensions in metres.
        X_WG: the shape's pose in W.
        rgba: its colour.
    """

    shape: str
    size: tuple[float, ...]
    X_WG: RigidTransform
    rgba: tuple[float, float, float, float] = (0.85, 0.7, 0.6, 1.0)

    def __post_init__(self):
        sizes = {"box": 3, "cylinder": 2}
        if self.shape not in sizes or len(self.size) != sizes[self.shape]:
            raise ValueError(
                "Occluder: shape must be 'box' with size (x, y, z) or "
                f"'cylinder' with size (radius, length), got {self.shape!r} "
                f"with size {self.size!r}")

    def key(self) -> tuple:
        return (self.shape, tuple(float(s) for s in self.size), tuple(self.rgba))


@dataclasses.dataclass(frozen=True)
class RenderedView:
    """One rendered RGB-D frame and its ground truth.

    Attributes:
        rgb: (H, W, 3) uint8 colour image.
        depth: (H, W) float32 depth in metres along the optical axis; ``inf``
            beyond ``z_far`` or where nothing is seen, 0 nearer than ``z_near``.
        label: (H, W) int32 label image; see ``label_names``.
        intrinsics: the camera's intrinsics (``intrinsics.camera_info`` is the
            pydrake ``CameraInfo``).
        X_WC: the camera's true pose in W.
        label_names: label value -> name: each object's name (as passed to
            ``render_scene``), ``"table"``, ``"checkerboard"``,
            ``"occluder"``, ``"hand_arm"``; any other value is background.
        X_WO: the true pose of each object's frame O, in the order given.
    """

    rgb: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    intrinsics: CameraIntrinsics
    X_WC: RigidTransform
    label_names: dict[int, str]
    X_WO: tuple[RigidTransform, ...] = ()

    @property
    def camera_info(self):
        return self.intrinsics.camera_info

    def mask_of(self, name: str) -> np.ndarray:
        """(H, W) bool mask of the pixels showing ``name``."""
        ids = [k for k, v in self.label_names.items() if v == name]
        return np.isin(self.label, ids)


class _Renderer:
    """One built diagram and its context; poses are set per render."""

    def __init__(self, object_names: Sequence[str], config: CameraConfig,
                 checkerboard: bool, occluder_keys: Sequence[tuple],
                 add_extra: Callable[[MultibodyPlant], None] | None,
                 renderer_params: RenderEngineVtkParams, with_hand: bool,
                 X_PBoard: RigidTransform | None = None):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        labels: dict[int, str] = {}

        def note(bodies, name):
            for body in bodies:
                labels[int(body.index())] = name

        note(_bodies(plant, catalogue.AddTable(plant)), TABLE_NAME)
        if checkerboard:
            note(_bodies(plant, catalogue.AddCheckerboard(plant)),
                 CHECKERBOARD_NAME)
        self._object_bodies = []
        for i, name in enumerate(object_names):
            instance = catalogue.AddObject(
                plant, name, model_instance_name=f"render_{i}_{name}")
            body = plant.GetBodyByName(catalogue.OBJECT_BODY_NAME, instance)
            self._object_bodies.append(body)
            note([body], name)
        self._occluder_bodies = []
        for i, (shape, size, rgba) in enumerate(occluder_keys):
            instance = plant.AddModelInstance(f"occluder_{i}")
            body = plant.AddRigidBody(
                f"occluder_{i}", instance,
                SpatialInertia(0.01, np.zeros(3), UnitInertia(1e-4, 1e-4, 1e-4)))
            geometry = Box(*size) if shape == "box" else Cylinder(*size)
            plant.RegisterVisualGeometry(body, RigidTransform(), geometry,
                                         f"occluder_{i}", np.array(rgba))
            self._occluder_bodies.append(body)
            note([body], OCCLUDER_NAME)
        self._hand = None
        if with_hand:
            before = plant.num_bodies()
            self._hand = hand_arm_model.AddHandArm(plant)
            note([plant.get_body(BodyIndex(i))
                  for i in range(before, plant.num_bodies())], HAND_ARM_NAME)
            if X_PBoard is not None:
                palm = plant.GetBodyByName(hand_arm_model.PALM_BODY, self._hand)
                note(_bodies(plant, catalogue.AddCheckerboard(
                    plant, X_PBoard, parent=palm.body_frame(),
                    model_name=HAND_CHECKERBOARD_NAME)), HAND_CHECKERBOARD_NAME)
        if add_extra is not None:
            before = plant.num_bodies()
            add_extra(plant)
            note([plant.get_body(BodyIndex(i))
                  for i in range(before, plant.num_bodies())], OCCLUDER_NAME)
        plant.Finalize()
        scene_graph.AddRenderer(config.renderer_name,
                                MakeRenderEngineVtk(renderer_params))
        # The sensor directly, not ApplyCameraConfig: that one also wires an
        # LCM image publisher, which only costs time here.
        color_camera, depth_camera = config.MakeCameras()
        self._sensor = builder.AddSystem(RgbdSensor(
            parent_id=scene_graph.world_frame_id(),
            X_PB=config.X_PB.GetDeterministicValue(),
            color_camera=color_camera, depth_camera=depth_camera))
        self._sensor.set_name(f"rgbd_sensor_{config.name}")
        builder.Connect(scene_graph.get_query_output_port(),
                        self._sensor.query_object_input_port())
        self._diagram = builder.Build()
        self._plant = plant
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sensor_context = self._sensor.GetMyContextFromRoot(self._context)
        self.labels = labels
        self.intrinsics = CameraIntrinsics.from_config(config)
        self.X_WC = camera_X_WC(config)

    def render(self, X_WOs: Sequence[RigidTransform],
               X_WGs: Sequence[RigidTransform], hand_q: np.ndarray | None):
        for body, X_WO in zip(self._object_bodies, X_WOs):
            self._plant.SetFreeBodyPose(self._plant_context, body, X_WO)
        for body, X_WG in zip(self._occluder_bodies, X_WGs):
            self._plant.SetFreeBodyPose(self._plant_context, body, X_WG)
        if self._hand is not None:
            self._plant.SetPositions(self._plant_context, self._hand,
                                     np.asarray(hand_q, float))
        sensor, context = self._sensor, self._sensor_context
        rgba = sensor.color_image_output_port().Eval(context).data
        depth = sensor.depth_image_32F_output_port().Eval(context).data
        label = sensor.label_image_output_port().Eval(context).data
        return (np.array(rgba[:, :, :3]), np.array(depth[:, :, 0]),
                np.array(label[:, :, 0], dtype=np.int32))


def _bodies(plant: MultibodyPlant, instance):
    return [plant.get_body(i) for i in plant.GetBodyIndices(instance)]


_CACHE: "collections.OrderedDict[tuple, _Renderer]" = collections.OrderedDict()
_CACHE_SIZE = 8


def _config_key(config: CameraConfig) -> tuple:
    X_WC = camera_X_WC(config).GetAsMatrix34()
    color, depth = config.MakeCameras()
    info = color.core().intrinsics()
    return (config.name, config.renderer_name, info.width(), info.height(),
            info.focal_x(), info.focal_y(), info.center_x(), info.center_y(),
            config.z_near, config.z_far, config.clipping_near,
            config.clipping_far, tuple(np.round(X_WC, 12).ravel()))


def render_scene(objects: Sequence[tuple[str, RigidTransform]], *,
                 camera: CameraConfig | None = None,
                 X_WC: RigidTransform | None = None,
                 checkerboard: bool = True,
                 extra: Sequence[Occluder] | Callable[[MultibodyPlant], None]
                 | None = None,
                 renderer_params: RenderEngineVtkParams | None = None,
                 hand_q: np.ndarray | None = None,
                 hand_board: RigidTransform | None = None) -> RenderedView:
    """Renders the table with ``objects`` at their poses from the camera.

    Args:
        objects: ``(name, X_WO)`` pairs: a catalogue name
            (``fusion_systems.objects.OBJECT_NAMES``) and the pose of its
            frame O in W.
        camera: the camera; ``kinect_camera_config()`` if None.  Its
            ``X_PB`` must be expressed in the world frame.
        X_WC: overrides the camera's pose in W.
        checkerboard: whether to put the calibration board on the table.
        extra: occluders: a sequence of ``Occluder`` (cached; poses set per
            call) or a callable ``extra(plant)`` adding more models (for
            example the hand-arm) before ``Finalize``; their pixels get the
            label ``"occluder"``.  A callable builds a fresh diagram each call.
        renderer_params: the VTK renderer's parameters (lights, shadows);
            ``RenderEngineVtkParams()`` if None.
        hand_q: when given, the hand-arm (welded at the origin of W, as in
            the scenarios) at these joint angles (hand.ALL_JOINTS order);
            its pixels get the label ``"hand_arm"``.
        hand_board: with ``hand_q``, the calibration checkerboard
            (``objects.CHECKERBOARD``) mounted on the palm at this pose
            X_PBoard in the palm frame (label ``"hand_checkerboard"``).

    Returns:
        The ``RenderedView``.
    """
    names = []
    poses = []
    for item in objects:
        if (len(item) != 2 or not isinstance(item[0], str)
                or not isinstance(item[1], RigidTransform)):
            raise ValueError(
                "objects must be (name, RigidTransform) pairs, got "
                f"{item!r}")
        if item[0] not in catalogue.OBJECT_NAMES:
            raise ValueError(
                f"objects: unknown object {item[0]!r}; expected one of "
                f"{catalogue.OBJECT_NAMES}")
        names.append(item[0])
        poses.append(item[1])
    config = kinect_camera_config() if camera is None else camera
    if X_WC is not None:
        config = copy.copy(config)
        X_PB = Transform(X_WC @ config.X_BC.GetDeterministicValue().inverse())
        X_PB.base_frame = "world"
        config.X_PB = X_PB
    occluders: Sequence[Occluder] = ()
    add_extra = None
    if callable(extra):
        add_extra = extra
    elif extra is not None:
        occluders = tuple(extra)
        if not all(isinstance(o, Occluder) for o in occluders):
            raise ValueError("extra must be a sequence of Occluder or a callable")
    params = RenderEngineVtkParams() if renderer_params is None else renderer_params
    if not isinstance(params, RenderEngineVtkParams):
        raise ValueError("renderer_params must be a RenderEngineVtkParams, got "
                         f"{renderer_params!r}")
    if hand_board is not None and hand_q is None:
        raise ValueError("hand_board needs hand_q: the board is on the hand")
    key = (tuple(names), _config_key(config), bool(checkerboard),
           tuple(o.key() for o in occluders), yaml_dump_typed(params),
           hand_q is not None, None if hand_board is None else
           tuple(np.round(hand_board.GetAsMatrix34(), 12).ravel()))
    renderer = None if add_extra else _CACHE.get(key)
    if renderer is None:
        renderer = _Renderer(names, config, checkerboard,
                             [o.key() for o in occluders], add_extra, params,
                             hand_q is not None, hand_board)
        if add_extra is None:
            _CACHE[key] = renderer
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    rgb, depth, label = renderer.render(poses, [o.X_WG for o in occluders],
                                        hand_q)
    return RenderedView(rgb=rgb, depth=depth.astype(np.float32), label=label,
                        intrinsics=renderer.intrinsics, X_WC=renderer.X_WC,
                        label_names=dict(renderer.labels), X_WO=tuple(poses))
