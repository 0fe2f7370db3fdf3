"""The station: the simulated hardware, the perception pipeline on its
ports, and the two joined.

As in ``RussTedrake/manipulation``'s ``station.py``, the world and the
estimators are built apart:

* :func:`MakeFusionHardware` builds only what a real robot cell has (the
  plant with the scene of the scenario's model directives, the cameras, the
  fingertip F/T sensors) as one ``Diagram`` and exports its ports under dotted
  names (``camera0.rgb_image``, ``sensors.raw_wrenches``,
  ``hand_arm.measured_state``,
  ``hand_arm.desired_state``, and, for scoring only, ``plant.body_poses`` and
  ``plant.contact_results``). Calibration, the benchmarks, the grasp demo and
  the tests reuse it.
* :func:`AddFusionPipeline` adds the vision estimator, the contact
  localiser, the pose rectifier, the grasp controller and the logger on those
  ports. Data flows one way::

      camera -> CameraGate -> VisionPoseEstimator ----------------.
      sensors.raw_wrenches -> WrenchCompensator -> ContactLocaliser -> PoseRectifier
      hand_arm.measured_state -'                 '          -> GraspController
          -> hand_arm.desired_state

  Every estimator sees what a real robot would: the raw F/T readings, the
  encoders' angles through the robot's own (imperfect) kinematic model, the
  model its camera acquired, its own belief about the table.

* :func:`MakeFusionStation` joins the two.

The camera calibration the vision estimator uses is found from the
checkerboard in a first rendered frame of the hardware, then spoiled by the
scenario's injected error, as the paper's Kinect calibration was off by
centimetres.
"""

import dataclasses
import math
import functools

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import QuaternionFloatingJoint
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import ApplyLcmBusConfig
from pydrake.systems.sensors import ApplyCameraConfig, CameraConfig
from pydrake.visualization import ApplyVisualizationConfig

from fusion_systems import hand, objects
from fusion_systems.grasping.phases import Phase
from fusion_systems.grasping.poses import shape_of_points
from fusion_systems.grasping.simulated_arm_calibration import (
    ArmCalibrationReport, CalibrateArm)
from fusion_systems.model_store.database import ModelDatabase
from fusion_systems.model_store.record import ObjectModel
from fusion_systems.paths import make_parser
from fusion_systems.pose_fitting import RectifierOptions
from fusion_systems.pose_fitting.model_index import estimate_normals
from fusion_systems.scenario import Scenario, model_directives
from fusion_systems.systems.camera_gate import CameraGate
from fusion_systems.systems.contact_localiser import ContactLocaliser
from fusion_systems.systems.fingertip_sensors import (ConnectFingertipSensors,
                                                       FingertipForceSensors)
from fusion_systems.grasping import HandArmKinematics
from fusion_systems.systems.grasp_controller import GraspController
from fusion_systems.systems.joint_encoders import JointEncoders
from fusion_systems.systems.pose_rectifier import PoseRectifier
from fusion_systems.systems.disturbance import PushDisturbance
from fusion_systems.systems.phase_gate import PhaseGate
from fusion_systems.systems.pose_filter import PoseTrackingFilter
from fusion_systems.systems.tracking_logger import TrackingLogger
from fusion_systems.systems.vision_tracker import VisionTracker
from fusion_systems.systems.wrench_compensator import WrenchCompensator
from fusion_systems.systems.vision_estimator import (VisionPoseEstimator,
                                                     VisionPoseEstimatorConfig)
from fusion_systems.vision.calibration import (CalibrationResult,
                                               calibrate_camera,
                                               inject_calibration_error)
from fusion_systems.vision.camera import CameraIntrinsics, camera_X_WC
from fusion_systems.vision.config import AcquisitionConfig
from fusion_systems.vision.reference_model import build_reference_model
from fusion_systems.vision.simulated_acquisition import (
    acquire_object, acquisition_camera_poses, carried_camera_beliefs)
from fusion_systems.visualization.meshcat_estimates import (
    AddPointCloud, EstimateVisualizer)
from fusion_systems.visualization.timeseries import TrialLogger


@dataclasses.dataclass
class FusionHardwareHandles:
    """The parts of a hardware diagram its users reach for.

    Attributes:
        plant, scene_graph: the simulation's plant and scene graph.
        object_body: the object's free body (its frame is the body frame B).
        hand_arm: the hand-arm's model instance.
        cameras: the RGB-D sensors by camera name.
        sensors: the fingertip F/T sensors.
    """

    plant: MultibodyPlant
    scene_graph: object
    object_body: object
    hand_arm: object
    cameras: dict
    sensors: FingertipForceSensors


def hardware_handles(hardware: Diagram, scenario: Scenario
                     ) -> FusionHardwareHandles:
    """The handles of a diagram made by :func:`MakeFusionHardware`."""
    plant = hardware.GetSubsystemByName("plant")
    instance = plant.GetModelInstanceByName(scenario.object.name)
    return FusionHardwareHandles(
        plant=plant, scene_graph=hardware.GetSubsystemByName("scene_graph"),
        object_body=plant.GetBodyByName(objects.OBJECT_BODY_NAME, instance),
        hand_arm=plant.GetModelInstanceByName("hand_arm"),
        cameras={name: hardware.GetSubsystemByName(f"rgbd_sensor_{name}")
                 for name in scenario.cameras},
        sensors=hardware.GetSubsystemByName("sensors"))


