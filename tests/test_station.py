"""The station smoke tests, as Drake's hardware_sim tests do: the `Defaults`
and `OneOfEverything` scenarios build and simulate about 0.1 s; the ports
are exported, the calibration comes from the checkerboard, and the injected
calibration error is what the vision estimate suffers from."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from conftest import needs_shared_data
from fusion_systems.metrics import pose_error
from fusion_systems.scenario import load_scenario
from fusion_systems.station import (MakeFusionHardware, MakeFusionStation,
                                    hardware_handles)

DURATION = 0.1
EXPORTED = ("camera0.rgb_image", "camera0.depth_image", "vision.X_WO",
            "vision.valid", "vision.status", "sensors.raw_wrenches",
            "hand_arm.measured_state", "compensator.wrenches",
            "contacts.p_WC", "contacts.valid", "rectifier.X_WO",
            "rectifier.X_PO", "rectifier.status", "rectifier.distances",
            "rectifier.solve_time", "controller.phase", "controller.status",
            "controller.done", "plant.body_poses", "plant.contact_results")


def _simulate(scenario, meshcat=None):
    diagram, handles = MakeFusionStation(scenario, meshcat)
    simulator = Simulator(diagram)
    diagram.SetRandomContext(simulator.get_mutable_context(),
                             RandomGenerator(scenario.random_seed))
    simulator.AdvanceTo(DURATION)
    return diagram, handles, simulator.get_context()


@pytest.fixture(scope="module", params=[
    "Defaults", "OneOfEverything",
    pytest.param("YcbSoupCan", marks=needs_shared_data)])
def run(request):
    scenario = load_scenario(scenario_name=request.param)
    return (request.param, scenario) + _simulate(scenario)


def test_scenario_runs(run):
    name, scenario, diagram, handles, context = run
    assert context.get_time() == pytest.approx(DURATION)
    for port in EXPORTED:
        assert diagram.HasOutputPort(port), port
    # The first camera frame gave a vision estimate that the rectifier
    # passes through (no contact yet) and the controller observes.
    assert diagram.GetOutputPort("vision.valid").Eval(context)[0] == 1.0
    assert diagram.GetOutputPort("vision.status").Eval(context) == "ok"
    status = diagram.GetOutputPort("rectifier.status").Eval(context)
    assert status.startswith("vision pass-through: 0 valid contact"), status
    assert diagram.GetOutputPort("controller.phase").Eval(context) in (
        "observe", "pregrasp")
    assert np.all(diagram.GetOutputPort("contacts.valid").Eval(context) == 0)
    # The logger sampled at the tactile rate.
    log = handles.logger.log()
    assert len(log.time) == pytest.approx(
        DURATION * scenario.rates.tactile_hz + 1, abs=1)


def test_calibration_from_the_checkerboard(run):
    name, scenario, diagram, handles, context = run
    calibrated = pose_error(handles.X_WC_calibrated, handles.X_WC_true)
    assert calibrated["translation_mm"] < 5.0
    assert calibrated["rotation_deg"] < 0.5
    injected_m, injected_rad = scenario.sample_calibration_error()
    believed = pose_error(handles.X_WC_believed, handles.X_WC_calibrated)
    assert believed["translation_mm"] == pytest.approx(1e3 * injected_m,
                                                       abs=1e-6)
    assert believed["rotation_deg"] == pytest.approx(
        np.degrees(injected_rad), abs=1e-6)


def test_vision_error_follows_the_calibration_error(run):
    name, scenario, diagram, handles, context = run
    plant = handles.plant
    X_WO_true = plant.EvalBodyPoseInWorld(
        plant.GetMyContextFromRoot(context), handles.object_body) @ handles.X_BO
    error = pose_error(diagram.GetOutputPort("vision.X_WO").Eval(context),
                       X_WO_true)
    if name == "Defaults":  # a calibrated camera: vision is good
        assert error["translation_mm"] < 10.0
    else:  # 2-4 cm of injected calibration error
        assert error["translation_mm"] > 10.0


def test_diagram_source_names_the_systems(run):
    diagram = run[2]
    dot = diagram.GetGraphvizString(max_depth=2)
    for name in ("hardware", "vision", "sensors", "encoders", "compensator",
                 "localiser", "rectifier", "controller", "camera_gate", "plant",
                 "rgbd_sensor_camera0"):
        assert name in dot


def test_hardware_alone_exports_the_world():
    """The hardware diagram, without estimators: every camera of the map,
    the sensors and the hand-arm's ports, and the object drawn from the
    scenario's distribution by SetRandomContext."""
    scenario = load_scenario(scenario_name="Sweep", scenario_text=(
        "{cameras: {camera1: {X_PB: {translation: [0.5, 0.6, 0.6], "
        "rotation: !Rpy {deg: [-130, 0, 180]}}}}}"))
    hardware = MakeFusionHardware(scenario)
    for port in ("camera0.rgb_image", "camera1.depth_image",
                 "sensors.raw_wrenches", "hand_arm.measured_state",
                 "plant.body_poses"):
        assert hardware.HasOutputPort(port), port
    assert hardware.HasInputPort("hand_arm.desired_state")
    handles = hardware_handles(hardware, scenario)
    assert sorted(handles.cameras) == ["camera0", "camera1"]

    def object_pose(seed):
        context = hardware.CreateDefaultContext()
        hardware.SetRandomContext(context, RandomGenerator(seed))
        return handles.plant.EvalBodyPoseInWorld(
            handles.plant.GetMyContextFromRoot(context), handles.object_body)

    a, b, c = object_pose(4), object_pose(4), object_pose(5)
    np.testing.assert_array_equal(a.GetAsMatrix4(), b.GetAsMatrix4())
    assert not np.allclose(a.translation(), c.translation())
    for X in (a, c):  # inside the Sweep's 6 x 6 cm square, upright
        assert abs(X.translation()[0] - 0.5) <= 0.03 + 1e-9
        assert abs(X.translation()[1]) <= 0.03 + 1e-9
        assert X.rotation().col(2)[2] == pytest.approx(1.0)


