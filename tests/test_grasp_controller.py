"""The GraspController: its state machine alone, then a full grasp (slow)."""

import importlib.util
import sys

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from fusion_systems import hand
from fusion_systems.grasping import HandArmKinematics
from fusion_systems.paths import SCENARIOS_DIR
from fusion_systems.grasping.phases import PLACE_PLANS, GraspControllerConfig, Phase
from fusion_systems.systems.grasp_controller import GraspController

FAST = dict(observe_time=0.02, pregrasp_duration=0.05, approach_duration=0.05,
            close_duration=0.1, release_duration=0.05, retreat_duration=0.05,
            squeeze_duration=0.05, lift_duration=0.05,
            # The fed-back arm tracks perfectly: integral action would only
            # wind up on these fast motions and move the palm off the plan.
            arm_integral_gain=0.0)
Q_HOME = np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS])


def _run(controller, *, X_WO=None, valid=None, wrenches=None, until=1.0, on_phase=None,
         on_tick=None):
    """Runs the controller with fixed inputs and a perfectly tracking arm
    (its desired state fed back as the plant state); returns the phases seen,
    the status at the end and the controller's context. ``on_phase(phases,
    context)`` is called whenever the phase changes (to change inputs),
    ``on_tick(phase, context)`` after every control period."""
    builder = DiagramBuilder()
    builder.AddSystem(controller)
    builder.Connect(controller.get_desired_state_output_port(),
                    controller.get_plant_state_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = controller.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if X_WO is not None:
        controller.get_X_WO_estimate_input_port().FixValue(context, AbstractValue.Make(X_WO))
    if valid is not None:
        controller.get_estimate_valid_input_port().FixValue(context, [valid])
    controller.get_wrenches_input_port().FixValue(
        context, np.zeros(24) if wrenches is None else wrenches)
    phases = []
    while context.get_time() < until:
        simulator.AdvanceTo(context.get_time() + controller.config.period)
        phase = controller.get_phase_output_port().Eval(context)
        if not phases or phases[-1] != phase:
            phases.append(phase)
            if on_phase is not None:
                on_phase(phases, context)
        if on_tick is not None:
            on_tick(phase, context)
    return phases, controller.get_status_output_port().Eval(context), context


def _wrenches(fingers, force=1.0):
    w = np.zeros((4, 6))
    for f in fingers:
        w[hand.FINGER_NAMES.index(f), 5] = force
    return w.ravel()


def test_ports_have_no_direct_feedthrough():
    controller = GraspController()
    assert not controller.HasAnyDirectFeedthrough()
    assert controller.get_desired_state_output_port().size() == 32
    assert controller.get_wrenches_input_port().size() == 24


def test_observe_holds_home_without_a_valid_estimate():
    for kwargs in (dict(), dict(X_WO=RigidTransform([0.5, 0, 0]), valid=0.0)):
        controller = GraspController()
        phases, status, context = _run(controller, until=0.5, **kwargs)
        assert phases == ["observe"]
        assert "valid" in status
        x_d = controller.get_desired_state_output_port().Eval(context)
        np.testing.assert_allclose(x_d[:16], Q_HOME, atol=1e-9)
        np.testing.assert_allclose(x_d[16:], 0.0, atol=1e-12)


def test_valid_estimate_starts_the_pregrasp():
    controller = GraspController(GraspControllerConfig(observe_time=0.1))
    phases, _, context = _run(controller, X_WO=RigidTransform([0.5, 0, 0]), valid=1.0,
                              until=0.5)
    assert phases == ["observe", "pregrasp"]
    x_d = controller.get_desired_state_output_port().Eval(context)
    assert np.abs(x_d[:4] - Q_HOME[:4]).max() > 0.01       # the arm is moving
    assert np.abs(x_d[20:]).max() == 0.0                    # the hand stays open


def test_closure_without_contacts_retries_then_fails():
    controller = GraspController(GraspControllerConfig(max_retries=2, **FAST))
    phases, status, context = _run(controller, X_WO=RigidTransform([0.5, 0, 0]), until=2.0)
    assert controller.get_done_output_port().Eval(context)[0] == 1.0
    assert phases[:4] == ["observe", "pregrasp", "approach", "close"]
    assert phases.count("reopen") == 2 and phases.count("close") == 3
    assert phases[-1] == "failed" and "after 2 retries" in status


def test_one_contact_is_not_a_grasp():
    controller = GraspController(GraspControllerConfig(max_retries=1, **FAST))
    phases, status, _ = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                             wrenches=_wrenches(["thumb"]), until=0.6)
    assert "reopen" in phases and "squeeze" not in phases
    # The retry names the contact it found.
    assert "['thumb']" in status or phases[-1] == "failed"