def _SetObjectPoseDistribution(plant: MultibodyPlant, body, scenario) -> None:
    """The object's initial pose: its default when the scenario's is
    deterministic, and a distribution that ``SetRandomContext`` draws from
    otherwise."""
    X_WO = scenario.object.X_WO
    if X_WO.IsDeterministic():
        plant.SetDefaultFloatingBaseBodyPose(body, X_WO.GetDeterministicValue())
        return
    (joint,) = [plant.get_joint(i) for i in plant.GetJointIndices(
        body.model_instance()) if isinstance(plant.get_joint(i),
                                             QuaternionFloatingJoint)]
    X = X_WO.ToSymbolic()
    joint.set_random_translation_distribution(X.translation())
    joint.set_random_quaternion_distribution(X.rotation().ToQuaternion())


# Each error source draws from its own stream of the scenario's seed.
_SEED_STREAMS = ("fingertip", "joint_encoders", "kinematic_error",
                 "wrench_compensation", "tracker_depth")


def _seed(scenario: Scenario, stream: str) -> int:
    return scenario.random_seed * len(_SEED_STREAMS) + _SEED_STREAMS.index(stream)


def MakeFusionHardware(scenario: Scenario, meshcat: Meshcat | None = None
                       ) -> Diagram:
    """The simulated hardware of ``scenario`` as one Diagram.

    In the order of Drake's ``hardware_sim``: ``AddMultibodyPlant`` ->
    ``ProcessModelDirectives`` -> ``Finalize`` -> ``ApplyCameraConfig`` per
    camera -> the fingertip F/T sensors -> ``ApplyVisualizationConfig`` (when
    a Meshcat is given).

    Exported ports, what a real cell's drivers give: for each camera
    ``<name>.rgb_image``, ``<name>.depth_image``, ``<name>.label_image``;
    ``sensors.raw_wrenches`` (6n, [tau; f] per finger in the sensor frames,
    the tips' own weight and the sensors' bias and calibration error in
    them); ``hand_arm.measured_state`` (the joint encoders' [q; v],
    hand.ALL_JOINTS order); the input ``hand_arm.desired_state``; and, for
    the scoring and the visualisation only, ``plant.body_poses`` and
    ``plant.contact_results``.

    Raises:
        ValueError: if the hand-arm's actuators are not in hand.ALL_JOINTS
            order.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    ProcessModelDirectives(directives=model_directives(scenario), plant=plant,
                           parser=make_parser(plant))
    plant.Finalize()
    hand_arm = plant.GetModelInstanceByName("hand_arm")
    if hand.actuated_joint_names(plant, hand_arm) != hand.ALL_JOINTS:
        raise ValueError("the hand-arm's actuators must be in hand.ALL_JOINTS "
                         f"order, got {hand.actuated_joint_names(plant, hand_arm)}")
    body = plant.GetBodyByName(objects.OBJECT_BODY_NAME,
                               plant.GetModelInstanceByName(scenario.object.name))
    _SetObjectPoseDistribution(plant, body, scenario)
    plant.SetDefaultPositions(hand_arm, np.array(
        [hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS]))
    # No LCM: the cameras are read through their ports only.
    buses = ApplyLcmBusConfig(lcm_buses={"default": None}, builder=builder)
    for name, camera_config in scenario.cameras.items():
        ApplyCameraConfig(config=camera_config, builder=builder,
                          lcm_buses=buses)
        camera = builder.GetSubsystemByName(f"rgbd_sensor_{name}")
        builder.ExportOutput(camera.color_image_output_port(),
                             f"{name}.rgb_image")
        builder.ExportOutput(camera.depth_image_32F_output_port(),
                             f"{name}.depth_image")
        builder.ExportOutput(camera.label_image_output_port(),
                             f"{name}.label_image")
    sensors = builder.AddSystem(FingertipForceSensors(
        plant, hand.fingertip_infos(), model_instance=hand_arm,
        config=dataclasses.replace(scenario.sensor_noise.fingertip,
                                   period=1.0 / scenario.rates.tactile_hz,
                                   seed=_seed(scenario, "fingertip"))))
    sensors.set_name("sensors")
    ConnectFingertipSensors(builder, plant, sensors)
    encoders = builder.AddNamedSystem("encoders", JointEncoders(
        plant.num_positions(hand_arm), plant.num_velocities(hand_arm),
        config=dataclasses.replace(scenario.joint_encoders,
                                   seed=_seed(scenario, "joint_encoders")),
        num_arm_positions=len(hand.ARM_JOINTS)))
    builder.Connect(plant.get_state_output_port(hand_arm),
                    encoders.get_state_input_port())
    if meshcat is not None:
        ApplyVisualizationConfig(scenario.visualization, builder,
                                 lcm_buses=buses, plant=plant,
                                 scene_graph=scene_graph, meshcat=meshcat)
    builder.ExportOutput(sensors.get_raw_wrenches_output_port(),
                         "sensors.raw_wrenches")
    builder.ExportOutput(encoders.get_measured_state_output_port(),
                         "hand_arm.measured_state")
    builder.ExportInput(plant.get_desired_state_input_port(hand_arm),
                        "hand_arm.desired_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "plant.body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(),
                         "plant.contact_results")
    if scenario.disturbance.enabled:
        # The world's push on the object (the scenario's disturbance).
        builder.ExportInput(plant.get_applied_spatial_force_input_port(),
                            "plant.applied_spatial_force")
    hardware = builder.Build()
    hardware.set_name("hardware")
    return hardware


def CalibrateCamera(hardware: Diagram, camera: CameraConfig, *,
                    context=None) -> CalibrationResult:
    """Calibrates ``camera`` from the checkerboard in the first frame the
    hardware renders (its true pose only reports the error)."""
    context = hardware.CreateDefaultContext() if context is None else context
    rgb = hardware.GetOutputPort(f"{camera.name}.rgb_image").Eval(context).data
    depth = hardware.GetOutputPort(
        f"{camera.name}.depth_image").Eval(context).data[:, :, 0]
    return calibrate_camera(rgb, depth, CameraIntrinsics.from_config(camera),
                            X_WC_true=camera_X_WC(camera))


@functools.cache
def _reference_model(name: str, camera_yaml: str, equalise: bool) -> ObjectModel:
    camera = yaml_load_typed(schema=CameraConfig, data=camera_yaml)
    return build_reference_model(name, camera=camera, equalise_brightness=equalise)


def _AcquireModel(scenario: Scenario, X_WC_believed: RigidTransform,
                  more_X_WC_believed: dict) -> ObjectModel:
    """The model the robot acquires with its camera before the trial: the
    object alone on the table at its acquisition pose, seen through the
    robot's believed camera pose(s) and the depth noise. With K views the
    robot carries the camera round the object: every view is seen through
    the first one's calibration, moved as the camera moved, with the arm's
    kinematic error (``carried_camera_beliefs``). Each of
    ``vision.more_cameras`` (its believed pose in ``more_X_WC_believed``)
    adds its own view."""
    source = scenario.vision.model
    camera = scenario.cameras[scenario.vision.camera]
    X_WC_true = camera_X_WC(camera)
    X_CtrueCbelieved = X_WC_true.inverse() @ X_WC_believed
    X_WB = source.X_WO_acquisition.GetDeterministicValue()
    views = acquisition_camera_poses(X_WC_true, X_WB.translation(),
                                     source.views)
    believed = carried_camera_beliefs(views[0] @ X_CtrueCbelieved, views,
                                      seed=scenario.random_seed)
    for name in scenario.vision.more_cameras:
        views.append(camera_X_WC(scenario.cameras[name]))
        believed.append(more_X_WC_believed[name])
    model, _ = acquire_object(
        scenario.object.name, views=len(views), X_WC_believed=believed,
        X_WC_true=views, camera_config=camera, X_WB=X_WB,
        depth_noise=scenario.sensor_noise.depth,
        colour_noise=scenario.sensor_noise.colour, seed=scenario.random_seed,
        config=source.acquisition)
    if source.database:
        with ModelDatabase(source.database, flag="c") as database:
            database.add(model, replace=True)
    return model


def LoadVisionModel(scenario: Scenario, X_WC_believed: RigidTransform,
                    more_X_WC_believed: dict | None = None) -> ObjectModel:
    """The object model of the vision estimator, the grasp planner and the
    rectifier: acquired with the camera (through ``X_WC_believed``, and
    ``vision.more_cameras`` through theirs, by name), read from a model
    database, or the reference-view oracle (cached per object and
    camera)."""
    name = scenario.object.name
    source = scenario.vision.model
    if source.source == "acquired":
        return _AcquireModel(scenario, X_WC_believed, more_X_WC_believed or {})
    if source.source == "reference_views":
        camera = scenario.cameras[scenario.vision.camera]
        return _reference_model(name, yaml_dump_typed(camera),
                                scenario.vision.recognition.equalise_brightness)
    with ModelDatabase(source.database, flag="r") as database:
        models = [m for m in database.load_all() if m.name == name]
    if not models:
        raise ValueError(f"vision.model.database {source.database!r} holds "
                         f"no model named {name!r}")
    return models[0]


_VISION_MODEL_DESCRIPTIONS = {
    "acquired": "acquired with the camera ({views} view(s))",
    "database": "database (a model acquired with the camera)",
    "reference_views": "reference_views (oracle: rendered from the exact "
                       "mesh at its true pose)",
}


@dataclasses.dataclass
class FusionStationHandles:
    """What a user of the station needs besides the Diagram's ports.

    Attributes:
        hardware: the hardware diagram and its handles (``plant``,
            ``object_body``, ``hand_arm``, ``cameras``, ``sensors``).
        vision, localiser, rectifier, controller, logger: the pipeline.
        vision_model: the object model of the vision estimator and the
            rectifier (frame O).
        vision_model_description: where that model came from, in words
            (an oracle says so).
        X_BO: the model frame O in the object body's frame (identity for
            the reference models); the true X_WO is X_WB X_BO.
        X_WC_true, X_WC_calibrated, X_WC_believed: the vision camera's true
            pose, what the checkerboard calibration found, and what the
            vision estimator uses (with the injected error).
        calibration: the checkerboard calibration's result.
        p_W_target: where the object is to be placed.
        finger_names: the fingers, in the order of every per-finger port.
        tracking: the tracking part (``scenario.tracking.enabled``).
        arm_calibration: what the arm's joint-zero calibration did
            (``scenario.arm_calibration.enabled``).
    """

    hardware: FusionHardwareHandles
    vision: VisionPoseEstimator
    localiser: ContactLocaliser
    rectifier: PoseRectifier
    controller: GraspController
    logger: TrialLogger
    vision_model: ObjectModel
    vision_model_description: str
    X_BO: RigidTransform
    X_WC_true: RigidTransform
    X_WC_calibrated: RigidTransform
    X_WC_believed: RigidTransform
    calibration: CalibrationResult
    p_W_target: np.ndarray
    finger_names: tuple[str, ...] = hand.FINGER_NAMES
    tracking: "TrackingHandles | None" = None
    arm_calibration: ArmCalibrationReport | None = None

    @property
    def plant(self) -> MultibodyPlant:
        return self.hardware.plant

    @property
    def object_body(self):
        return self.hardware.object_body


def _AddVision(builder, hardware, scenario, controller, model, X_WC_believed,
               more_X_WC_believed):
    camera_config = scenario.cameras[scenario.vision.camera]
    # Tracking keeps the camera on through the whole trial.
    open_phases = (tuple(Phase) if scenario.tracking.enabled
                   else scenario.vision.open_phases)
    more = scenario.vision.more_cameras
    gates = []
    for k, name in enumerate([scenario.vision.camera] + list(more)):
        gate = builder.AddNamedSystem(
            "camera_gate" if k == 0 else f"camera_gate_{name}",
            CameraGate(open_phases))
        builder.Connect(hardware.GetOutputPort(f"{name}.rgb_image"),
                        gate.get_color_image_input_port())
        builder.Connect(hardware.GetOutputPort(f"{name}.depth_image"),
                        gate.get_depth_image_input_port())
        builder.Connect(controller.get_phase_output_port(),
                        gate.get_phase_input_port())
        gates.append(gate)
    vision = builder.AddNamedSystem("vision", VisionPoseEstimator(
        [model], CameraIntrinsics.from_config(camera_config), X_WC_believed,
        config=VisionPoseEstimatorConfig(
            period=1.0 / scenario.rates.camera_hz,
            options=dataclasses.replace(scenario.vision.recognition,
                                        seed=scenario.random_seed),
            depth_noise=scenario.sensor_noise.depth,
            colour_noise=scenario.sensor_noise.colour,
            seed=scenario.random_seed,
            calibration_sigma_m=scenario.vision.calibration_sigma_m,
            calibration_sigma_rad=scenario.vision.calibration_sigma_rad),
        more_cameras=[(CameraIntrinsics.from_config(scenario.cameras[name]),
                       more_X_WC_believed[name]) for name in more]))
    for k, gate in enumerate(gates):
        suffix = "" if k == 0 else f"_{k}"
        builder.Connect(gate.get_color_image_output_port(),
                        vision.GetInputPort(f"color_image{suffix}"))
        builder.Connect(gate.get_depth_image_output_port(),
                        vision.GetInputPort(f"depth_image{suffix}"))
    return vision


def _rectifier_options(scenario: Scenario, model: ObjectModel
                      ) -> RectifierOptions:
    """The scenario's rectifier options, with the acquired model's normal
    error when ``rectifier.model_normal_errors`` asks for it."""
    for switch in ("model_errors", "model_normal_errors"):
        if getattr(scenario.rectifier, switch) and model.sigmas_O is None:
            raise ValueError(
                f"rectifier.{switch} needs a model that carries its own "
                f"errors (an acquired one); the {scenario.vision.model.source} "
                f"model {model.name!r} has none")
    if not scenario.rectifier.model_normal_errors:
        return scenario.rectifier.options
    return dataclasses.replace(
        scenario.rectifier.options, model_normal_sigma=math.radians(
            AcquisitionConfig().normal_sigma_deg))


def _fit_normals(scenario: Scenario, model: ObjectModel) -> np.ndarray:
    """The model normals of the fits (``rectifier.normal_neighbours``)."""
    neighbours = scenario.rectifier.normal_neighbours
    if neighbours == 0:
        return model.normals_O
    return estimate_normals(model.points_O, neighbours, like=model.normals_O)


def _AddTouch(builder, hardware, scenario, model, fit_normals_O, kinematics):
    """The robot's touch chain: the raw F/T readings compensated with its
    tip model and tared, localised through its kinematic model of the
    encoders' angles, and the rectifier on the contacts in its palm frame."""
    period = 1.0 / scenario.rates.tactile_hz
    compensator = builder.AddNamedSystem("compensator", WrenchCompensator(
        kinematics.plant, hand.fingertip_infos(),
        config=dataclasses.replace(scenario.wrench_compensation,
                                   seed=_seed(scenario, "wrench_compensation")),
        model_instance=kinematics.model,
        plant_context=kinematics.CreateModelContext()))
    builder.Connect(hardware.GetOutputPort("sensors.raw_wrenches"),
                    compensator.get_raw_wrenches_input_port())
    builder.Connect(hardware.GetOutputPort("hand_arm.measured_state"),
                    compensator.get_measured_state_input_port())
    localiser = builder.AddNamedSystem("localiser", ContactLocaliser(
        kinematics.plant, hand.fingertip_infos(), palm_body_name=hand.PALM_BODY,
        model_instance=kinematics.model,
        plant_context=kinematics.CreateModelContext(),
        config=dataclasses.replace(scenario.contact_localiser, period=period)))
    builder.Connect(compensator.get_wrenches_output_port(),
                    localiser.get_wrenches_input_port())
    builder.Connect(hardware.GetOutputPort("hand_arm.measured_state"),
                    localiser.get_measured_state_input_port())
    rectifier = builder.AddNamedSystem("rectifier", PoseRectifier(
        model_points_O=model.points_O, model_normals_O=fit_normals_O,
        model_sigmas_O=model.sigmas_O if scenario.rectifier.model_errors else None,
        num_fingers=len(hand.FINGER_NAMES), period=period,
        method=scenario.rectifier.method,
        options=_rectifier_options(scenario, model),
        enabled=scenario.rectifier.enabled,
        support_z_W=(scenario.rectifier.support_z_W
                     if scenario.rectifier.support_plane else None),
        support_sigma=(scenario.rectifier.support_sigma_m,
                       math.radians(scenario.rectifier.support_sigma_deg))))
    for name in ("p_PC", "n_PC", "valid", "fingertip_p_PT", "X_WP"):
        builder.Connect(localiser.GetOutputPort(name),
                        rectifier.GetInputPort(name))
    return compensator, localiser, rectifier


