"""The typed scenario of a simulated grasp, and its YAML loader.

The shape follows Drake's ``examples/hardware_sim``: a :class:`Scenario`
dataclass whose fields are Drake's own configs (``MultibodyPlantConfig``,
``ModelDirective``, ``CameraConfig``, ``VisualizationConfig``,
``SimulatorConfig``) beside ours, each a plain dataclass that lives beside the
code it configures and checks itself; loaded with ``yaml_load_typed`` so an
unknown key is an error. A file holds named scenarios
(``scenarios/default.scenarios.yaml``); ``--scenario_text`` overrides are
merged on top. This module imports no System.
"""

import dataclasses
import math
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (AddModel, AddWeld, ModelDirective,
                                       ModelDirectives)
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from fusion_systems import hand
from fusion_systems import objects as catalogue
from fusion_systems.contact_sensing.configs import (ArmCalibrationConfig,
                                                    ContactLocaliserConfig,
                                                    JointEncoderConfig,
                                                    KinematicErrorConfig,
                                                    WrenchCompensationConfig)
from fusion_systems.contact_sensing.noise import FingertipSensorConfig
from fusion_systems.grasping.phases import GraspControllerConfig, Phase
from fusion_systems.paths import SCENARIOS_DIR
from fusion_systems.pose_fitting import METHODS, RectifierOptions
from fusion_systems.tracking.config import DisturbanceConfig, TrackingConfig
from fusion_systems.vision.camera import kinect_camera_config
from fusion_systems.vision.config import (AcquisitionConfig, ColourNoiseConfig,
                                          DepthNoiseConfig, RecognitionOptions)

DEFAULT_SCENARIO_FILE = SCENARIOS_DIR / "default.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Default"
VISION_MODEL_SOURCES = ("acquired", "database", "reference_views")


def _weld(parent: str, child: str, X_PC: RigidTransform) -> ModelDirective:
    return ModelDirective(add_weld=AddWeld(parent=parent, child=child,
                                           X_PC=Transform(X_PC)))


def _model(name: str, url: str) -> ModelDirective:
    return ModelDirective(add_model=AddModel(name=name, file=url))


def default_directives(object_name: str = "can") -> list[ModelDirective]:
    """The scene: the table, the checkerboard and the hand-arm welded to the
    world, and the object (a free body) named ``object_name``."""
    return [
        _model("table", catalogue.TABLE_SDF_URL),
        _weld("world", "table::table", catalogue.X_WTable),
        _model("checkerboard", catalogue.CHECKERBOARD_SDF_URL),
        _weld("world", "checkerboard::checkerboard",
              catalogue.CHECKERBOARD.X_WBoard),
        _model("hand_arm", hand.HAND_ARM_URL),
        _weld("world", f"hand_arm::{hand.BASE_BODY}", RigidTransform()),
        _model(object_name, catalogue.object_sdf_url(object_name)),
    ]


@dataclasses.dataclass
class ObjectConfig:
    """The graspable object and where it starts."""

    # The model instance (added by a directive) of the object to grasp, a
    # name from fusion_systems.objects.OBJECT_NAMES: "can" (the 330 ml soda
    # can) or a YCB id such as "003_cracker_box".
    name: str = "can"

    # The object's initial pose X_WO (frame O at the centre of its base).
    # Distributions (e.g. !UniformVector) are drawn by the diagram's
    # SetRandomContext from the scenario's random_seed.
    X_WO: Transform = dataclasses.field(
        default_factory=lambda: Transform(RigidTransform([0.5, 0.0, 0.0])))


