"""The PoseRectifier system alone, with fixed inputs (Drake's custom_test
style): it fits with two or more contacts, passes vision through with fewer
and says why, holds the last valid vision pose, tracks from its own state,
and its outputs come from state (no direct feedthrough)."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from fusion_systems.hand import TIP_RADIUS
from fusion_systems.metrics import transform_error
from fusion_systems.objects import CAN_HEIGHT, CAN_RADIUS, object_surface_points
from fusion_systems.systems.pose_rectifier import PoseRectifier

N_FINGERS = 4
PERIOD = 0.01
# The palm somewhere in W, the can held in front of it.
X_WP = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.4, 0.1, 0.3])
X_PO_TRUE = RigidTransform(RollPitchYaw(0.1, 1.4, -0.2), [0.06, 0.0, -0.05])
# The vision estimate: 8 mm and 3 degrees off.
X_PO_VISION = X_PO_TRUE @ RigidTransform(RollPitchYaw(0.0, 0.05, 0.02),
                                         [0.004, -0.006, 0.003])


def _contacts_P():
    """Four contacts on the can's side at different heights, in P."""
    angles = np.array([0.0, 2.2, 4.1, 1.0])
    heights = np.array([0.02, 0.09, 0.05, 0.07])
    p_OC = np.column_stack([CAN_RADIUS * np.cos(angles),
                            CAN_RADIUS * np.sin(angles), heights])
    # Normals out of the fingertip into the object: inward on the can.
    n_OC = -np.column_stack([np.cos(angles), np.sin(angles), np.zeros(4)])
    p_PC = X_PO_TRUE.multiply(p_OC.T).T
    n_PC = (X_PO_TRUE.rotation().matrix() @ n_OC.T).T
    return p_PC, n_PC


@pytest.fixture(scope="module")
def model():
    return object_surface_points("can", n=8000, seed=1)


def _make(model, **kwargs):
    points, normals = model
    return PoseRectifier(model_points_O=points, model_normals_O=normals,
                         num_fingers=N_FINGERS, period=PERIOD, **kwargs)


def _fix(system, context, *, valid, vision_valid=1.0,
         X_WO_vision=None):
    p, n = _contacts_P()
    valid = np.asarray(valid, float)
    # Tip centres behind their contacts; a finger not in contact is 3 cm
    # clear of the can and reports its tip centre and no normal.
    p_PT = p - TIP_RADIUS * n
    p_PT[valid == 0] -= 0.03 * n[valid == 0]
    p[valid == 0] = p_PT[valid == 0]
    n[valid == 0] = 0.0
    values = {
        "X_WO_vision": X_WP @ X_PO_VISION if X_WO_vision is None else X_WO_vision,
        "vision_valid": [vision_valid],
        "p_PC": p.ravel(), "n_PC": n.ravel(),
        "valid": valid,
        "fingertip_p_PT": p_PT.ravel(), "X_WP": X_WP,
    }
    for name, value in values.items():
        system.GetInputPort(name).FixValue(context, value)


def _step(system, context):
    """Runs exactly one periodic update (they fall at t = 0, P, 2P, ...)."""
    t = context.get_time()
    Simulator(system, context).AdvanceTo(t + (PERIOD if t > 0 else PERIOD / 2))


def test_fits_with_three_contacts(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 0])
    _step(system, context)
    X_WO = system.GetOutputPort("X_WO").Eval(context)
    X_PO = system.GetOutputPort("X_PO").Eval(context)
    status = system.GetOutputPort("status").Eval(context)
    assert status.startswith("fused 3 contacts"), status
    np.testing.assert_allclose((X_WP @ X_PO).GetAsMatrix4(),
                               X_WO.GetAsMatrix4(), atol=1e-12)
    # Within the paper's 2.5 mm stopping distance, from up to 9 mm.
    distances = system.GetOutputPort("distances").Eval(context)
    assert np.all(distances[:3] < 2.5e-3), distances
    assert np.isnan(distances[3])
    assert system.GetOutputPort("solve_time").Eval(context)[0] > 0
    fit = system.GetOutputPort("fit").Eval(context)
    assert fit.history.shape[1] == 3
    assert system.estimate(context).solves == 1
    # What vision alone says, for comparison, is the vision pose.
    np.testing.assert_allclose(
        system.GetOutputPort("X_WO_vision_carried").Eval(context).GetAsMatrix4(),
        (X_WP @ X_PO_VISION).GetAsMatrix4(), atol=1e-12)