def test_thumb_and_a_finger_squeeze_and_lift():
    controller = GraspController(GraspControllerConfig(**FAST))
    phases, status, _ = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                             wrenches=_wrenches(["thumb", "middle"]), until=0.6)
    assert phases[:7] == ["observe", "pregrasp", "approach", "close", "squeeze", "lift",
                          "transport"], status


def _squeeze_with_estimate_jump(p_jump_W, *, revert_on_reopen=False):
    """A thumb+middle grasp of a can estimated at (0.5, 0, 0) whose estimate
    moves by p_jump_W once the squeeze begins (touch corrects it); with
    revert_on_reopen the input falls back to the first estimate (as vision
    would) while the hand reopens. Returns the phases, the status and the
    palm poses the arm closed at."""
    controller = GraspController(GraspControllerConfig(max_regrasps=2, **FAST))
    X_WO = RigidTransform([0.5, 0, 0])
    X_WO_touch = RigidTransform(np.add([0.5, 0, 0], p_jump_W))
    kin = HandArmKinematics()
    closed_at = []

    def on_phase(phases, context):
        port = controller.get_X_WO_estimate_input_port()
        if phases[-1] == "squeeze":
            port.FixValue(context, AbstractValue.Make(X_WO_touch))
        elif phases[-1] == "reopen" and revert_on_reopen:
            port.FixValue(context, AbstractValue.Make(X_WO))
        elif phases[-1] == "close":
            q = controller.get_desired_state_output_port().Eval(context)[:16]
            closed_at.append(kin.palm_pose(q))

    phases, status, _ = _run(controller, X_WO=X_WO, wrenches=_wrenches(["thumb", "middle"]),
                             until=1.2, on_phase=on_phase)
    return phases, status, closed_at


@pytest.mark.parametrize("revert_on_reopen", [False, True])
def test_estimate_far_from_the_planned_grasp_regrasps_from_it(revert_on_reopen):
    jump = np.array([0.0, 0.015, 0.0])      # touch: 15 mm off the planned grasp
    phases, status, closed_at = _squeeze_with_estimate_jump(
        jump, revert_on_reopen=revert_on_reopen)
    assert phases[:9] == ["observe", "pregrasp", "approach", "close", "squeeze", "reopen",
                          "approach", "close", "squeeze"], status
    assert phases.count("reopen") == 1 and "lift" in phases, phases
    # The second closure is planned from the estimate latched at the re-grasp,
    # even when the input falls back to the old one while the hand is open.
    assert len(closed_at) == 2
    p_PO_first = closed_at[0].inverse().multiply(np.array([0.5, 0, 0]))
    p_PO_second = closed_at[1].inverse().multiply(np.add([0.5, 0, 0], jump))
    np.testing.assert_allclose(p_PO_second, p_PO_first, atol=2e-3)


def test_estimate_near_the_planned_grasp_goes_on_to_lift():
    phases, status, closed_at = _squeeze_with_estimate_jump([0.0, 0.002, 0.0])
    assert phases[:6] == ["observe", "pregrasp", "approach", "close", "squeeze", "lift"], status
    assert "reopen" not in phases and len(closed_at) == 1


