"""The typed scenario of a simulated grasp, and its YAML loader.

The shape follows Drake's ``examples/hardware_sim``: a :class:`Scenario`
dataclass whose fields are Drake's own configs (``MultibodyPlantConfig``,
``CameraConfig``, ``VisualizationConfig``, ``SimulatorConfig``) beside ours,
loaded with ``yaml_load_typed`` so an unknown key is an error. A file holds
named scenarios (``scenarios/default.scenarios.yaml``); ``--scenario_text``
overrides are merged on top.

Some of our option records are frozen dataclasses (``RectifierOptions``) or
use postponed annotations, which ``yaml_load_typed`` cannot fill in; their
scenario fields use a YAML mirror made from the record's own fields
(:func:`yaml_mirror`) and :func:`to_record` turns a mirror into the record,
so the record's validation runs when the scenario loads.
"""

import dataclasses
import functools
import math
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common import RandomGenerator
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from fusion_systems import objects as catalogue
from fusion_systems.contact_sensing.noise import FingertipSensorConfig
from fusion_systems.hand import TIP_RADIUS
from fusion_systems.paths import SCENARIOS_DIR, ycb_mesh_path
from fusion_systems.pose_fitting import RectifierOptions
from fusion_systems.systems.contact_localiser import ContactLocaliserConfig
from fusion_systems.systems.grasp_controller import GraspControllerConfig
from fusion_systems.vision.camera import kinect_camera_config
from fusion_systems.vision.depth_noise import DepthNoiseConfig
from fusion_systems.vision.recognition import RecognitionOptions

DEFAULT_SCENARIO_FILE = SCENARIOS_DIR / "default.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Default"


@functools.cache
def yaml_mirror(record: type, exclude: tuple[str, ...] = ()) -> type:
    """A mutable dataclass with ``record``'s init fields (less ``exclude``,
    which the station sets), their annotations resolved, for
    ``yaml_load_typed`` (which needs real types and setattr).
    """
    hints = typing.get_type_hints(record)
    fields = []
    for field in dataclasses.fields(record):
        if not field.init or field.name in exclude:
            continue
        hint = hints[field.name]
        if _is_tuple(hint):  # YAML has sequences; to_record makes tuples
            hint = typing.List[float]
            default = dataclasses.field(
                default_factory=functools.partial(list, field.default))
        elif field.default is not dataclasses.MISSING:
            default = dataclasses.field(default=field.default)
        else:
            default = dataclasses.field(default_factory=field.default_factory)
        fields.append((field.name, hint, default))
    mirror = dataclasses.make_dataclass(f"{record.__name__}Yaml", fields)
    mirror.__doc__ = f"The YAML form of ``{record.__qualname__}``."
    mirror.__module__ = __name__
    mirror.record = record
    return mirror


def _is_tuple(hint) -> bool:
    return hint is tuple or typing.get_origin(hint) is tuple


def to_record(mirror, **excluded):
    """The record (e.g. ``RectifierOptions``) a :func:`yaml_mirror` stands for,
    with the ``excluded`` fields given; the record's own validation raises
    ValueError on bad values."""
    record = type(mirror).record
    hints = typing.get_type_hints(record)
    values = {name: tuple(value) if _is_tuple(hints[name]) else value
              for name, value in dataclasses.asdict(mirror).items()}
    return record(**values, **excluded)


def _mirror_default(record: type, exclude: tuple[str, ...] = (),
                    **overrides):
    return dataclasses.field(
        default_factory=lambda: yaml_mirror(record, exclude)(**overrides))


@dataclasses.dataclass
class ObjectConfig:
    """The graspable object and where it starts."""

    # A name from fusion_systems.objects.OBJECT_NAMES: "can" (the 330 ml
    # soda can) or a YCB id such as "003_cracker_box" (needs ../shared/data).
    name: str = "can"

    # The object's initial pose X_WO (frame O at the centre of its base).
    # Distributions (e.g. !UniformVector) are sampled from the scenario's
    # random_seed.
    X_WO: Transform = dataclasses.field(
        default_factory=lambda: Transform(RigidTransform([0.5, 0.0, 0.0])))