def _AddLogger(builder, hardware, handles, vision, localiser, rectifier,
               controller, scenario):
    palm = handles.plant.GetBodyByName(hand.PALM_BODY, handles.hand_arm)
    logger = builder.AddNamedSystem("logger", TrialLogger(
        object_body_index=int(handles.object_body.index()),
        palm_body_index=int(palm.index()),
        num_fingers=len(hand.FINGER_NAMES),
        period=1.0 / scenario.rates.tactile_hz))
    for source, sink in (
            (hardware.GetOutputPort("plant.body_poses"), "body_poses"),
            (rectifier.get_X_WO_vision_carried_output_port(), "X_WO_vision"),
            (vision.GetOutputPort("valid"), "vision_valid"),
            (rectifier.get_X_WO_output_port(), "X_WO_fused"),
            (localiser.GetOutputPort("valid"), "valid"),
            (rectifier.get_distances_output_port(), "distances"),
            (rectifier.get_solve_time_output_port(), "solve_time"),
            (rectifier.get_status_output_port(), "rectifier_status"),
            (rectifier.get_fit_output_port(), "fit"),
            (controller.get_phase_output_port(), "phase"),
            (localiser.GetOutputPort("X_WP"), "X_WP")):
        builder.Connect(source, logger.GetInputPort(sink))
    return logger