def _set_down_at(place_from_latest, p_shift_P, R_shift_P=RotationMatrix()):
    """Where a thumb+middle grasp of a can estimated at (0.5, 0, 0) is
    planned to lower the object's origin to (W), the estimate in the palm
    frame having moved by ``p_shift_P`` and turned by ``R_shift_P`` once
    transport began (the object moved in the hand while carried), and
    where the estimate at transport's start would have put it; and the
    status of the lowering."""
    controller = GraspController(GraspControllerConfig(
        transport_duration=0.1, place_duration=0.1,
        place_from_latest=place_from_latest, **FAST))
    kin = HandArmKinematics()
    X_PO, lowered, status = [], [], []

    def on_phase(phases, context):
        q = controller.get_desired_state_output_port().Eval(context)[:16]
        if phases[-1] == "transport":
            X_PO.append(kin.palm_pose(q).inverse() @ RigidTransform([0.5, 0, 0]))
            controller.get_X_PO_estimate_input_port().FixValue(
                context, AbstractValue.Make(RigidTransform(
                    R_shift_P @ X_PO[0].rotation(), X_PO[0].translation() + p_shift_P)))
        elif phases[-1] == "place":
            status.append(controller.get_status_output_port().Eval(context))
            lowering = controller.memory(context).arm_traj
            q[:len(hand.ARM_JOINTS)] = lowering.value(lowering.end_time()).ravel()
            lowered.append(kin.palm_pose(q))

    phases, last, _ = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                           wrenches=_wrenches(["thumb", "middle"]), until=1.0,
                           on_phase=on_phase)
    assert "place" in phases, (phases, last)
    return (lowered[0].multiply(X_PO[0].translation() + p_shift_P),
            lowered[0].multiply(X_PO[0].translation()), status[0])


def test_motion_in_the_hand_while_carried_moves_the_placement_only_if_asked():
    shift_P = np.array([0.01, 0.0, 0.0])    # mostly horizontal in W
    target, _, _ = _set_down_at(False, np.zeros(3))
    # Off (the default): the object is lowered as planned when transport
    # began, so it lands where it has moved to, 10 mm from the target.
    moved, as_planned, status = _set_down_at(False, shift_P)
    np.testing.assert_allclose(as_planned, target, atol=1e-4)
    assert np.linalg.norm((moved - target)[:2]) > 9e-3
    assert status.endswith(PLACE_PLANS[0]), status
    # On: the lowering is planned from the estimate it has then, so the
    # moved object is set down on the target.
    moved, _, status = _set_down_at(True, shift_P)
    np.testing.assert_allclose(moved[:2], target[:2], atol=5e-4)
    assert status.endswith(PLACE_PLANS[1]), status


def test_an_object_turned_past_what_the_arm_can_set_upright_is_set_down_where_it_is():
    # Moved 10 mm and tipped 60 degrees in the hand: the 4-DoF arm cannot
    # stand it upright, so the lowering takes the estimate's position with
    # the orientation planned at transport's start, and says so.
    shift_P = np.array([0.01, 0.0, 0.0])
    target, _, _ = _set_down_at(False, np.zeros(3))
    moved, _, status = _set_down_at(True, shift_P,
                                    RotationMatrix.MakeXRotation(np.radians(60)))
    np.testing.assert_allclose(moved[:2], target[:2], atol=5e-4)
    assert status.endswith(PLACE_PLANS[2]), status


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="close_duration"):
        GraspControllerConfig(close_duration=-1.0)
    with pytest.raises(ValueError, match="p_W_target"):
        GraspControllerConfig(p_W_target=(0.1, 0.2))
    for fingers in (["thumb"], ["index", "index"], ["pinky"]):
        with pytest.raises(ValueError, match="regrip_fingers"):
            GraspControllerConfig(regrip_fingers=fingers)


