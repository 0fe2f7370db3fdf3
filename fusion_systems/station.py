"""MakeFusionStation: the whole closed-loop grasp as one Diagram.

Built from a :class:`~fusion_systems.scenario.Scenario` in the order of
Drake's ``hardware_sim``: ``AddMultibodyPlant`` -> the table, checkerboard,
object and hand-arm -> ``Finalize`` -> ``ApplyCameraConfig`` (VTK) -> our
systems -> ``ApplyVisualizationConfig``. Data flows one way::

    camera -> VisionPoseEstimator ----------------------.
    plant reactions -> FingertipForceSensors -> ContactLocaliser -> PoseRectifier
        -> GraspController -> plant (desired state)

The camera calibration the vision estimator uses is found from the
checkerboard in a first rendered frame of the same scene
(``vision.calibration.calibrate_camera``), then spoiled by the scenario's
injected error, as the paper's Kinect calibration was off by centimetres.
Once the hand closes on the object the camera frames are no longer rendered
or processed (the rectifier holds the last valid vision pose), which keeps
the simulation near real time.
"""

import dataclasses
import functools

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import ApplyLcmBusConfig
from pydrake.systems.sensors import (ApplyCameraConfig, CameraConfig,
                                     ImageDepth32F, ImageRgba8U, RgbdSensor)
from pydrake.visualization import ApplyVisualizationConfig

from fusion_systems import hand, objects
from fusion_systems.model_store.database import ModelDatabase
from fusion_systems.model_store.record import ObjectModel
from fusion_systems.scenario import Scenario, to_record
from fusion_systems.systems.contact_localiser import ContactLocaliser
from fusion_systems.systems.fingertip_sensors import (ConnectFingertipSensors,
                                                       FingertipForceSensors)
from fusion_systems.systems.grasp_controller import GraspController
from fusion_systems.systems.pose_rectifier import PoseRectifier
from fusion_systems.systems.vision_estimator import (VisionPoseEstimator,
                                                     VisionPoseEstimatorConfig)
from fusion_systems.vision.calibration import (CalibrationResult,
                                               calibrate_camera,
                                               inject_calibration_error)
from fusion_systems.vision.camera import CameraIntrinsics, camera_X_WC
from fusion_systems.vision.reference_model import build_reference_model
from fusion_systems.visualization.meshcat_estimates import (
    AddPointCloud, EstimateVisualizer)
from fusion_systems.visualization.timeseries import TrialLogger

# Controller phases during which the camera frames are processed: the
# controller plans the grasp from the estimate it observed (and falls back on
# it while vision is invalid), so later frames would cost ~0.2 s each for
# nothing.
VISION_PHASES = ("observe",)


@dataclasses.dataclass
class FusionStationHandles:
    """What a user of the station needs besides the Diagram's ports.

    Attributes:
        plant, scene_graph: the simulation's plant and scene graph.
        object_body: the object's free body (its frame is the body frame B).
        hand_arm: the hand-arm's model instance.
        camera: the RGB-D sensor.
        vision, sensors, localiser, rectifier, controller, logger: our
            systems.
        vision_model: the object model of the vision estimator and the
            rectifier (frame O).
        X_BO: the model frame O in the object body's frame (identity for
            the reference models); the true X_WO is X_WB X_BO.
        X_WO_initial: the object's sampled initial pose (body frame).
        X_WC_true, X_WC_calibrated, X_WC_believed: the camera's true pose,
            what the checkerboard calibration found, and what the vision
            estimator uses (with the injected error).
        calibration: the checkerboard calibration's result.
        p_W_target: where the object is to be placed.
        finger_names: the fingers, in the order of every per-finger port.
    """

    plant: MultibodyPlant
    scene_graph: object
    object_body: object
    hand_arm: object
    camera: RgbdSensor
    vision: VisionPoseEstimator
    sensors: FingertipForceSensors
    localiser: ContactLocaliser
    rectifier: PoseRectifier
    controller: GraspController
    logger: TrialLogger
    vision_model: ObjectModel
    X_BO: RigidTransform
    X_WO_initial: RigidTransform
    X_WC_true: RigidTransform
    X_WC_calibrated: RigidTransform
    X_WC_believed: RigidTransform
    calibration: CalibrationResult
    p_W_target: np.ndarray
    finger_names: tuple[str, ...] = hand.FINGER_NAMES