def _AddVisualization(builder, hardware, handles, localiser, rectifier,
                      scenario, meshcat, X_WC_believed, X_BO):
    ghosts = builder.AddNamedSystem("estimate_visualizer", EstimateVisualizer(
        meshcat=meshcat, plant=handles.plant, palm_body_name=hand.PALM_BODY,
        # The object's shape drawn in the model's frame O (for the eye only).
        object_mesh_O=objects.object_mesh(scenario.object.name).apply_transform(
            X_BO.inverse().GetAsMatrix4()),
        num_fingers=len(hand.FINGER_NAMES),
        publish_period=scenario.visualization.publish_period))
    builder.Connect(rectifier.get_X_WO_vision_carried_output_port(),
                    ghosts.GetInputPort("X_WO_vision"))
    builder.Connect(rectifier.get_X_WO_output_port(),
                    ghosts.GetInputPort("X_WO_fused"))
    for name in ("p_WC", "n_PC", "valid"):
        builder.Connect(localiser.GetOutputPort(name), ghosts.GetInputPort(name))
    builder.Connect(hardware.GetOutputPort("plant.body_poses"),
                    ghosts.GetInputPort("body_poses"))
    camera_config = scenario.cameras[scenario.vision.camera]
    color_camera, _ = camera_config.MakeCameras()
    AddPointCloud(
        builder, meshcat=meshcat, camera_info=color_camera.core().intrinsics(),
        X_WC_believed=X_WC_believed,
        depth_image=hardware.GetOutputPort(f"{camera_config.name}.depth_image"),
        color_image=hardware.GetOutputPort(f"{camera_config.name}.rgb_image"))