@dataclasses.dataclass
class CalibrationErrorConfig:
    """An error injected into the camera calibration found from the
    checkerboard: the believed camera centre moves by ``translation_m`` in a
    random direction and turns by ``rotation_deg`` about a random axis, both
    drawn from the scenario's seed."""

    # Size of the translation error (m).
    translation_m: float = 0.0

    # Size of the rotation error (deg).
    rotation_deg: float = 0.0

    # When given as [min, max], the size is drawn uniformly from the range
    # (from the seed) and the fixed size above is ignored.
    translation_range_m: typing.List[float] = dataclasses.field(
        default_factory=list)
    rotation_range_deg: typing.List[float] = dataclasses.field(
        default_factory=list)

    def __post_init__(self):
        for name, fixed, size_range in (
                ("translation", self.translation_m, self.translation_range_m),
                ("rotation", self.rotation_deg, self.rotation_range_deg)):
            unit = "m" if name == "translation" else "deg"
            if not fixed >= 0:
                raise ValueError(f"calibration_error.{name}_{unit} must be "
                                 f">= 0, got {fixed}")
            if size_range and (len(size_range) != 2
                               or not 0 <= size_range[0] <= size_range[1]):
                raise ValueError(
                    f"calibration_error.{name}_range_{unit} must be [min, max]"
                    f" with 0 <= min <= max, got {size_range}")

    def sample(self, seed: int) -> tuple[float, float]:
        """(translation in m, rotation in rad) for the trial with ``seed``."""
        generator = np.random.default_rng([seed, 1])

        def size(fixed, size_range):
            return float(generator.uniform(*size_range)) if size_range else fixed

        return (size(self.translation_m, self.translation_range_m),
                math.radians(size(self.rotation_deg, self.rotation_range_deg)))


@dataclasses.dataclass
class EstimatorRates:
    """How often the estimators run."""

    # The rectifier and contact localisation (Hz).
    tactile_hz: float = 100.0

    # The camera and the vision estimator (Hz).
    camera_hz: float = 10.0

    def __post_init__(self):
        for name in ("tactile_hz", "camera_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"rates.{name} must be positive, got "
                                 f"{getattr(self, name)!r}")


@dataclasses.dataclass
class RectifierConfig:
    """The PoseRectifier."""

    # False gives the vision-only baseline (the rectifier never fits).
    enabled: bool = True

    # rectify_pose's method: "fast" or "paper".
    method: str = "fast"

    # The object stands upright on the table when a grasp begins: the first
    # fit of each grasp puts the model's lowest point on the table, fixing
    # the height that side contacts leave free.
    support_plane: bool = True

    # The table top's height in W as the robot believes it (m); the true top
    # is z = 0.
    support_z_W: float = 0.0

    # How well the robot knows that height and the table's level: the first
    # fit of a grasp, stood on the table, then holds the height and tilt to
    # these in every later fit of the grasp (the table found by touching it
    # through the arm's kinematic model: about its 0.5 mm and its 0.3 deg
    # joint-zero errors, `kinematic_error`).
    support_sigma_m: float = 0.0005
    support_sigma_deg: float = 0.5

    # Fuse the vision estimate's covariance as the fit's prior (a MAP fit of
    # vision and touch); False fits the contacts alone from the vision pose
    # (the paper's rectifier).
    vision_prior: bool = True

    # Weigh each contact by its model sample's own error as well, as the
    # acquisition knows it (ObjectModel.sigmas_O: the depth noise where the
    # camera saw the sample, AcquisitionConfig.unseen_sigma_m where it did
    # not), in the fits with a vision prior; needs a model that carries
    # them (an acquired one). False: the samples are taken as the surface.
    model_errors: bool = False

    # Weigh the contact-normal term by the acquired model's own normal error
    # as well (AcquisitionConfig.normal_sigma_deg, measured on objects the
    # sweeps do not simulate), in every fit of the rectifier and the
    # tracking filter; needs a camera-acquired model. False: the model's
    # normals are taken as the surface's.
    model_normal_errors: bool = False

    # The model normals the fits use (their tangent planes and the
    # contact-normal term), in the rectifier and the tracking filter: 0, the
    # model's own (an acquired model's: PCA over 20 voxel samples, about 3
    # mm, where the voxels' steps turn them); K >= 3, re-estimated by PCA
    # over each sample's K nearest samples (fusion_systems.pose_fitting
    # .model_index.estimate_normals). A thumb opposing three fingers sees
    # the can's slide along the approach through the normals alone (a
    # normal off by d rad moves the fitted axis R d along it), so their
    # noise is the fit's error there. 80 is the K whose re-estimated normals
    # are nearest the true surface's on the objects the sweeps do not
    # simulate (`benchmarks/acquisition_error.py --normal-neighbours K`:
    # their median angle 8.4 deg, against 10.6 deg for the model's own);
    # README, "The fits' normals over 80 samples", has what it does in the
    # closed loop.
    normal_neighbours: int = 0

    # rectify_pose's options; the fingers not in contact are obstacles the
    # size of the fingertips.
    options: RectifierOptions = dataclasses.field(
        default_factory=lambda: RectifierOptions(obstacle_radius=hand.TIP_RADIUS))

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"rectifier.method must be one of {METHODS}, "
                             f"got {self.method!r}")
        neighbours = self.normal_neighbours
        if (isinstance(neighbours, bool) or not isinstance(neighbours, int)
                or not (neighbours == 0 or neighbours >= 3)):
            raise ValueError("rectifier.normal_neighbours must be 0 (the "
                             "model's own normals) or an int >= 3, got "
                             f"{self.normal_neighbours!r}")