def test_regrip_lets_go_one_finger_at_a_time_then_carries_on():
    """Once lifted, each named finger opens and closes again in turn while
    the thumb and the others keep their grip; then transport. The object is
    rigid here: a finger feels it while its MCP is at least as closed as
    when the re-grip began."""
    controller = GraspController(GraspControllerConfig(
        regrip_fingers=["index", "ring"], regrip_duration=0.1,
        regrip_settle=0.1, **FAST))
    mcp = {f: hand.ALL_JOINTS.index(f"{f}_mcp") for f in hand.FINGER_NAMES}
    closures, touch_at = [], {}

    def on_tick(phase, context):
        if phase != "regrip":
            return
        q = controller.get_desired_state_output_port().Eval(context)[:16]
        if not touch_at:
            touch_at.update({f: q[j] - 1e-3 for f, j in mcp.items()})
        closures.append({f: touch_at[f] - q[j] for f, j in mcp.items()})
        controller.get_wrenches_input_port().FixValue(context, _wrenches(
            [f for f in hand.FINGER_NAMES if q[mcp[f]] >= touch_at[f]]))

    phases, status, _ = _run(
        controller, X_WO=RigidTransform([0.5, 0, 0]),
        wrenches=_wrenches(hand.FINGER_NAMES), until=2.0, on_tick=on_tick)
    assert phases[:8] == ["observe", "pregrasp", "approach", "close", "squeeze",
                          "lift", "regrip", "transport"], status
    opened = {f: max(c[f] for c in closures) for f in hand.FINGER_NAMES}
    # Each re-gripped finger's MCP opens by regrip_opening of its sweep
    # (0.15 x 1.1 rad); the thumb and the middle finger keep their grip.
    assert opened["index"] > 0.1 and opened["ring"] > 0.1, opened
    assert opened["thumb"] < 2e-3 and opened["middle"] < 2e-3, opened
    # One at a time: the ring finger lets go only once the index is back.
    assert max(min(c["index"], c["ring"]) for c in closures) < 2e-3


def _grasp_demo_module():
    spec = importlib.util.spec_from_file_location("grasp_demo", SCENARIOS_DIR / "grasp_demo.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module     # its dataclasses look themselves up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_grasps_lifts_and_places_the_can_upright():
    demo_module = _grasp_demo_module()
    target = (0.45, 0.15, 0.0)
    demo = demo_module.build_grasp_demo(
        object_name="can", X_WO=RigidTransform([0.5, 0.0, 0.0]), sensor_period=5e-3,
        config=GraspControllerConfig(object_name="can", p_W_target=target))
    result = demo_module.run_grasp_demo(demo, max_time=15.0)
    print(result)
    assert result["phase"] == "done", result["status"]
    assert result["max_lift_m"] > 0.10
    assert result["placement_error_mm"] < 10.0
    assert result["tilt_deg"] < 10.0


def test_config_loads_from_yaml_and_is_checked_by_the_controller():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(schema=GraspControllerConfig,
                             data="{grip_force: 4.0, p_W_target: [0.4, 0.1, 0.0]}")
    assert config.grip_force == 4.0 and config.p_W_target == [0.4, 0.1, 0.0]
    with pytest.raises(RuntimeError, match="grip_forse"):
        yaml_load_typed(schema=GraspControllerConfig, data="{grip_forse: 4.0}")
    # yaml_load_typed assigns fields after construction: the controller checks.
    config.max_retries = -1
    with pytest.raises(ValueError, match="max_retries"):
        GraspController(config)


def test_phases_are_one_enum_whose_values_logs_hold():
    controller = GraspController()
    phases, _, _ = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                        valid=1.0, until=0.1)
    assert all(isinstance(p, str) for p in phases)
    assert phases[0] == Phase.OBSERVE == "observe"
    assert {p.value for p in Phase} >= {"observe", "transport", "done",
                                        "failed"}


def test_a_failed_close_replans_from_the_estimate_and_what_was_felt():
    """Only the thumb touched: the retry plans from the rectifier's estimate
    of the moment (here moved by touch during the close, not the one the
    first grasp was planned from), moved along the pinch until the model
    meets the thumb and clears the fingers that swept through."""
    from fusion_systems.grasping.selection import felt_shift

    controller = GraspController(GraspControllerConfig(max_retries=1, **FAST))
    X_WO_vision = RigidTransform([0.5, 0, 0])
    X_WO_fused = RigidTransform([0.5, 0.006, 0])
    seen = {}

    def on_phase(phases, context):
        memory = controller.memory(context)
        if phases[-1] == "close" and "first" not in seen:
            seen["first"] = memory
            controller.get_X_WO_estimate_input_port().FixValue(
                context, AbstractValue.Make(X_WO_fused))
        elif phases[-1] == "reopen" and "reopen" not in seen:
            seen["reopen"] = memory

    _run(controller, X_WO=X_WO_vision, wrenches=_wrenches(["thumb"]),
         until=0.5, on_phase=on_phase)
    first, reopen = seen["first"], seen["reopen"]
    assert "moved" in reopen.status and reopen.latched, reopen.status
    sequencer = controller._sequencer
    X_WP = first.X_WP_plan
    felt = np.full(4, np.nan)
    felt[0] = 1.0 / controller.config.close_duration * controller.config.period
    expected = felt_shift(sequencer._shape, X_WP.inverse() @ X_WO_fused,
                          sequencer._closures, sequencer._p_PT, hand.TIP_RADIUS,
                          felt, np.array([0.0, 1.0, 0.0]), swept_to=1.0)
    # The thumb touched at once: the object is towards the thumb (-y_P).
    assert expected < -0.01
    p_expected = X_WO_fused.translation() + expected * X_WP.rotation().col(1)
    np.testing.assert_allclose(reopen.X_WO.translation(), p_expected, atol=2e-3)