@dataclasses.dataclass
class CalibrationErrorConfig:
    """An error injected into the camera calibration found from the
    checkerboard (``vision.calibration.inject_calibration_error``): the
    believed camera centre moves by ``translation_m`` in a random direction
    and its orientation turns by ``rotation_deg`` about a random axis
    through the centre, both drawn from the scenario's seed.
    """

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

    def sample(self, seed: int) -> tuple[float, float]:
        """(translation in m, rotation in rad) for the trial with ``seed``."""
        generator = np.random.default_rng([seed, 1])

        def size(fixed, size_range, name, range_name):
            if not size_range:
                if not fixed >= 0:
                    raise ValueError(
                        f"calibration_error.{name} must be >= 0, got {fixed}")
                return fixed
            if len(size_range) != 2 or not 0 <= size_range[0] <= size_range[1]:
                raise ValueError(
                    f"calibration_error.{range_name} must be [min, max] with "
                    f"0 <= min <= max, got {size_range}")
            return float(generator.uniform(*size_range))

        return (size(self.translation_m, self.translation_range_m,
                     "translation_m", "translation_range_m"),
                math.radians(size(self.rotation_deg, self.rotation_range_deg,
                                  "rotation_deg", "rotation_range_deg")))


@dataclasses.dataclass
class EstimatorRates:
    """How often the estimators run."""

    # The rectifier and contact localisation (Hz).
    tactile_hz: float = 100.0

    # The camera and the vision estimator (Hz).
    camera_hz: float = 10.0


@dataclasses.dataclass
class RectifierConfig:
    """The PoseRectifier."""

    # False gives the vision-only baseline (the rectifier never fits).
    enabled: bool = True

    # rectify_pose's method: "fast" or "paper".
    method: str = "fast"

    # The object stands on the table (z = 0 in W) when a grasp begins: the
    # first fit of each grasp puts the model's lowest point on it, fixing
    # the height that side contacts leave free.
    support_plane: bool = True

    # rectify_pose's options; the fingers not in contact are obstacles the
    # size of the fingertips.
    options: yaml_mirror(RectifierOptions) = _mirror_default(
        RectifierOptions, obstacle_radius=TIP_RADIUS)


@dataclasses.dataclass
class VisionModelConfig:
    """Where the vision estimator's object model comes from."""

    # "reference_views": acquired in simulation from reference views of the
    # object at a known pose (as the paper acquires it with the camera);
    # "database": read from the model database file below.
    source: str = "reference_views"

    # The model database (fusion-models) when source is "database".
    database: str = ""


@dataclasses.dataclass
class SensorNoiseConfig:
    """Sensor noise. Its random draws are seeded by the scenario's seed."""

    # The fingertip force/torque sensors (default: an ATI Nano17's noise and
    # resolution), sampled at the tactile rate: the localiser reads them at
    # 100 Hz, and each sample costs a few ms of Python.
    fingertip: yaml_mirror(FingertipSensorConfig, ("seed",)) = \
        _mirror_default(FingertipSensorConfig, ("seed",), period=0.01)

    # The depth camera (default: a Kinect v1).
    depth: yaml_mirror(DepthNoiseConfig) = _mirror_default(DepthNoiseConfig)


@dataclasses.dataclass
class ContactSensingConfig:
    """Contact localisation from the fingertip wrenches (its rate is
    ``rates.tactile_hz``)."""

    # Contact localiser options: min_force (N), friction_coefficient.
    localiser: yaml_mirror(ContactLocaliserConfig, ("period",)) = \
        _mirror_default(ContactLocaliserConfig, ("period",))


@dataclasses.dataclass
class SuccessCriteria:
    """When a placement counts as a success (on the object's true pose)."""

    # The object's +z may tilt at most this far from vertical (deg).
    max_tilt_deg: float = 10.0

    # Its base centre must be this close to the target point in xy (m).
    max_distance_m: float = 0.01