def _off_axis(X_PO):
    """How far the true can axis is from the estimated one (m, deg): what
    side contacts on a cylinder can observe."""
    axis_P = X_PO.rotation().col(2)
    offset = X_PO_TRUE.translation() - X_PO.translation()
    off_axis = np.linalg.norm(offset - (offset @ axis_P) * axis_P)
    tilt = np.degrees(np.arccos(min(1.0, abs(
        axis_P @ X_PO_TRUE.rotation().col(2)))))
    return off_axis, tilt


def test_four_contacts_find_the_axis(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 1])
    _step(system, context)
    X_PO = system.GetOutputPort("X_PO").Eval(context)
    vision_off_axis, vision_tilt = _off_axis(X_PO_VISION)
    off_axis, tilt = _off_axis(X_PO)
    assert vision_off_axis > 5e-3 and vision_tilt > 2.0
    assert off_axis < 1.5e-3 and tilt < 1.0, (off_axis, tilt)


def test_support_plane_stands_vision_upright_and_fixes_the_height(
                                                                 model):
    # The can stands on a table at z = 0 in W; the palm grasps it from the
    # side. Vision sees it 3 cm too high, 6 mm off sideways and tilted 3 deg.
    X_WO_true = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.5, 0.0, 0.0])
    X_WP_side = RigidTransform(RollPitchYaw(0.0, 0.0, 0.1), [0.42, 0.0, 0.06])
    X_WO_vision = (RigidTransform([0.004, -0.004, 0.03]) @ X_WO_true
                   @ RigidTransform(RollPitchYaw(0.05, 0.0, 0.0), np.zeros(3)))
    system = _make(model, support_z_W=0.0)
    context = system.CreateDefaultContext()
    X_PO_true = X_WP_side.inverse() @ X_WO_true
    angles = np.array([0.3, 2.4, 4.3, 1.2])
    p_OC = np.column_stack([CAN_RADIUS * np.cos(angles),
                            CAN_RADIUS * np.sin(angles),
                            [0.02, 0.09, 0.05, 0.07]])
    n_OC = -np.column_stack([np.cos(angles), np.sin(angles), np.zeros(4)])
    p_PC = X_PO_true.multiply(p_OC.T).T
    n_PC = (X_PO_true.rotation().matrix() @ n_OC.T).T
    for name, value in {"X_WO_vision": X_WO_vision, "vision_valid": [1.0],
                        "p_PC": p_PC.ravel(), "n_PC": n_PC.ravel(),
                        "valid": np.zeros(4),
                        "fingertip_p_PT": (p_PC - TIP_RADIUS * n_PC).ravel(),
                        "X_WP": X_WP_side}.items():
        system.GetInputPort(name).FixValue(context, value)
    _step(system, context)
    # No contact yet: vision, stood upright on the table.
    X_WO = system.GetOutputPort("X_WO").Eval(context)
    np.testing.assert_allclose(X_WO.rotation().col(2), [0, 0, 1], atol=1e-12)
    assert X_WO.translation()[2] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(X_WO.translation()[:2],
                               X_WO_vision.translation()[:2], atol=1e-12)
    # Three contacts: the fit corrects the side offset, the table the height
    # and the tilt.
    system.GetInputPort("valid").FixValue(context, [1.0, 1.0, 1.0, 0.0])
    _step(system, context)
    X_WO = system.GetOutputPort("X_WO").Eval(context)
    np.testing.assert_allclose(X_WO.rotation().col(2), [0, 0, 1], atol=1e-12)
    assert X_WO.translation()[2] == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(X_WO.translation() - X_WO_true.translation()) < 2e-3


def test_holds_what_touch_told_once_contacts_are_lost(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 1])
    _step(system, context)
    fused = system.GetOutputPort("X_WO").Eval(context)
    # The hand reopens (one contact left) while vision is still occluded:
    # the fused pose is newer than any vision, so it stays, in W.
    _fix(system, context, valid=[1, 0, 0, 0], vision_valid=0.0)
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert status.startswith("holding the last fused pose"), status
    np.testing.assert_allclose(system.GetOutputPort("X_WO").Eval(context)
                               .GetAsMatrix4(), fused.GetAsMatrix4(),
                               atol=1e-12)
    # The next closure starts from it.
    _fix(system, context, valid=[1, 1, 1, 0], vision_valid=0.0)
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert "from touch" in status, status
    # A valid vision frame again is newer: it passes through.
    _fix(system, context, valid=[0, 0, 0, 0], vision_valid=1.0)
    _step(system, context)
    assert system.GetOutputPort("status").Eval(context).startswith(
        "vision pass-through")