@dataclasses.dataclass
class VisionModelConfig:
    """Where the object model of the vision estimator, the grasp planner and
    the rectifier comes from."""

    # "acquired": acquired with the camera before the trial, from `views`
    # views of the object alone on the table at `X_WO_acquisition` (the
    # paper's "previously acquired" model; frame O is the acquisition's);
    # "database": read from the model database file below;
    # "reference_views": an ORACLE, rendered from the exact mesh at its
    # true pose (the simulator's own truth).
    source: str = "acquired"

    # The model database (fusion-models) when source is "database"; when
    # source is "acquired" and this is set, the acquired model is also
    # stored there.
    database: str = ""

    # "acquired": how many views (1: the paper's single view; K > 1: the
    # camera carried around the object, its hand-eye calibration error the
    # same in every view).
    views: int = 1

    # "acquired": the object's true pose at acquisition (simulator only).
    X_WO_acquisition: Transform = dataclasses.field(
        default_factory=lambda: Transform(RigidTransform([0.5, 0.0, 0.0])))

    # "acquired": the acquisition's options (``acquisition.acquire_model``).
    acquisition: AcquisitionConfig = dataclasses.field(
        default_factory=AcquisitionConfig)

    def __post_init__(self):
        if self.source not in VISION_MODEL_SOURCES:
            raise ValueError(f"vision.model.source must be one of "
                             f"{VISION_MODEL_SOURCES}, got {self.source!r}")
        if not (isinstance(self.views, int) and self.views >= 1):
            raise ValueError(
                f"vision.model.views must be an int >= 1, got {self.views!r}")
        if not self.X_WO_acquisition.IsDeterministic():
            raise ValueError("vision.model.X_WO_acquisition must be a fixed "
                             "pose")


@dataclasses.dataclass
class VisionConfig:
    """The vision estimator."""

    # The camera (a key of Scenario.cameras) the estimator reads.
    camera: str = "camera0"

    # More cameras (keys of Scenario.cameras) the estimator reads beside
    # `camera`: each is calibrated from the checkerboard with its own
    # injected error (of the same size), adds one view to an acquired
    # model, and the poses recognised in every camera's image are fused by
    # their covariances.
    more_cameras: typing.List[str] = dataclasses.field(default_factory=list)

    # The controller phases in which the camera's frames are processed:
    # the controller plans the grasp from what it observed, so later frames
    # would cost ~0.2 s each for nothing.
    open_phases: typing.List[str] = dataclasses.field(
        default_factory=lambda: [Phase.OBSERVE.value])

    # Recognition (SIFT, RANSAC, ICP); its seed is the scenario's.
    recognition: RecognitionOptions = dataclasses.field(
        default_factory=RecognitionOptions)

    # The object model.
    model: VisionModelConfig = dataclasses.field(
        default_factory=VisionModelConfig)

    # How well the robot believes its camera calibration is known: the
    # standard deviation of its error per axis (m, rad), which the vision
    # covariance adds. Bimbo et al. report calibration errors "in the range
    # of centimetres" (Section III): 2 cm and 2 degrees.
    calibration_sigma_m: float = 0.02
    calibration_sigma_rad: float = math.radians(2.0)

    def __post_init__(self):
        for phase in self.open_phases:
            if phase not in tuple(Phase):
                raise ValueError(f"vision.open_phases: {phase!r} is not a "
                                 f"phase; phases are {[p.value for p in Phase]}")
        equalised = self.model.acquisition.equalise_brightness
        if (self.model.source == "acquired"
                and equalised != self.recognition.equalise_brightness):
            raise ValueError(
                "vision.model.acquisition.equalise_brightness "
                f"({equalised}) must equal vision.recognition."
                f"equalise_brightness ({self.recognition.equalise_brightness}):"
                " recognition matches the model's SIFT features")