class CameraGate(LeafSystem):
    """Passes the camera images on while the controller is in one of
    ``open_phases`` and empty (0 x 0) images otherwise, so the camera is not
    rendered and the vision estimator reports an invalid frame at once.

    .. pydrake_system::

        name: CameraGate
        input_ports:
        - color_image
        - depth_image
        - phase
        output_ports:
        - color_image
        - depth_image
    """

    def __init__(self, open_phases=VISION_PHASES):
        super().__init__()
        self._open_phases = tuple(open_phases)
        self._color_in = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self._depth_in = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F()))
        self._phase_in = self.DeclareAbstractInputPort(
            "phase", AbstractValue.Make(""))
        self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U()),
            functools.partial(self._pass, self._color_in, ImageRgba8U))
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F()),
            functools.partial(self._pass, self._depth_in, ImageDepth32F))

    def _pass(self, port, image_type, context, value) -> None:
        if self._phase_in.Eval(context) in self._open_phases:
            value.set_value(port.Eval(context))
        else:
            value.set_value(image_type())


def _AddScene(builder: DiagramBuilder, scenario: Scenario):
    """The plant with the table, checkerboard, object and hand-arm at their
    initial poses, and the camera; returns (plant, scene_graph, object body,
    hand-arm instance, camera, LCM buses (a no-op one))."""
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    objects.AddTable(plant)
    objects.AddCheckerboard(plant)
    object_instance = objects.AddObject(plant, scenario.object.name)
    hand_arm = hand.AddHandArm(plant)
    plant.Finalize()
    body = plant.GetBodyByName(objects.OBJECT_BODY_NAME, object_instance)
    plant.SetDefaultFloatingBaseBodyPose(body, scenario.sample_X_WO())
    plant.SetDefaultPositions(hand_arm, np.array(
        [hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS]))
    # No LCM: the camera is read through its ports only.
    buses = ApplyLcmBusConfig(lcm_buses={"default": None}, builder=builder)
    ApplyCameraConfig(config=scenario.camera, builder=builder,
                      lcm_buses=buses)
    camera = builder.GetSubsystemByName(f"rgbd_sensor_{scenario.camera.name}")
    return plant, scene_graph, body, hand_arm, camera, buses


def CalibrateStationCamera(scenario: Scenario) -> CalibrationResult:
    """Calibrates the scenario's camera from the checkerboard in the first
    frame it renders of the scene (its true pose only reports the error)."""
    builder = DiagramBuilder()
    camera = _AddScene(builder, scenario)[4]
    diagram = builder.Build()
    context = camera.GetMyContextFromRoot(diagram.CreateDefaultContext())
    rgb = camera.color_image_output_port().Eval(context).data
    depth = camera.depth_image_32F_output_port().Eval(context).data[:, :, 0]
    return calibrate_camera(rgb, depth, CameraIntrinsics.from_config(
        scenario.camera), X_WC_true=camera_X_WC(scenario.camera))


@functools.cache
def _reference_model(name: str, camera_yaml: str) -> ObjectModel:
    from pydrake.common.yaml import yaml_load_typed

    camera = yaml_load_typed(schema=CameraConfig, data=camera_yaml)
    return build_reference_model(name, camera=camera)


def LoadVisionModel(scenario: Scenario) -> ObjectModel:
    """The vision estimator's model of the scenario's object: built from
    reference views (cached per object and camera) or read from a model
    database."""
    name = scenario.object.name
    if scenario.vision_model.source == "reference_views":
        return _reference_model(name, yaml_dump_typed(scenario.camera))
    with ModelDatabase(scenario.vision_model.database, flag="r") as database:
        models = [m for m in database.load_all() if m.name == name]
    if not models:
        raise ValueError(
            f"vision_model.database {scenario.vision_model.database!r} holds "
            f"no model named {name!r}")
    return models[0]