PROBE = dict(FAST, probe_finger="middle", probe_duration=0.3, probe_hold=0.05)


def test_a_probe_touches_before_the_approach_and_reports_what_it_felt():
    # The can's pinch leaves the slide along the approach free: the middle
    # finger curls, the palm advances until it touches (fed here once the
    # palm has come 0.1 s of the way), holds, and the finger opens before
    # the approach; a retry does not probe again.
    controller = GraspController(GraspControllerConfig(max_retries=1, **PROBE))
    probing = []

    def on_tick(phase, context):
        memory = controller.memory(context)
        touch = (memory.probe_stage in ("advance", "hold")
                 and context.get_time() - memory.probe_since > 0.1
                 or memory.probe_stage == "hold")
        controller.get_wrenches_input_port().FixValue(
            context, _wrenches(["middle"] if touch else []))
        probing.append((phase, memory.probe_stage,
                        controller.get_probing_output_port().Eval(context)[0]))

    phases, status, context = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                                   until=2.0, on_tick=on_tick)
    assert phases[:5] == ["observe", "pregrasp", "probe", "approach", "close"], phases
    assert phases.count("probe") == 1 and "reopen" in phases
    probe = controller.memory(context).probe
    assert probe["planned"] and probe["touched"] and probe["finger"] == "middle"
    # It touched part-way: after 0.1 s of a 0.3 s cubic advance.
    assert 0.0 < probe["advance_mm"] < 0.5 * controller.config.pregrasp_distance * 1e3
    # The grasp saw the slide along the approach at under 1 % of one
    # contact; with the probe over 10 times better.
    grasp = controller.memory(context).grasp_choice
    assert grasp["weakest_information"] < 0.01
    assert probe["weakest_information_after"] > 10 * grasp["weakest_information"]
    # The tip touched nearer than predicted: the approach was planned from
    # the estimate moved towards the palm by that much.
    moved = probe["advance_mm"] - probe["predicted_advance_mm"]
    assert probe["estimate_moved_mm"] == pytest.approx(moved, abs=0.01) and moved < -5
    X_WO = controller.memory(context).X_WO
    np.testing.assert_allclose(X_WO.translation(), [0.5 + 1e-3 * moved, 0, 0],
                               atol=1e-4)
    assert {s for _, s, p in probing if p == 1.0} == {"curl", "advance", "hold"}
    assert all(p == 0.0 for phase, _, p in probing if phase != "probe")


def test_a_probe_that_finds_nothing_goes_on_to_the_approach():
    controller = GraspController(GraspControllerConfig(max_retries=0, **PROBE))
    phases, status, context = _run(controller, X_WO=RigidTransform([0.5, 0, 0]),
                                   until=1.5)
    assert phases[:5] == ["observe", "pregrasp", "probe", "approach", "close"], phases
    probe = controller.memory(context).probe
    assert probe["planned"] and not probe["touched"]
    assert probe["advance_mm"] == pytest.approx(
        1e3 * controller.config.pregrasp_distance, abs=1.0)


def test_probe_settings_are_checked():
    with pytest.raises(ValueError, match="probe_finger"):
        GraspControllerConfig(probe_finger="thumb")
    with pytest.raises(ValueError, match="probe_closure"):
        GraspControllerConfig(probe_finger="index", probe_closure=0.0)