def MakeRobotKinematics(scenario: Scenario) -> HandArmKinematics:
    """The robot's own kinematic model of the hand-arm in ``scenario``
    (its kinematic errors drawn from the scenario's seed), as every
    estimator and the controller of the station use it."""
    return HandArmKinematics(kinematic_error=dataclasses.replace(
        scenario.kinematic_error, seed=_seed(scenario, "kinematic_error")))


def AddFusionPipeline(builder: DiagramBuilder, hardware: Diagram,
                      scenario: Scenario, *, calibration: CalibrationResult,
                      more_calibrations: dict | None = None,
                      meshcat: Meshcat | None = None) -> FusionStationHandles:
    """Adds the estimators, the controller and the logger on the ports of
    ``hardware`` (already added to ``builder``).

    Args:
        builder: the builder holding ``hardware``.
        hardware: a diagram made by :func:`MakeFusionHardware` for
            ``scenario``.
        scenario: the scenario.
        calibration: the checkerboard calibration of the vision camera
            (:func:`CalibrateCamera`); the scenario's calibration error is
            injected into it.
        more_calibrations: the checkerboard calibration of each of
            ``vision.more_cameras``, by name; each gets its own injected
            error (the same size, its own direction).
        meshcat: when given, the vision and fused estimates as ghosts, the
            contacts and the camera's point cloud are shown in it.

    With ``scenario.tracking.enabled`` the camera gate is open in every
    phase and the trackers, the fusion filters and their logger are added
    (``handles.tracking``; the rectifier still sees vision only in
    ``vision.open_phases``), and with ``tracking.drives_controller`` the
    fusion filter drives the controller instead of the rectifier; with ``scenario.disturbance.enabled`` the push
    drives the hardware's ``plant.applied_spatial_force``. Without either
    the pipeline is the one without tracking.
    """
    handles = hardware_handles(hardware, scenario)
    translation_m, rotation_rad = scenario.sample_calibration_error()
    X_WC_believed = inject_calibration_error(
        calibration.X_WC, translation_m, rotation_rad,
        seed=scenario.random_seed)
    more_X_WC_believed = {}
    for k, name in enumerate(scenario.vision.more_cameras, start=1):
        if name not in (more_calibrations or {}):
            raise ValueError(f"more_calibrations must hold the calibration of "
                             f"vision.more_cameras' {name!r}")
        more_X_WC_believed[name] = inject_calibration_error(
            more_calibrations[name].X_WC, translation_m, rotation_rad,
            seed=[scenario.random_seed, k])
    model = LoadVisionModel(scenario, X_WC_believed, more_X_WC_believed)
    X_BO = RigidTransform(np.asarray(model.metadata.get("X_BO", np.eye(4))))
    # The oracle plans on the exact hull; every other model on its own.
    shape = (None if scenario.vision.model.source == "reference_views"
             else shape_of_points(model.name, model.points_O))
    kinematics = MakeRobotKinematics(scenario)
    arm_calibration = None
    if scenario.arm_calibration.enabled:
        # Before the trial, against the camera's checkerboard calibration
        # (the scenario's injected error models what the camera's pose
        # carries afterwards).
        arm_calibration = CalibrateArm(
            kinematics, camera=scenario.cameras[scenario.vision.camera],
            X_WC=calibration.X_WC, encoders=scenario.joint_encoders,
            config=dataclasses.replace(
                scenario.arm_calibration,
                seed=_seed(scenario, "kinematic_error")))
    controller = builder.AddNamedSystem("controller", GraspController(
        scenario.controller, shape=shape, kinematics=kinematics))
    vision = _AddVision(builder, hardware, scenario, controller, model,
                        X_WC_believed, more_X_WC_believed)
    # One array for every fit, so that they share one cached model index.
    fit_normals_O = _fit_normals(scenario, model)
    compensator, localiser, rectifier = _AddTouch(
        builder, hardware, scenario, model, fit_normals_O, kinematics)
    builder.Connect(vision.GetOutputPort("X_WO"),
                    rectifier.get_X_WO_vision_input_port())
    vision_valid = vision.GetOutputPort("valid")
    if scenario.tracking.enabled:
        # The camera runs in every phase; the rectifier (the touch-only
        # baseline) still sees vision only in its open phases, as without
        # tracking.
        gate = builder.AddNamedSystem("rectifier_vision_gate", PhaseGate(
            1, scenario.vision.open_phases))
        builder.Connect(vision_valid, gate.GetInputPort("input"))
        builder.Connect(controller.get_phase_output_port(),
                        gate.GetInputPort("phase"))
        vision_valid = gate.GetOutputPort("output")
    builder.Connect(vision_valid, rectifier.get_vision_valid_input_port())
    if scenario.rectifier.vision_prior:
        builder.Connect(vision.get_covariance_output_port(),
                        rectifier.get_vision_covariance_input_port())
    builder.Connect(compensator.get_wrenches_output_port(),
                    controller.get_wrenches_input_port())
    builder.Connect(controller.get_tare_output_port(),
                    compensator.get_tare_input_port())
    builder.Connect(controller.get_probing_output_port(),
                    rectifier.get_probing_input_port())
    builder.Connect(hardware.GetOutputPort("hand_arm.measured_state"),
                    controller.get_plant_state_input_port())
    builder.Connect(controller.get_desired_state_output_port(),
                    hardware.GetInputPort("hand_arm.desired_state"))
    logger = _AddLogger(builder, hardware, handles, vision, localiser,
                        rectifier, controller, scenario)
    tracking = (_AddTracking(builder, hardware, scenario, vision,
                             localiser, compensator, controller, kinematics,
                             model, fit_normals_O, X_WC_believed)
                if scenario.tracking.enabled else None)
    # The controller acts on the rectifier's estimate, or on the fusion
    # filter's when the scenario says so.
    estimate = (tracking.filter if tracking is not None
                and scenario.tracking.drives_controller else rectifier)
    builder.Connect(estimate.get_X_WO_output_port(),
                    controller.get_X_WO_estimate_input_port())
    builder.Connect(estimate.get_valid_output_port(),
                    controller.get_estimate_valid_input_port())
    builder.Connect(estimate.get_X_PO_output_port(),
                    controller.get_X_PO_estimate_input_port())
    if scenario.disturbance.enabled:
        _AddDisturbance(builder, hardware, scenario, handles, controller,
                        tracking)
    if meshcat is not None:
        _AddVisualization(builder, hardware, handles, localiser, rectifier,
                          scenario, meshcat, X_WC_believed, X_BO)
    camera_config = scenario.cameras[scenario.vision.camera]
    return FusionStationHandles(
        hardware=handles, vision=vision, localiser=localiser,
        rectifier=rectifier, controller=controller, logger=logger,
        vision_model=model,
        vision_model_description=_VISION_MODEL_DESCRIPTIONS[
            scenario.vision.model.source].format(views=scenario.vision.model.views),
        X_BO=X_BO, X_WC_true=camera_X_WC(camera_config),
        X_WC_calibrated=calibration.X_WC, X_WC_believed=X_WC_believed,
        calibration=calibration,
        p_W_target=np.asarray(scenario.controller.p_W_target, float),
        tracking=tracking, arm_calibration=arm_calibration)