def test_meshcat_shows_estimates_and_records():
    meshcat = Meshcat(MeshcatParams(port=0))
    scenario = load_scenario(scenario_name="Default")
    meshcat.StartRecording(set_visualizations_while_recording=False)
    _simulate(scenario, meshcat)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    for path in ("vision_estimate", "fused_estimate", "contacts/0/normal",
                 "point_cloud"):
        assert meshcat.HasPath(f"/fusion/{path}"), path
    # One self-contained page holding the scene and its animation.
    html = meshcat.StaticHtml()
    assert html.startswith("<!DOCTYPE html>") and len(html) > 100_000


def test_acquired_model_is_what_the_estimators_use():
    """With vision.model.source acquired, the station acquires the object
    from one view through the believed camera pose before the trial; the
    vision estimator recognises that model, and its frame O is not the
    body's (X_BO comes from the acquisition, for scoring only)."""
    scenario = load_scenario(scenario_name="Default", scenario_text=(
        "{vision: {model: {source: acquired, X_WO_acquisition: "
        "{translation: [0.55, -0.05, 0.0], rotation: !Rpy {deg: [0, 0, 10]}}}}}"))
    diagram, handles, context = _simulate(scenario)
    assert handles.vision_model_description.startswith("acquired")
    assert handles.vision_model.metadata["source"] == "acquired"
    assert not np.allclose(handles.X_BO.GetAsMatrix4(), np.eye(4), atol=1e-3)
    assert diagram.GetOutputPort("vision.valid").Eval(context)[0] == 1.0
    X_WO_true = handles.plant.EvalBodyPoseInWorld(
        handles.plant.GetMyContextFromRoot(context),
        handles.object_body) @ handles.X_BO
    error = pose_error(diagram.GetOutputPort("vision.X_WO").Eval(context),
                       X_WO_true)
    # The 3 cm / 2 degree calibration error, not a wrong object or side.
    assert 5.0 < error["translation_mm"] < 60.0, error


@pytest.mark.parametrize("switch", ["model_errors", "model_normal_errors"])
def test_model_errors_need_a_model_that_carries_them(switch):
    """rectifier.model_errors and model_normal_errors weigh the contacts by
    the acquired model's own errors; the reference-view oracle has none,
    and says so."""
    scenario = load_scenario(scenario_name="Ideal",
                             scenario_text=f"{{rectifier: {{{switch}: true}}}}")
    with pytest.raises(ValueError, match=f"{switch}.*reference_views"):
        MakeFusionStation(scenario)


def test_model_normal_errors_give_the_fits_the_acquisitions_normal_error():
    """With the switch, the rectifier's (and the tracking filter's) options
    carry the acquisition's measured normal error; without it, the
    scenario's options as they are."""
    from types import SimpleNamespace

    from fusion_systems.station import _rectifier_options
    from fusion_systems.vision.config import AcquisitionConfig

    acquired = SimpleNamespace(name="can", sigmas_O=np.full(3, 1e-3))
    scenario = load_scenario(scenario_name="Default")
    assert _rectifier_options(scenario, acquired) is scenario.rectifier.options
    scenario = load_scenario(scenario_name="Default",
                             scenario_text="{rectifier: {model_normal_errors: true}}")
    options = _rectifier_options(scenario, acquired)
    assert options.model_normal_sigma == pytest.approx(
        np.radians(AcquisitionConfig().normal_sigma_deg))
    assert options.normal_weight == scenario.rectifier.options.normal_weight


def test_normal_neighbours_give_the_fits_re_estimated_normals():
    """rectifier.normal_neighbours: 0 hands the fits the model's own
    normals; K re-estimates them over K samples, oriented as the model's."""
    from types import SimpleNamespace

    from fusion_systems.objects import object_surface_points
    from fusion_systems.station import _fit_normals

    points, normals = object_surface_points("can", 3000)
    model = SimpleNamespace(points_O=points, normals_O=normals)
    assert _fit_normals(load_scenario(scenario_name="Default"), model) is normals
    fitted = _fit_normals(load_scenario(
        scenario_name="Default",
        scenario_text="{rectifier: {normal_neighbours: 80}}"), model)
    assert fitted.shape == normals.shape
    assert not np.allclose(fitted, normals)
    assert np.all(np.einsum("ij,ij->i", fitted, normals) > 0)
