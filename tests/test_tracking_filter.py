"""The fusion filter on SE(3) (fusion_systems.tracking.filter) and the slip
evidence, as pure functions."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from fusion_systems.pose_fitting import error_transform, pose_error
from fusion_systems.metrics import covariance_consistency
from fusion_systems.tracking import PoseFilter, SlipConfig, slip_evidence
from fusion_systems.tracking.filter import adjoint

SIGMA = np.diag([np.radians(2.0) ** 2] * 3 + [0.004 ** 2] * 3)
X_TRUE = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.1, 0.02, -0.05])
chi2_median_6 = 5.35


def _filter(**kwargs):
    kwargs.setdefault("motion_sigma", [np.radians(1.0), 0.001])
    kwargs.setdefault("calibration_sigma", [np.radians(2.0), 0.02])
    kwargs.setdefault("gate", 22.5)
    return PoseFilter(**kwargs)


def _measurements(rng, n, sigma=SIGMA):
    L = np.linalg.cholesky(sigma)
    return [X_TRUE @ error_transform(L @ rng.standard_normal(6))
            for _ in range(n)]


def test_converges_and_covariance_shrinks():
    f = _filter()
    rng = np.random.default_rng(0)
    state = f.initial("P")
    traces = []
    for k, Z in enumerate(_measurements(rng, 50)):
        state = f.predict(state, 0.05 * k)
        state = f.update(state, Z, SIGMA).state
        traces.append(np.trace(state.pose_covariance))
    error = pose_error(state.X_FO, X_TRUE)
    # 50 measurements of 4 mm and 2 deg against a 1 mm/sqrt(s) random walk:
    # the steady state is well under a single measurement's error.
    assert np.linalg.norm(error[3:]) < 0.002
    assert np.trace(state.pose_covariance) < 0.3 * np.trace(SIGMA)
    assert traces[-1] < 0.3 * traces[0]
    # The reported covariance is consistent with the error (chi2, 6 dof).
    assert error @ np.linalg.solve(state.pose_covariance, error) < 22.5


def test_widened_noise_follows_a_slip():
    f = _filter()
    rng = np.random.default_rng(1)
    state = f.initial("P")
    for k, Z in enumerate(_measurements(rng, 40)):
        state = f.predict(state, 0.05 * k)
        state = f.update(state, Z, SIGMA).state
    # The object slips 15 mm in the hand: without slip the measurements are
    # rejected (gate), with the widened noise the filter re-converges.
    slipped = X_TRUE @ RigidTransform([0.0, 0.0, 0.03])
    widened, kept, rejected = state, state, 0
    for k in range(40, 50):
        Z = slipped @ error_transform(np.linalg.cholesky(SIGMA)
                                      @ rng.standard_normal(6))
        kept_update = f.update(f.predict(kept, 0.05 * k), Z, SIGMA)
        kept = kept_update.state
        rejected += not kept_update.accepted
        widened = f.update(f.predict(widened, 0.05 * k, noise_scale=400.0),
                           Z, SIGMA, force=True).state
    assert rejected == 10
    assert np.linalg.norm(pose_error(kept.X_FO, slipped)[3:]) > 0.025
    # Within about one measurement's noise (4 mm per axis) of the new pose.
    assert np.linalg.norm(pose_error(widened.X_FO, slipped)[3:]) < 0.008
    assert np.trace(f.predict(state, state.time + 0.1, noise_scale=400.0)
                    .pose_covariance) > 10 * np.trace(state.pose_covariance)


def test_touch_calibrates_the_camera():
    """Vision through a camera 1-2 cm off, touch exact along x and y only:
    the camera's error becomes part of the state, so the filter keeps
    touch's x and y (vision's discrepancy there is explained by the camera)
    and its innovations shrink to nothing (a consistent model)."""
    f = _filter()
    X_OC = RigidTransform(RollPitchYaw(np.pi, 0, 0), [0.0, 0.0, 0.8])
    bias_O = np.array([0, 0, 0, 0.015, -0.01, 0.012])
    vision = X_TRUE @ error_transform(-bias_O)
    touch_R = np.diag([1.0] * 3 + [1e-6, 1e-6, 1.0])
    R_vision = np.diag([1e-6] * 3 + [1e-6] * 3)
    state = f.initial("P")
    state = f.update(state, vision, R_vision, X_OC=X_OC).state
    for k in range(20):
        state = f.predict(state, 0.05 * (k + 1))
        state = f.update(state, X_TRUE, touch_R, force=True).state
        last = f.update(state, vision, R_vision, X_OC=X_OC, force=True)
        state = last.state
    error = pose_error(state.X_FO, X_TRUE)
    assert np.all(np.abs(error[3:5]) < 0.001)
    assert last.nis < 0.01


def test_conditioning_on_a_map_fit_is_the_kalman_update():
    """A MAP fit that took the belief as its prior hands the filter the
    posterior pose; conditioning on it must give the full belief (the
    camera calibration's error included, through its correlation with the
    pose) and the NIS that the linear update of the same measurement gives.
    The measurement leaves x free, as two parallel contact faces do."""
    f = _filter()
    X_OC = RigidTransform(RollPitchYaw(np.pi, 0, 0), [0.0, 0.0, 0.8])
    state = f.update(f.initial("P"), X_TRUE, SIGMA, X_OC=X_OC).state
    state = f.predict(state, 0.1)
    R = np.diag([np.radians(0.5) ** 2] * 3 + [1e4, 0.0003 ** 2, 0.0003 ** 2])
    Z = X_TRUE @ error_transform([0.01, -0.005, 0.002, 0.0, 0.003, -0.002])
    kalman = f.update(state, Z, R)
    conditioned = f.condition(state, kalman.state.X_FO,
                              kalman.state.pose_covariance)
    np.testing.assert_allclose(conditioned.state.covariance,
                               kalman.state.covariance, rtol=1e-6, atol=1e-14)
    np.testing.assert_allclose(conditioned.state.camera_error,
                               kalman.state.camera_error, atol=1e-9)
    assert conditioned.nis == pytest.approx(kalman.nis, rel=1e-3)
    with pytest.raises(ValueError, match="covariance must be"):
        f.condition(state, Z, np.full((6, 6), np.nan))
    with pytest.raises(ValueError, match="needs a belief with a pose"):
        f.condition(f.initial("P"), Z, SIGMA)


def test_frame_change_keeps_the_pose_in_W():
    f = _filter()
    state = f.update(f.initial("W"), X_TRUE, SIGMA).state
    X_WP = RigidTransform(RollPitchYaw(0.3, 0.0, 1.0), [0.4, 0.1, 0.3])
    in_palm = f.change_frame(state, X_WP.inverse(), "P")
    np.testing.assert_allclose((X_WP @ in_palm.X_FO).GetAsMatrix4(),
                               X_TRUE.GetAsMatrix4(), atol=1e-12)
    np.testing.assert_array_equal(in_palm.covariance, state.covariance)


def _held_hold(f, rng, *, palm_state: bool, frames: int = 40):
    """One hold: the object still in the palm while the arm carries it past
    a camera whose calibration is off by delta and whose palm pose the
    robot believes off by a constant eps; the filter's error on X_PO at
    the end and its covariance."""
    calibration = np.diag([np.radians(0.2) ** 2] * 3 + [0.002 ** 2] * 3)
    palm = np.diag([np.radians(0.5) ** 2] * 3 + [0.003 ** 2] * 3)
    R = np.diag([np.radians(1.0) ** 2] * 3 + [0.002 ** 2] * 3)
    delta = np.linalg.cholesky(calibration) @ rng.standard_normal(6)
    eps = np.linalg.cholesky(palm) @ rng.standard_normal(6)
    X_WC_true = RigidTransform(RollPitchYaw(-2.2, 0.0, 1.6), [1.2, 0.0, 0.7])
    X_WC = X_WC_true @ error_transform(delta).inverse()
    state = f.initial("P")
    for k in range(frames):
        s = k / frames
        X_WP = RigidTransform(RollPitchYaw(0.0, 0.4 * s, 1.2 * s - 0.6),
                              [0.45 + 0.1 * s, 0.3 * s - 0.15, 0.25 + 0.1 * s])
        X_WO_true = X_WP @ error_transform(eps) @ X_TRUE
        noise = error_transform(np.linalg.cholesky(R) @ rng.standard_normal(6))
        Z_WO = X_WC @ X_WC_true.inverse() @ X_WO_true @ noise.inverse()
        Z = X_WP.inverse() @ Z_WO
        A = adjoint(Z.inverse())
        state = f.predict(state, 0.1 * k)
        state = f.update(state, Z, R if palm_state else R + A @ palm @ A.T,
                         X_OC=Z_WO.inverse() @ X_WC, through_palm=True,
                         force=True).state
    return pose_error(state.X_FO, X_TRUE), state.pose_covariance


@pytest.mark.parametrize("palm_state", [True, False])
def test_a_palm_error_the_frames_share_is_not_averaged_away(palm_state):
    """With the palm state the belief's covariance covers its error over
    many holds (NEES inside the 99 % ellipsoid as often as chi-square
    says); taken as new noise in every frame, the arm's constant error
    averages away and the belief claims more than it knows."""
    # A calibration error a tenth of the station's: at 2 deg and 1 m from
    # the camera the first-order update is itself overconfident (median
    # NEES 11.7 over 40 frames without any palm error), which would hide
    # what this tests.
    f = _filter(motion_sigma=[0.0, 0.0], gate=None,
                calibration_sigma=[np.radians(0.2), 0.002],
                palm_sigma=[np.radians(0.5), 0.003] if palm_state else None)
    rng = np.random.default_rng(3)
    runs = [_held_hold(f, rng, palm_state=palm_state) for _ in range(200)]
    scores = covariance_consistency(np.array([e for e, _ in runs]),
                                    np.array([C for _, C in runs]))
    if palm_state:
        # 200 holds: the 99 % share within 3 binomial sds (0.7 % each).
        assert scores["within_99_percent"] >= 0.97, scores
        assert scores["median_nees"] < 2 * chi2_median_6
    else:
        assert scores["within_99_percent"] < 0.9, scores


def test_a_round_trip_into_the_palm_and_back_keeps_the_belief():
    f = _filter(palm_sigma=[np.radians(0.5), 0.003])
    X_OC = RigidTransform(RollPitchYaw(np.pi, 0, 0), [0.0, 0.0, 0.8])
    state = f.update(f.initial("W"), X_TRUE, SIGMA, X_OC=X_OC).state
    X_WP = RigidTransform(RollPitchYaw(0.3, 0.0, 1.0), [0.4, 0.1, 0.3])
    in_palm = f.change_frame(state, X_WP.inverse(), "P")
    assert in_palm.covariance.shape == (18, 18)
    # In P the pose's error holds the palm's: it is wider there.
    assert np.all(np.linalg.eigvalsh(
        in_palm.pose_covariance - state.pose_covariance) > -1e-15)
    assert np.trace(in_palm.pose_covariance) > np.trace(state.pose_covariance)
    back = f.change_frame(in_palm, X_WP, "W")
    np.testing.assert_allclose(back.X_FO.GetAsMatrix4(), X_TRUE.GetAsMatrix4(),
                               atol=1e-12)
    np.testing.assert_allclose(back.covariance[:12, :12],
                               state.covariance[:12, :12], atol=1e-15)
    with pytest.raises(ValueError, match="palm_sigma"):
        _filter(palm_sigma=[np.nan, 0.003])


def test_bad_inputs_are_refused():
    f = _filter()
    state = f.update(f.initial(), X_TRUE, SIGMA).state
    with pytest.raises(ValueError, match="R must be"):
        f.update(state, X_TRUE, -SIGMA)
    with pytest.raises(ValueError, match="before"):
        f.predict(state, -1.0)
    with pytest.raises(ValueError, match="motion_sigma"):
        PoseFilter(motion_sigma=[-1, 0], calibration_sigma=[0, 0], gate=None)


def test_slip_evidence():
    config = SlipConfig(friction_coefficient=1.0)
    n_S = np.array([[1.0, 0.0, 0.0]] * 2)
    p_SC = np.array([[0.0095, 0.0, 0.0]] * 2)
    valid = np.array([True, True])
    inside = np.array([[-5.0, 1.0, 0.0], [-5.0, 0.0, 1.0]])
    still = slip_evidence(inside, p_SC, n_S, valid, p_SC, 0.01, config)
    assert not still.slipping
    np.testing.assert_allclose(still.cone_ratio, [0.2, 0.2])
    edge = slip_evidence(np.array([[-5.0, 4.5, 0.0], [-5.0, 0.0, 1.0]]),
                         p_SC, n_S, valid, p_SC, 0.01, config)
    assert edge.slipping and "cone" in edge.reason
    moved = slip_evidence(inside, p_SC + [0.0, 0.001, 0.0], n_S, valid,
                          p_SC, 0.01, config)
    assert moved.slipping and "sliding" in moved.reason


def test_widening_by_an_agreed_innovation_re_anchors_the_pose():
    """A belief made overconfident rejects a measurement 30 deg away; widened
    by that innovation, the same measurement moves the pose most of the way
    along it while what the belief knew across it stays."""
    f = _filter()
    turned = X_TRUE @ RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(30.0)),
                                     [0.0, 0.0, 0.0])
    tight = np.diag([np.radians(0.5) ** 2] * 3 + [0.0005 ** 2] * 3)
    state = f.update(f.initial("P"), X_TRUE, tight).state
    rejected = f.update(state, turned, SIGMA)
    assert not rejected.accepted and rejected.nis > 100
    after = f.update(PoseFilter.widened(state, rejected.innovation), turned,
                     SIGMA, force=True).state
    left = pose_error(after.X_FO, turned)
    # Within the measurement's own 2 deg (and 4 mm) of it.
    assert np.degrees(np.linalg.norm(left[:3])) < 2.0
    assert np.linalg.norm(left[3:]) < 0.004
    # Across the innovation (the turns about x and y) the belief keeps what
    # it knew: there the measurement is combined with it as by any update.
    combined = 1.0 / (1.0 / tight[0, 0] + 1.0 / SIGMA[0, 0])
    np.testing.assert_allclose(np.diag(after.pose_covariance)[:2],
                               [combined] * 2, rtol=1e-9)
    with pytest.raises(ValueError, match="innovation must be 6 finite"):
        PoseFilter.widened(state, [np.nan] * 6)