@dataclasses.dataclass
class TrackingHandles:
    """The tracking part of the pipeline (``scenario.tracking.enabled``).

    Attributes:
        filter: the fusion filter (its ``X_WO`` is the station's fused
            estimate, exported as ``tracking.X_WO``).
        tracker: the ICP tracker feeding it, predicting from its estimate.
        vision_filter, vision_tracker: the same filter without the contact
            fits and the tracker predicting from it (vision alone: the
            vision-only baseline).
        logger: samples both (and the push) beside the TrialLogger.
        disturbance: the push, when the scenario has one.
    """

    filter: PoseTrackingFilter
    tracker: VisionTracker
    vision_filter: PoseTrackingFilter
    vision_tracker: VisionTracker
    logger: TrackingLogger
    disturbance: PushDisturbance | None = None


def _AddTracker(builder, hardware, scenario, vision, model, kinematics,
                X_WC_believed, name):
    camera_config = scenario.cameras[scenario.vision.camera]
    config = scenario.tracking
    # The robot finds its own pixels from its visual model, its kinematic
    # model at the encoders' angles and its believed camera pose.
    tracker = builder.AddNamedSystem(name, VisionTracker(
        model_points_O=model.points_O, model_normals_O=model.normals_O,
        intrinsics=CameraIntrinsics.from_config(camera_config),
        X_WC=X_WC_believed, period=1.0 / scenario.rates.camera_hz,
        kinematics=kinematics, self_filter=config.self_filter,
        config=config.tracker, depth_noise=scenario.sensor_noise.depth,
        seed=_seed(scenario, "tracker_depth")))
    builder.Connect(builder.GetSubsystemByName("camera_gate")
                    .get_depth_image_output_port(),
                    tracker.get_depth_image_input_port())
    builder.Connect(hardware.GetOutputPort("hand_arm.measured_state"),
                    tracker.get_measured_state_input_port())
    builder.Connect(vision.get_result_output_port(),
                    tracker.get_recognition_input_port())
    return tracker