def test_passes_vision_through_with_one_contact(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 0, 0, 0])
    _step(system, context)
    X_WO = system.GetOutputPort("X_WO").Eval(context)
    np.testing.assert_allclose(X_WO.GetAsMatrix4(),
                               (X_WP @ X_PO_VISION).GetAsMatrix4(), atol=1e-12)
    status = system.GetOutputPort("status").Eval(context)
    assert "pass-through" in status and "1 valid contact" in status, status
    assert system.GetOutputPort("solve_time").Eval(context)[0] == 0.0


def test_holds_last_valid_vision_pose(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[0, 0, 0, 0])
    _step(system, context)
    # The hand now occludes the object: vision reports invalid garbage.
    _fix(system, context, valid=[0, 0, 0, 0], vision_valid=0.0,
         X_WO_vision=RigidTransform([9.0, 9.0, 9.0]))
    _step(system, context)
    X_WO = system.GetOutputPort("X_WO").Eval(context)
    np.testing.assert_allclose(X_WO.GetAsMatrix4(),
                               (X_WP @ X_PO_VISION).GetAsMatrix4(), atol=1e-12)


def test_no_vision_yet_says_so(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 0], vision_valid=0.0)
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert status == "no valid vision estimate yet"
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    _fix(system, context, valid=[1, 1, 1, 0], vision_valid=1.0)
    _step(system, context)
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0


def test_tracks_from_its_last_estimate(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 0])
    _step(system, context)
    first = system.GetOutputPort("X_PO").Eval(context)
    # A much worse vision pose no longer matters while the grasp holds, and
    # contacts that stay put need no new solve.
    _fix(system, context, valid=[1, 1, 1, 0],
         X_WO_vision=X_WP @ X_PO_VISION @ RigidTransform([0.02, 0.0, 0.0]))
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert "contacts still" in status, status
    assert system.estimate(context).solves == 1
    dp, angle = transform_error(system.GetOutputPort("X_PO").Eval(context), first)
    assert dp == 0 and angle == 0
    # A contact that moves 1 mm makes it fit again, from its last estimate.
    p_PC = system.GetInputPort("p_PC").Eval(context).copy()
    p_PC[:3] += [0.0, 0.0, 1e-3]
    system.GetInputPort("p_PC").FixValue(context, p_PC)
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert "tracking" in status and "iterations" in status, status
    assert system.estimate(context).solves == 2
    dp, angle = transform_error(system.GetOutputPort("X_PO").Eval(context), first)
    assert dp < 2e-3 and angle < 0.02


def test_disabled_rides_vision_pose_with_the_palm(model):
    system = _make(model, enabled=False)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 0])
    _step(system, context)
    status = system.GetOutputPort("status").Eval(context)
    assert status.startswith("vision only"), status
    np.testing.assert_allclose(
        system.GetOutputPort("X_PO").Eval(context).GetAsMatrix4(),
        X_PO_VISION.GetAsMatrix4(), atol=1e-12)
    assert system.estimate(context).solves == 0
    # The palm moves off with the object: the vision pose rides along, and
    # a new (wrong) vision pose is ignored while the grasp holds.
    X_WP_lifted = RigidTransform([0.0, 0.0, 0.1]) @ X_WP
    system.GetInputPort("X_WP").FixValue(context, X_WP_lifted)
    system.GetInputPort("X_WO_vision").FixValue(context, RigidTransform())
    _step(system, context)
    for port in ("X_WO", "X_WO_vision_carried"):
        np.testing.assert_allclose(
            system.GetOutputPort(port).Eval(context).GetAsMatrix4(),
            (X_WP_lifted @ X_PO_VISION).GetAsMatrix4(), atol=1e-12)