@dataclasses.dataclass
class SensorNoiseConfig:
    """Sensor noise. Its random draws are seeded by the scenario's seed."""

    # The fingertip force/torque sensors (default: an ATI Nano17's noise and
    # resolution), sampled at the tactile rate.
    fingertip: FingertipSensorConfig = dataclasses.field(
        default_factory=lambda: FingertipSensorConfig(period=0.01))

    # The depth camera (default: a Kinect v1).
    depth: DepthNoiseConfig = dataclasses.field(
        default_factory=DepthNoiseConfig)

    # The colour camera's shot/read noise and blur (ColourNoiseConfig: a
    # webcam-class SOC sensor), in acquisition and recognition; null (the
    # default) keeps the renderer's noiseless colour.
    colour: typing.Optional[ColourNoiseConfig] = None


@dataclasses.dataclass
class SuccessCriteria:
    """When a placement counts as a success (on the object's true pose)."""

    # The object's +z may tilt at most this far from vertical (deg).
    max_tilt_deg: float = 10.0

    # Its base centre must be this close to the target point in xy (m):
    # the paper's real result, 5 mm.
    max_distance_m: float = 0.005


@dataclasses.dataclass
class Scenario:
    """The YAML format of one simulated grasp-and-place trial."""

    # Seeds every random element: the object pose, the calibration error,
    # the sensors' noise, bias and calibration, the kinematic model's errors
    # (each from its own stream). Equal seeds give equal trials.
    random_seed: int = 0

    # Simulated time (s); the run stops earlier once the controller is done.
    simulation_duration: float = 20.0

    # Simulator configuration (Drake's).
    simulator_config: SimulatorConfig = dataclasses.field(
        default_factory=lambda: SimulatorConfig(
            max_step_size=1e-3, target_realtime_rate=0.0))

    # Plant configuration (Drake's): 1 ms discrete steps, point contact.
    plant_config: MultibodyPlantConfig = dataclasses.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=1e-3, contact_model="point",
            discrete_contact_approximation="lagged"))

    # The scene as Drake model directives: the table, the checkerboard and
    # the hand-arm welded to the world, and the object (package://
    # fusion_systems/... URLs resolve to models/).
    directives: typing.List[ModelDirective] = dataclasses.field(
        default_factory=default_directives)

    # The RGB-D cameras (Drake's CameraConfig) by name; the key names the
    # camera (its ports are "<name>.rgb_image", ...). Default: a Kinect-like
    # camera beside the arm's base looking down at the table.
    cameras: typing.Mapping[str, CameraConfig] = dataclasses.field(
        default_factory=lambda: {
            "camera0": kinect_camera_config(name="camera0", fps=10.0)})

    # Meshcat visualisation (Drake's), used when a Meshcat is given; the
    # ghosts of the estimates publish at the same period.
    visualization: VisualizationConfig = dataclasses.field(
        default_factory=lambda: VisualizationConfig(publish_period=1 / 32,
                                                    publish_contacts=True,
                                                    publish_inertia=False,
                                                    publish_proximity=False))

    # The object and its initial pose.
    object: ObjectConfig = dataclasses.field(default_factory=ObjectConfig)

    # The error injected into the checkerboard calibration of the camera.
    calibration_error: CalibrationErrorConfig = dataclasses.field(
        default_factory=CalibrationErrorConfig)

    # Sensor noise.
    sensor_noise: SensorNoiseConfig = dataclasses.field(
        default_factory=SensorNoiseConfig)

    # The robot's compensation of the raw F/T readings: its model of each
    # tip's weight, and the tare taken while it observes (hand in free
    # space).
    wrench_compensation: WrenchCompensationConfig = dataclasses.field(
        default_factory=WrenchCompensationConfig)

    # The hand-arm's joint encoders, which the controller, the compensation
    # and the contact localiser read.
    joint_encoders: JointEncoderConfig = dataclasses.field(
        default_factory=JointEncoderConfig)

    # How the robot's kinematic model differs from the real hand-arm.
    kinematic_error: KinematicErrorConfig = dataclasses.field(
        default_factory=KinematicErrorConfig)

    # The arm's joint zeros calibrated against the camera before the trial
    # (the checkerboard on the hand); off by default.
    arm_calibration: ArmCalibrationConfig = dataclasses.field(
        default_factory=ArmCalibrationConfig)

    # Contact localisation from the compensated wrenches through the
    # robot's kinematic model, with its own fingertip model (its period is
    # the tactile rate's).
    contact_localiser: ContactLocaliserConfig = dataclasses.field(
        default_factory=ContactLocaliserConfig)

    # Estimator rates.
    rates: EstimatorRates = dataclasses.field(default_factory=EstimatorRates)

    # The vision estimator: its camera, when it looks, recognition, model.
    vision: VisionConfig = dataclasses.field(default_factory=VisionConfig)

    # The pose rectifier.
    rectifier: RectifierConfig = dataclasses.field(
        default_factory=RectifierConfig)

    # The grasp controller (it grasps object.name), including the place
    # target p_W_target.
    controller: GraspControllerConfig = dataclasses.field(
        default_factory=GraspControllerConfig)

    # What counts as a successful placement.
    success: SuccessCriteria = dataclasses.field(
        default_factory=SuccessCriteria)

    # Tracking through manipulation (the camera on in every phase, the ICP
    # tracker, the fusion filter); off by default.
    tracking: TrackingConfig = dataclasses.field(
        default_factory=TrackingConfig)

    # An external push on the object (the world's, for the simulator only).
    disturbance: DisturbanceConfig = dataclasses.field(
        default_factory=DisturbanceConfig)

    def sample_calibration_error(self) -> tuple[float, float]:
        """(translation m, rotation rad) of the injected calibration error,
        sampled from the seed."""
        return self.calibration_error.sample(self.random_seed)


