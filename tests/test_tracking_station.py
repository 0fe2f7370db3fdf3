"""Tracking in the station: off by default (the station is the one without
it), and on, the camera keeps running, the trackers follow the object and
the fusion filter publishes tracking.X_WO."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from fusion_systems.grasping.phases import Phase
from fusion_systems.metrics import transform_error
from fusion_systems.scenario import load_scenario
from fusion_systems.station import MakeFusionStation

TRACKING = ("tracking_filter", "tracking_tracker", "vision_only_filter",
            "rectifier_vision_gate",
            "vision_only_tracker", "tracking_logger", "disturbance")


def _names(diagram):
    return {system.get_name() for system in diagram.GetSystems()}


def test_off_by_default_adds_nothing():
    diagram, handles = MakeFusionStation(load_scenario(scenario_name="Ideal"))
    assert not _names(diagram) & set(TRACKING)
    assert handles.tracking is None
    assert not diagram.HasOutputPort("tracking.X_WO")
    assert not diagram.GetSubsystemByName("hardware").HasInputPort(
        "plant.applied_spatial_force")


@pytest.fixture(scope="module")
def tracked():
    scenario = load_scenario(scenario_name="Ideal", scenario_text=(
        "{tracking: {enabled: true}, disturbance: {enabled: true, "
        "force_W: [0, 5, 0]}}"))
    diagram, handles = MakeFusionStation(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    simulator.AdvanceTo(0.55)
    return diagram, handles, context


def test_the_filter_fuses_the_tracked_camera_frames(tracked):
    diagram, handles, context = tracked
    assert set(TRACKING) <= _names(diagram)
    # The gate is open beyond the observe phase.
    assert diagram.GetOutputPort("controller.phase").Eval(context) == Phase.PREGRASP
    tracker = handles.tracking.tracker
    state = tracker.tracker_state(tracker.GetMyContextFromRoot(context))
    assert state.frames >= 5 and state.valid, state.status
    # It says which frames tracked from a recognition (not the prediction).
    recognised = tracker.get_recognised_output_port().Eval(
        tracker.GetMyContextFromRoot(context))[0]
    assert recognised == float(state.status.endswith("(from recognition)"))
    assert diagram.GetOutputPort("tracking.valid").Eval(context)[0] == 1.0
    covariance = diagram.GetOutputPort("tracking.covariance").Eval(context)
    assert np.all(np.isfinite(covariance))
    plant = handles.plant
    X_WO_true = plant.EvalBodyPoseInWorld(
        plant.GetMyContextFromRoot(context), handles.object_body) @ handles.X_BO
    vision = diagram.GetOutputPort("vision.X_WO").Eval(context)
    fused = diagram.GetOutputPort("tracking.X_WO").Eval(context)
    # Through the 3 cm, 2 degree calibration error vision is 4-5 cm off;
    # the table the can stands on tells the filter most of the camera's
    # error (its calibration error is part of the filter's state).
    assert transform_error(vision, X_WO_true)[0] > 0.03
    assert transform_error(fused, X_WO_true)[0] < 0.01


def test_the_push_waits_for_its_phase(tracked):
    diagram, handles, context = tracked
    push = diagram.GetSubsystemByName("disturbance")
    # Timed from the transport phase, which has not begun.
    forces = push.get_spatial_forces_output_port().Eval(
        push.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(forces[0].F_Bq_W.translational(), 0.0)


def test_push_is_timed_from_the_start_of_its_phase():
    from pydrake.multibody.tree import BodyIndex
    from fusion_systems.systems.disturbance import PushDisturbance
    from fusion_systems.tracking.config import DisturbanceConfig
    push = PushDisturbance(BodyIndex(3), DisturbanceConfig(
        enabled=True, phase="transport", start_after=0.3, duration=0.2,
        force_W=[0.0, 8.0, 0.0], torque_W=[0.0, 0.0, 1.0]))
    simulator = Simulator(push)
    context = simulator.get_mutable_context()
    push.get_phase_input_port().FixValue(context, Phase.LIFT)
    simulator.AdvanceTo(0.2)
    push.get_phase_input_port().FixValue(context, Phase.TRANSPORT)
    on = []
    for t in (0.45, 0.55, 0.65, 0.75):
        simulator.AdvanceTo(t)
        (force,) = push.get_spatial_forces_output_port().Eval(context)
        assert force.body_index == BodyIndex(3)
        on.append(force.F_Bq_W.rotational()[2] == 1.0)
        assert force.F_Bq_W.translational()[1] == (8.0 if on[-1] else 0.0)
    # The transport began at 0.2 s: the push is on from 0.5 s to 0.7 s.
    assert on == [False, True, True, False]


def _estimate_source(diagram):
    """The system whose X_WO the controller acts on."""
    controller = diagram.GetSubsystemByName("controller")
    port = controller.get_X_WO_estimate_input_port()
    source, _ = diagram.connection_map()[(controller, port.get_index())]
    return source.get_name()


@pytest.mark.parametrize("text, source", [
    ("{}", "rectifier"),
    ("{tracking: {enabled: true}}", "rectifier"),
    ("{tracking: {enabled: true, drives_controller: true}}", "tracking_filter")])
def test_the_chosen_estimate_drives_the_controller(text, source):
    diagram, _ = MakeFusionStation(load_scenario(scenario_name="Ideal",
                                                 scenario_text=text))
    assert _estimate_source(diagram) == source


@pytest.mark.parametrize("model_errors", [False, True])
def test_the_filter_s_fits_weigh_the_model_s_own_errors_with_the_switch(
        model_errors):
    """rectifier.model_errors reaches the fusion filter's MAP contact fits
    as it reaches the rectifier's: each acquired sample's own error."""
    scenario = load_scenario(scenario_name="Push", scenario_text=(
        f"{{rectifier: {{model_errors: {str(model_errors).lower()}}}}}"))
    diagram, _ = MakeFusionStation(scenario)
    sigmas = diagram.GetSubsystemByName("tracking_filter")._sigmas_O
    assert (sigmas is not None) == model_errors
    if model_errors:
        rectifier = diagram.GetSubsystemByName("rectifier")
        np.testing.assert_array_equal(sigmas, rectifier._sigmas_O)