def test_outputs_come_from_state(model):
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[1, 1, 1, 0])
    # Before any update the outputs hold the initial state, whatever the
    # inputs say.
    assert (system.GetOutputPort("status").Eval(context)
            == "no valid vision estimate yet")
    for i in range(system.num_input_ports()):
        for j in range(system.num_output_ports()):
            assert not system.HasDirectFeedthrough(i, j)


def test_rejects_bad_model():
    with pytest.raises(ValueError, match="model_points_O"):
        PoseRectifier(model_points_O=np.zeros((5, 2)))
    with pytest.raises(ValueError, match="model_normals_O"):
        PoseRectifier(model_points_O=np.zeros((5, 3)),
                      model_normals_O=np.zeros((4, 3)))


def _vision_covariance(sigma_rad, sigma_m):
    return np.diag([sigma_rad**2] * 3 + [sigma_m**2] * 3)


def test_vision_covariance_is_the_prior_and_the_posterior_is_output(
                                                                    model):
    """Without a vision covariance the output covariance is NaN until a fit;
    with one it is passed through, then the fit's posterior: tighter than the
    prior where the contacts see, and as wide as the prior along the can's
    axis turn, which side contacts leave free."""
    system = _make(model)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[0, 0, 0, 0])
    _step(system, context)
    assert np.all(np.isnan(system.get_covariance_output_port().Eval(context)))

    prior = _vision_covariance(np.radians(3.0), 0.01)
    context = system.CreateDefaultContext()
    _fix(system, context, valid=[0, 0, 0, 0])
    system.get_vision_covariance_input_port().FixValue(
        context, AbstractValue.Make(prior))
    _step(system, context)
    np.testing.assert_allclose(
        system.get_covariance_output_port().Eval(context), prior.ravel())

    _fix(system, context, valid=[1, 1, 1, 1])
    _step(system, context)
    assert system.GetOutputPort("status").Eval(context).startswith("fused 4")
    posterior = system.get_covariance_output_port().Eval(context).reshape(6, 6)
    np.testing.assert_allclose(posterior, posterior.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(posterior) > 0)
    # The can's axis is z of O: the turn about it keeps the prior's variance.
    assert posterior[2, 2] == pytest.approx(prior[2, 2], rel=0.05)
    # The radial position is seen by the contacts: far tighter than 1 cm.
    assert posterior[3, 3] < 0.01 * prior[3, 3]


def test_a_tight_vision_prior_keeps_the_fit_near_vision(model):
    loose, tight = _make(model), _make(model)
    fits = []
    for system, prior in ((loose, _vision_covariance(0.5, 0.1)),
                          (tight, _vision_covariance(1e-4, 1e-5))):
        context = system.CreateDefaultContext()
        _fix(system, context, valid=[1, 1, 1, 1])
        system.get_vision_covariance_input_port().FixValue(
            context, AbstractValue.Make(prior))
        _step(system, context)
        fits.append(system.get_X_PO_output_port().Eval(context))
    d_loose, _ = transform_error(fits[0], X_PO_VISION)
    d_tight, _ = transform_error(fits[1], X_PO_VISION)
    assert d_tight < 1e-4 < d_loose


def test_tracking_fits_keep_the_grasps_first_fit_where_touch_is_blind():
    """A held can's axial slide is invisible to side contacts: with the
    contacts jittering by the sensor's noise on an acquired-like (rough)
    model, each tracking refit would drift along the axis if its prior were
    centred on the fit before (0.6 mm over 100 refits, measured). Centred on
    the grasp's first fit, the estimate stays on it."""
    points, normals = object_surface_points("can", n=8000, seed=1)
    rough = points + normals * np.random.default_rng(0).normal(0, 7e-4, (len(points), 1))
    system = PoseRectifier(model_points_O=rough, model_normals_O=normals,
                           num_fingers=N_FINGERS, period=PERIOD)
    context = system.CreateDefaultContext()
    system.get_vision_covariance_input_port().FixValue(
        context, AbstractValue.Make(_vision_covariance(np.radians(2), 0.02)))
    _fix(system, context, valid=[1, 1, 1, 1])
    _step(system, context)
    first = system.estimate(context).X_PO_first
    assert first is not None
    rng = np.random.default_rng(1)
    p, n = _contacts_P()
    for _ in range(100):
        system.GetInputPort("p_PC").FixValue(
            context, (p + rng.normal(0, 5e-4, p.shape)).ravel())
        _step(system, context)
    estimate = system.estimate(context)
    assert estimate.solves > 50
    assert estimate.X_PO_first.IsExactlyEqualTo(first)
    axial_slide = (first.inverse() @ estimate.X_PO).translation()[2]
    assert abs(axial_slide) < 0.2e-3