def _directive_models(directives) -> list[str]:
    return [d.add_model.name for d in directives if d.add_model is not None]


def _check_configs(config, path: str) -> None:
    """Runs every nested config's own check: ``yaml_load_typed`` sets the
    fields after construction, so ``__post_init__`` saw only defaults."""
    if not dataclasses.is_dataclass(config):
        return
    for field in dataclasses.fields(config):
        _check_configs(getattr(config, field.name), f"{path}{field.name}.")
    if hasattr(config, "__post_init__"):
        try:
            config.__post_init__()
        except ValueError as error:
            raise ValueError(f"{path.rstrip('.') or 'scenario'}: {error}") from error


def _validate(scenario: Scenario) -> None:
    _check_configs(scenario, "")
    name = scenario.object.name
    if name not in catalogue.SIMULATED_OBJECT_NAMES:
        raise ValueError(f"object.name must be one of "
                         f"{catalogue.SIMULATED_OBJECT_NAMES}, got {name!r}")
    if name not in _directive_models(scenario.directives):
        raise ValueError(
            f"object.name {name!r} names no model of the directives (they add "
            f"{_directive_models(scenario.directives)})")
    if scenario.controller.object_name != name:
        raise ValueError(
            f"controller.object_name {scenario.controller.object_name!r} must "
            f"be object.name {name!r}")
    if scenario.vision.camera not in scenario.cameras:
        raise ValueError(f"vision.camera {scenario.vision.camera!r} is not a "
                         f"camera; cameras are {list(scenario.cameras)}")
    for name in scenario.vision.more_cameras:
        if name not in scenario.cameras or name == scenario.vision.camera:
            raise ValueError(f"vision.more_cameras: {name!r} is not a camera "
                             f"other than vision.camera; cameras are "
                             f"{list(scenario.cameras)}")
    model = scenario.vision.model
    if model.source == "database" and not Path(model.database).is_file():
        raise ValueError("vision.model.database must name an existing model "
                         f"database, got {model.database!r}")
    if not scenario.simulation_duration > 0:
        raise ValueError("simulation_duration must be positive, got "
                         f"{scenario.simulation_duration!r}")


def _adopt_names(scenario: Scenario) -> None:
    """Each camera takes its key as its name; the controller grasps the
    scenario's object."""
    for key, camera in scenario.cameras.items():
        camera.name = key
    scenario.controller.object_name = scenario.object.name