def MakeFusionStation(scenario: Scenario, meshcat: Meshcat | None = None
                      ) -> tuple[Diagram, FusionStationHandles]:
    """Builds the closed-loop station of ``scenario``.

    Args:
        scenario: the scenario (see ``load_scenario``).
        meshcat: when given, the robot, the true object, the vision and
            fused estimates as ghosts, the contacts and the camera's point
            cloud are shown in it.

    Returns:
        ``(diagram, handles)``. The diagram exports, among others,
        ``camera0.rgb_image``, ``camera0.depth_image``, ``vision.X_WO``,
        ``vision.valid``, ``vision.status``, ``sensors.wrenches``,
        ``contacts.p_WC``, ``contacts.valid``, ``rectifier.X_WO``,
        ``rectifier.X_PO``, ``rectifier.status``, ``rectifier.distances``,
        ``controller.phase``, ``controller.status``, ``controller.done``,
        ``plant.body_poses`` and ``plant.contact_results`` (the camera's
        prefix is its configured name).

    Raises:
        ValueError: if the models disagree with the controller's joint order.
        fusion_systems.vision.calibration.CalibrationError: if the
            checkerboard is not in view.
    """
    calibration = CalibrateStationCamera(scenario)
    translation_m, rotation_rad = scenario.sample_calibration_error()
    X_WC_believed = inject_calibration_error(
        calibration.X_WC, translation_m, rotation_rad,
        seed=scenario.random_seed)
    model = LoadVisionModel(scenario)
    X_BO = RigidTransform(np.asarray(model.metadata.get("X_BO", np.eye(4))))
    tactile_period = 1.0 / scenario.rates.tactile_hz
    infos = hand.fingertip_infos()
    n = len(infos)

    builder = DiagramBuilder()
    plant, scene_graph, body, hand_arm, camera, buses = _AddScene(
        builder, scenario)
    if hand.actuated_joint_names(plant, hand_arm) != hand.ALL_JOINTS:
        raise ValueError("the hand-arm's actuators must be in "
                         f"hand.ALL_JOINTS order, got "
                         f"{hand.actuated_joint_names(plant, hand_arm)}")
    camera_name = scenario.camera.name

    def add(name, system):
        system.set_name(name)
        return builder.AddSystem(system)

    controller_config = to_record(scenario.controller,
                                  object_name=scenario.object.name)
    controller = add("controller", GraspController(controller_config))
    gate = add("camera_gate", CameraGate())
    builder.Connect(camera.color_image_output_port(),
                    gate.GetInputPort("color_image"))
    builder.Connect(camera.depth_image_32F_output_port(),
                    gate.GetInputPort("depth_image"))
    builder.Connect(controller.get_phase_output_port(),
                    gate.GetInputPort("phase"))
    vision = add("vision", VisionPoseEstimator(
        [model], CameraIntrinsics.from_config(scenario.camera), X_WC_believed,
        config=VisionPoseEstimatorConfig(
            period=1.0 / scenario.rates.camera_hz,
            options=to_record(scenario.recognition,
                              seed=scenario.random_seed),
            depth_noise=to_record(scenario.sensor_noise.depth),
            seed=scenario.random_seed)))
    builder.Connect(gate.GetOutputPort("color_image"),
                    vision.GetInputPort("color_image"))
    builder.Connect(gate.GetOutputPort("depth_image"),
                    vision.GetInputPort("depth_image"))

    sensors = add("sensors", FingertipForceSensors(
        plant, infos, model_instance=hand_arm,
        config=to_record(scenario.sensor_noise.fingertip,
                         seed=scenario.random_seed)))
    ConnectFingertipSensors(builder, plant, sensors)

    localiser = add("localiser", ContactLocaliser(
        plant, infos, palm_body_name=hand.PALM_BODY, model_instance=hand_arm,
        config=to_record(scenario.contact_sensing.localiser,
                         period=tactile_period)))
    builder.Connect(sensors.GetOutputPort("wrenches"),
                    localiser.GetInputPort("wrenches"))
    builder.Connect(plant.get_body_poses_output_port(),
                    localiser.GetInputPort("body_poses"))

    rectifier = add("rectifier", PoseRectifier(
        plant=plant, palm_body_name=hand.PALM_BODY,
        model_points_O=model.points_O, model_normals_O=model.normals_O,
        num_fingers=n, period=tactile_period,
        method=scenario.rectifier.method,
        options=to_record(scenario.rectifier.options),
        enabled=scenario.rectifier.enabled,
        support_z_W=0.0 if scenario.rectifier.support_plane else None))
    builder.Connect(vision.GetOutputPort("X_WO"),
                    rectifier.GetInputPort("X_WO_vision"))
    builder.Connect(vision.GetOutputPort("valid"),
                    rectifier.GetInputPort("vision_valid"))
    for name in ("p_PC", "n_PC", "valid", "fingertip_p_PT"):
        builder.Connect(localiser.GetOutputPort(name),
                        rectifier.GetInputPort(name))
    builder.Connect(plant.get_body_poses_output_port(),
                    rectifier.GetInputPort("body_poses"))

    builder.Connect(rectifier.GetOutputPort("X_WO"),
                    controller.get_X_WO_estimate_input_port())
    builder.Connect(rectifier.GetOutputPort("valid"),
                    controller.get_estimate_valid_input_port())
    builder.Connect(rectifier.GetOutputPort("X_PO"),
                    controller.get_X_PO_estimate_input_port())
    # The controller judges touch from the wrenches themselves (its optional
    # contact_valid input stays unconnected): the localiser's validity lags
    # them by a tactile period and flickers at first touch, which made
    # closures that had found the object count as failed.
    builder.Connect(sensors.GetOutputPort("wrenches"),
                    controller.get_wrenches_input_port())
    builder.Connect(plant.get_state_output_port(hand_arm),
                    controller.get_plant_state_input_port())
    builder.Connect(controller.get_desired_state_output_port(),
                    plant.get_desired_state_input_port(hand_arm))

    logger = add("logger", TrialLogger(
        object_body_index=int(body.index()), num_fingers=n,
        period=tactile_period))
    for source, sink in (
            (plant.get_body_poses_output_port(), "body_poses"),
            (rectifier.GetOutputPort("X_WO_vision_carried"), "X_WO_vision"),
            (vision.GetOutputPort("valid"), "vision_valid"),
            (rectifier.GetOutputPort("X_WO"), "X_WO_fused"),
            (localiser.GetOutputPort("valid"), "valid"),
            (rectifier.GetOutputPort("distances"), "distances"),
            (rectifier.GetOutputPort("solve_time"), "solve_time"),
            (rectifier.GetOutputPort("status"), "rectifier_status"),
            (rectifier.GetOutputPort("fit"), "fit"),
            (controller.get_phase_output_port(), "phase")):
        builder.Connect(source, logger.GetInputPort(sink))

    if meshcat is not None:
        ApplyVisualizationConfig(scenario.visualization, builder,
                                 lcm_buses=buses, plant=plant,
                                 scene_graph=scene_graph, meshcat=meshcat)
        ghosts = add("estimate_visualizer", EstimateVisualizer(
            meshcat=meshcat, plant=plant, palm_body_name=hand.PALM_BODY,
            object_mesh_O=objects.object_mesh(scenario.object.name),
            num_fingers=n,
            publish_period=scenario.visualization.publish_period))
        builder.Connect(rectifier.GetOutputPort("X_WO_vision_carried"),
                        ghosts.GetInputPort("X_WO_vision"))
        builder.Connect(rectifier.GetOutputPort("X_WO"),
                        ghosts.GetInputPort("X_WO_fused"))
        builder.Connect(localiser.GetOutputPort("p_WC"),
                        ghosts.GetInputPort("p_WC"))
        builder.Connect(localiser.GetOutputPort("n_PC"),
                        ghosts.GetInputPort("n_PC"))
        builder.Connect(localiser.GetOutputPort("valid"),
                        ghosts.GetInputPort("valid"))
        builder.Connect(plant.get_body_poses_output_port(),
                        ghosts.GetInputPort("body_poses"))
        color_camera, _ = scenario.camera.MakeCameras()
        AddPointCloud(builder, meshcat=meshcat,
                      camera_info=color_camera.core().intrinsics(),
                      X_WC_believed=X_WC_believed,
                      depth_image=camera.depth_image_32F_output_port(),
                      color_image=camera.color_image_output_port())

    exports = {
        f"{camera_name}.rgb_image": camera.color_image_output_port(),
        f"{camera_name}.depth_image": camera.depth_image_32F_output_port(),
        f"{camera_name}.label_image": camera.label_image_output_port(),
        "vision.X_WO": vision.GetOutputPort("X_WO"),
        "vision.valid": vision.GetOutputPort("valid"),
        "vision.status": vision.GetOutputPort("status"),
        "sensors.wrenches": sensors.GetOutputPort("wrenches"),
        "contacts.p_PC": localiser.GetOutputPort("p_PC"),
        "contacts.n_PC": localiser.GetOutputPort("n_PC"),
        "contacts.p_WC": localiser.GetOutputPort("p_WC"),
        "contacts.valid": localiser.GetOutputPort("valid"),
        "rectifier.X_WO": rectifier.GetOutputPort("X_WO"),
        "rectifier.X_PO": rectifier.GetOutputPort("X_PO"),
        "rectifier.status": rectifier.GetOutputPort("status"),
        "rectifier.distances": rectifier.GetOutputPort("distances"),
        "rectifier.solve_time": rectifier.GetOutputPort("solve_time"),
        "rectifier.X_WO_vision_carried":
            rectifier.GetOutputPort("X_WO_vision_carried"),
        "controller.phase": controller.get_phase_output_port(),
        "controller.status": controller.get_status_output_port(),
        "controller.done": controller.get_done_output_port(),
        "hand_arm.state": plant.get_state_output_port(hand_arm),
        "plant.body_poses": plant.get_body_poses_output_port(),
        "plant.contact_results": plant.get_contact_results_output_port(),
    }
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("fusion_station")
    handles = FusionStationHandles(
        plant=plant, scene_graph=scene_graph, object_body=body,
        hand_arm=hand_arm, camera=camera, vision=vision, sensors=sensors,
        localiser=localiser, rectifier=rectifier, controller=controller,
        logger=logger, vision_model=model, X_BO=X_BO,
        X_WO_initial=scenario.sample_X_WO(),
        X_WC_true=camera_X_WC(scenario.camera),
        X_WC_calibrated=calibration.X_WC, X_WC_believed=X_WC_believed,
        calibration=calibration,
        p_W_target=np.asarray(controller_config.p_W_target, float))
    return diagram, handles