def _side(angle, height):
    """A contact on the can's side in O and its normal out of the
    fingertip into the can."""
    return ([CAN_RADIUS * np.cos(angle), CAN_RADIUS * np.sin(angle), height],
            [-np.cos(angle), -np.sin(angle), 0.0])


def _feel(system, context, touching, *, probing=0.0):
    """Fingers touch the true can at ``touching`` = {finger: (p_O, n_O)};
    the others are far clear."""
    p = np.zeros((N_FINGERS, 3))
    n = np.zeros((N_FINGERS, 3))
    valid = np.zeros(N_FINGERS)
    for finger, (p_O, n_O) in touching.items():
        p[finger] = X_PO_TRUE.multiply(np.asarray(p_O, float))
        n[finger] = X_PO_TRUE.rotation().multiply(np.asarray(n_O, float))
        valid[finger] = 1.0
    p_PT = np.where(valid[:, None] > 0, p - TIP_RADIUS * n,
                    X_PO_TRUE.translation() + [0.0, 0.0, 0.3])
    p[valid == 0] = p_PT[valid == 0]
    for name, value in {
            "X_WO_vision": X_WP @ X_PO_VISION, "vision_valid": [1.0],
            "p_PC": p.ravel(), "n_PC": n.ravel(), "valid": valid,
            "fingertip_p_PT": p_PT.ravel(), "X_WP": X_WP,
            "probing": [probing]}.items():
        system.GetInputPort(name).FixValue(context, value)
    _step(system, context)


# Side contacts at three heights and angles: they leave the slide along
# the can's axis (O's z) free, and the turn about it. Vision is 3 mm off
# along z.
GRASP = {0: _side(np.pi, 0.05), 1: _side(0.3, 0.03), 2: _side(-0.4, 0.08)}
# The probe touches the can's top.
TOP = {3: ([0.01, 0.0, CAN_HEIGHT], [0.0, 0.0, -1.0])}


def _grasp_after(system, context, before):
    for touching, probing in before:
        _feel(system, context, touching, probing=probing)
    _feel(system, context, GRASP)
    X_PO = system.GetOutputPort("X_PO").Eval(context)
    # The error along the can's axis, the direction the grasp leaves free.
    return ((X_PO_TRUE.inverse() @ X_PO).translation()[2],
            system.GetOutputPort("status").Eval(context))


def test_a_probe_contact_enters_the_grasps_fit_and_fixes_what_it_leaves_free(model):
    # The probe's contact, felt while probing and kept once the finger let
    # go, enters the grasp's fit and its tracking fits (in P).
    probe = [(TOP, 1.0)] * 3 + [({}, 0.0)] * 2
    without = _make(model)
    error_without, status = _grasp_after(without, without.CreateDefaultContext(),
                                         [({}, 0.0)] * 5)
    assert "probe" not in status and abs(error_without) > 2e-3, error_without
    system = _make(model)
    context = system.CreateDefaultContext()
    error, status = _grasp_after(system, context, probe)
    assert "and 1 probe contact(s)" in status, status
    assert abs(error) < 0.5e-3, error
    assert system.estimate(context).probe.p_P is not None
    # A tracking refit (a contact moved) keeps the probe's contact.
    _feel(system, context, {**GRASP, 1: _side(0.35, 0.03)})
    status = system.GetOutputPort("status").Eval(context)
    assert "tracking" in status and "and 1 probe contact(s)" in status, status
    # The grasp's end drops it.
    _feel(system, context, {})
    assert system.estimate(context).probe is None


def test_a_failed_close_after_the_probe_drops_its_contacts(model):
    # One finger touched and let go again without a grasp (it may have
    # pushed the object): the probe's contact no longer holds.
    probe = ([(TOP, 1.0)] * 2 + [({}, 0.0)]
             + [({0: _side(np.pi, 0.05)}, 0.0)] * 2 + [({}, 0.0)])
    system = _make(model)
    context = system.CreateDefaultContext()
    error, status = _grasp_after(system, context, probe)
    assert "probe" not in status and abs(error) > 2e-3, (status, error)