@dataclasses.dataclass
class Scenario:
    """The YAML format of one simulated grasp-and-place trial."""

    # Seeds every random element: the object pose, the calibration error,
    # the sensor noise. Equal seeds give equal trials.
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

    # The RGB-D camera (Drake's CameraConfig): a Kinect-like camera beside
    # the arm's base looking down at the table.
    camera: CameraConfig = dataclasses.field(
        default_factory=lambda: kinect_camera_config(name="camera0", fps=10.0))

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

    # Contact localisation.
    contact_sensing: ContactSensingConfig = dataclasses.field(
        default_factory=ContactSensingConfig)

    # Estimator rates.
    rates: EstimatorRates = dataclasses.field(default_factory=EstimatorRates)

    # The pose rectifier.
    rectifier: RectifierConfig = dataclasses.field(
        default_factory=RectifierConfig)

    # The grasp controller (it grasps object.name), including the place
    # target p_W_target.
    controller: yaml_mirror(GraspControllerConfig, ("object_name",)) = \
        _mirror_default(GraspControllerConfig, ("object_name",))

    # The vision estimator's recognition (SIFT, RANSAC, ICP); its seed is
    # the scenario's.
    recognition: yaml_mirror(RecognitionOptions, ("seed",)) = \
        _mirror_default(RecognitionOptions, ("seed",))

    # The vision estimator's object model.
    vision_model: VisionModelConfig = dataclasses.field(
        default_factory=VisionModelConfig)

    # What counts as a successful placement.
    success: SuccessCriteria = dataclasses.field(
        default_factory=SuccessCriteria)

    def sample_X_WO(self) -> RigidTransform:
        """The object's initial pose, sampled from the seed."""
        return self.object.X_WO.Sample(RandomGenerator(self.random_seed))

    def sample_calibration_error(self) -> tuple[float, float]:
        """(translation m, rotation rad) of the injected calibration error,
        sampled from the seed."""
        return self.calibration_error.sample(self.random_seed)


def _validate(scenario: Scenario) -> None:
    name = scenario.object.name
    if name != "can" and name in catalogue.OBJECT_MASSES:
        ycb_mesh_path(name)  # a YCB scan: raises naming the missing mesh
    if name not in catalogue.OBJECT_NAMES:
        raise ValueError(
            f"object.name must be one of {catalogue.OBJECT_NAMES}, got {name!r}")
    if scenario.rectifier.method not in ("fast", "paper"):
        raise ValueError("rectifier.method must be 'fast' or 'paper', got "
                         f"{scenario.rectifier.method!r}")
    if scenario.vision_model.source not in ("reference_views", "database"):
        raise ValueError(
            "vision_model.source must be 'reference_views' or 'database', "
            f"got {scenario.vision_model.source!r}")
    if (scenario.vision_model.source == "database"
            and not Path(scenario.vision_model.database).is_file()):
        raise ValueError("vision_model.database must name an existing model "
                         f"database, got {scenario.vision_model.database!r}")
    for name in ("tactile_hz", "camera_hz"):
        if not getattr(scenario.rates, name) > 0:
            raise ValueError(f"rates.{name} must be positive, got "
                             f"{getattr(scenario.rates, name)!r}")
    if not scenario.simulation_duration > 0:
        raise ValueError("simulation_duration must be positive, got "
                         f"{scenario.simulation_duration!r}")
    # The records' own checks (RectifierOptions, FingertipSensorConfig).
    to_record(scenario.rectifier.options)
    to_record(scenario.controller, object_name=scenario.object.name)
    to_record(scenario.recognition, seed=scenario.random_seed)
    to_record(scenario.sensor_noise.fingertip, seed=scenario.random_seed)
    to_record(scenario.sensor_noise.depth)
    to_record(scenario.contact_sensing.localiser,
              period=1.0 / scenario.rates.tactile_hz)
    scenario.sample_calibration_error()
    scenario.sample_X_WO()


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
        FileNotFoundError: a missing file or object mesh.
    """
    filename = Path(DEFAULT_SCENARIO_FILE if filename is None else filename)
    scenario_name = DEFAULT_SCENARIO_NAME if scenario_name is None else scenario_name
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
    _validate(scenario)
    return scenario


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