def load_scenario(filename: str | Path | None = None,
                  scenario_name: str | None = None,
                  scenario_text: str = "") -> Scenario:
    """Loads a scenario as ``hardware_sim`` does, then checks it.

    Args:
        filename: a ``*.scenarios.yaml`` file of named scenarios (default:
            ``scenarios/default.scenarios.yaml``).
        scenario_name: the scenario in it (default: ``"Default"``).
        scenario_text: YAML merged on top, e.g. ``"{random_seed: 3}"``.

    Returns:
        The scenario.

    Raises:
        ValueError: an unknown key or a value of the wrong type (naming the
            file, the scenario and the key), a value out of range, or a
            missing scenario or unknown object.
        FileNotFoundError: a missing file.
    """
    filename = Path(DEFAULT_SCENARIO_FILE if filename is None else filename)
    scenario_name = (DEFAULT_SCENARIO_NAME if scenario_name is None
                     else scenario_name)
    if not filename.is_file():
        raise FileNotFoundError(f"scenario file {filename} not found")
    names = scenario_names(filename)
    if scenario_name not in names:
        raise ValueError(f"scenario_name {scenario_name!r} is not in "
                         f"{filename}; it holds {names}")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(filename),
                                   child_name=scenario_name,
                                   defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(
            f"{filename}, scenario {scenario_name!r}: {error}") from error
    if scenario_text.strip():
        try:
            scenario = yaml_load_typed(schema=Scenario, data=scenario_text,
                                       defaults=scenario)
        except (RuntimeError, ValueError, TypeError) as error:
            raise ValueError(f"scenario_text: {error}") from error
    _adopt_names(scenario)
    _validate(scenario)
    return scenario


def with_object(scenario: Scenario, name: str) -> Scenario:
    """A copy of ``scenario`` grasping the catalogue object ``name`` at the
    same initial pose: its object directive, ``object.name`` and the
    controller's object replaced."""
    catalogue.object_sdf_url(name)  # raises naming the simulated objects
    copy = yaml_load_typed(schema=Scenario, data=yaml_dump_typed(scenario),
                           defaults=Scenario())
    old = copy.object.name
    copy.directives = [
        _model(name, catalogue.object_sdf_url(name))
        if d.add_model is not None and d.add_model.name == old else d
        for d in copy.directives]
    copy.object.name = copy.controller.object_name = name
    _validate(copy)
    return copy


def _turned_rpy(transform: Transform, yaw_deg: float, what: str) -> None:
    """Adds ``yaw_deg`` to the yaw of ``transform``'s !Rpy rotation (fixed
    or a distribution): a turn about W's z, as Rpy is R_z R_y R_x."""
    value = transform.rotation.value
    if not hasattr(value, "deg"):
        raise ValueError(f"{what} must be an !Rpy rotation to be turned, "
                         f"got {value!r}")
    turn = np.array([0.0, 0.0, yaw_deg])
    if isinstance(value.deg, (np.ndarray, list)):
        value.deg = np.asarray(value.deg, float) + turn
    elif isinstance(getattr(value.deg, "min", None), np.ndarray):
        value.deg.min = value.deg.min + turn
        value.deg.max = value.deg.max + turn
    else:
        raise ValueError(f"{what}: cannot turn an Rpy of {value.deg!r}")


def with_heading(scenario: Scenario, yaw_deg: float) -> Scenario:
    """A copy of ``scenario`` with the object's initial heading and its
    acquisition pose both turned by ``yaw_deg`` about W's z (the camera
    still sees the object's acquired side, as in the original)."""
    copy = yaml_load_typed(schema=Scenario, data=yaml_dump_typed(scenario),
                           defaults=Scenario())
    _turned_rpy(copy.object.X_WO, yaw_deg, "object.X_WO")
    _turned_rpy(copy.vision.model.X_WO_acquisition, yaw_deg,
                "vision.model.X_WO_acquisition")
    _validate(copy)
    return copy


def model_directives(scenario: Scenario) -> ModelDirectives:
    """The scenario's directives as ``ProcessModelDirectives`` takes them."""
    return ModelDirectives(directives=scenario.directives)


class _TagBlindLoader(yaml.SafeLoader):
    """Reads a scenarios file's structure, ignoring Drake's tags (!Rpy)."""


_TagBlindLoader.add_multi_constructor(
    "!", lambda loader, suffix, node: None)


def scenario_names(filename: str | Path) -> list[str]:
    """The names of the scenarios in a scenarios file (keys starting with
    ``.`` hold shared YAML anchors, not scenarios)."""
    with open(filename) as f:
        document = yaml.load(f, Loader=_TagBlindLoader) or {}
    if not isinstance(document, dict):
        raise ValueError(f"{filename}: expected a mapping of named scenarios")
    return [name for name in document if not str(name).startswith(".")]