def _AddFilter(builder, hardware, scenario, localiser, compensator,
               controller, kinematics, model, fit_normals_O, X_WC_believed,
               tracker, name, use_contacts):
    """A fusion filter fed by ``tracker`` (which then predicts from it)."""
    fusion = builder.AddNamedSystem(name, PoseTrackingFilter(
        config=scenario.tracking, model_points_O=model.points_O,
        model_normals_O=fit_normals_O, kinematics=kinematics,
        X_WC=X_WC_believed,
        calibration_sigma=(scenario.vision.calibration_sigma_rad,
                           scenario.vision.calibration_sigma_m),
        period=1.0 / scenario.rates.tactile_hz,
        rectifier_options=_rectifier_options(scenario, model),
        support_z_W=(scenario.rectifier.support_z_W
                     if scenario.rectifier.support_plane else None),
        use_contacts=use_contacts,
        model_sigmas_O=(model.sigmas_O if scenario.rectifier.model_errors
                        else None),
        vision_period=1.0 / scenario.rates.camera_hz))
    for source, sink in (("X_WO", "vision_X_WO"),
                         ("covariance", "vision_covariance"),
                         ("valid", "vision_valid"), ("stamp", "vision_stamp"),
                         ("recognised", "vision_recognised")):
        builder.Connect(tracker.GetOutputPort(source),
                        fusion.GetInputPort(sink))
    for port in ("p_PC", "n_PC", "valid", "fingertip_p_PT", "X_WP"):
        builder.Connect(localiser.GetOutputPort(port), fusion.GetInputPort(port))
    builder.Connect(compensator.get_wrenches_output_port(),
                    fusion.GetInputPort("wrenches"))
    builder.Connect(hardware.GetOutputPort("hand_arm.measured_state"),
                    fusion.GetInputPort("measured_state"))
    builder.Connect(controller.get_phase_output_port(),
                    fusion.GetInputPort("phase"))
    builder.Connect(fusion.get_X_WO_output_port(),
                    tracker.get_X_WO_prediction_input_port())
    builder.Connect(fusion.get_valid_output_port(),
                    tracker.get_prediction_valid_input_port())
    return fusion


def _AddTracking(builder, hardware, scenario, vision, localiser,
                 compensator, controller, kinematics, model, fit_normals_O,
                 X_WC_believed):
    """The fusion filter and its tracker, the vision-only filter and its
    tracker beside them, and their logger."""
    chains = {}
    for name, use_contacts in (("tracking", True), ("vision_only", False)):
        tracker = _AddTracker(builder, hardware, scenario, vision, model,
                              kinematics, X_WC_believed, f"{name}_tracker")
        chains[name] = tracker, _AddFilter(
            builder, hardware, scenario, localiser, compensator, controller,
            kinematics, model, fit_normals_O, X_WC_believed, tracker,
            f"{name}_filter", use_contacts)
    (tracker, fusion), (vision_tracker, vision_filter) = (
        chains["tracking"], chains["vision_only"])
    logger = builder.AddNamedSystem("tracking_logger", TrackingLogger(
        period=1.0 / scenario.rates.tactile_hz))
    for source, sink in ((fusion.get_X_WO_output_port(), "X_WO_filter"),
                         (fusion.get_valid_output_port(), "filter_valid"),
                         (vision_filter.get_X_WO_output_port(), "X_WO_vision"),
                         (vision_filter.get_valid_output_port(), "vision_valid"),
                         (fusion.get_slipping_output_port(), "slipping")):
        builder.Connect(source, logger.GetInputPort(sink))
    return TrackingHandles(filter=fusion, tracker=tracker,
                           vision_filter=vision_filter,
                           vision_tracker=vision_tracker, logger=logger)


def _AddDisturbance(builder, hardware, scenario, handles, controller,
                    tracking):
    """The world's push on the object, timed by the controller's phase."""
    push = builder.AddNamedSystem("disturbance", PushDisturbance(
        handles.object_body.index(), scenario.disturbance))
    builder.Connect(controller.get_phase_output_port(),
                    push.get_phase_input_port())
    builder.Connect(push.get_spatial_forces_output_port(),
                    hardware.GetInputPort("plant.applied_spatial_force"))
    if tracking is not None:
        builder.Connect(push.get_active_output_port(),
                        tracking.logger.GetInputPort("pushing"))
        tracking.disturbance = push


_EXPORTS = {
    "vision": ("X_WO", "valid", "status"),
    "localiser": ("p_PC", "n_PC", "p_WC", "valid"),
    "rectifier": ("X_WO", "X_PO", "status", "distances", "solve_time",
                  "X_WO_vision_carried"),
    "controller": ("phase", "status", "done"),
    "compensator": ("wrenches",),
}
# Exported names that differ from "<system>.<port>".
_EXPORT_PREFIX = {"localiser": "contacts", "tracking_filter": "tracking"}


def MakeFusionStation(scenario: Scenario, meshcat: Meshcat | None = None
                      ) -> tuple[Diagram, FusionStationHandles]:
    """The closed-loop station of ``scenario``: the hardware and the
    pipeline joined.

    Returns:
        ``(diagram, handles)``. The diagram exports the hardware's ports
        and ``vision.X_WO``, ``vision.valid``, ``vision.status``,
        ``contacts.p_PC``, ``contacts.n_PC``, ``contacts.p_WC``,
        ``contacts.valid``, ``rectifier.X_WO``, ``rectifier.X_PO``,
        ``rectifier.status``, ``rectifier.distances``,
        ``rectifier.solve_time``, ``rectifier.X_WO_vision_carried``,
        ``controller.phase``, ``controller.status``, ``controller.done``,
        ``compensator.wrenches`` (the contact wrenches the robot believes).

    Raises:
        fusion_systems.vision.calibration.CalibrationError: if the
            checkerboard is not in view.
    """
    hardware = MakeFusionHardware(scenario, meshcat)
    context = hardware.CreateDefaultContext()
    hardware.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    calibration = CalibrateCamera(
        hardware, scenario.cameras[scenario.vision.camera], context=context)
    more_calibrations = {name: CalibrateCamera(hardware, scenario.cameras[name],
                                               context=context)
                         for name in scenario.vision.more_cameras}
    builder = DiagramBuilder()
    builder.AddSystem(hardware)
    handles = AddFusionPipeline(builder, hardware, scenario,
                                calibration=calibration,
                                more_calibrations=more_calibrations,
                                meshcat=meshcat)
    for i in range(hardware.num_output_ports()):
        port = hardware.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    exports = dict(_EXPORTS)
    if handles.tracking is not None:
        exports["tracking_filter"] = ("X_WO", "X_PO", "covariance", "valid",
                                      "slipping", "status")
    for system, ports in exports.items():
        prefix = _EXPORT_PREFIX.get(system, system)
        for port in ports:
            builder.ExportOutput(
                builder.GetSubsystemByName(system).GetOutputPort(port),
                f"{prefix}.{port}")
    diagram = builder.Build()
    diagram.set_name("fusion_station")
    return diagram, handles
