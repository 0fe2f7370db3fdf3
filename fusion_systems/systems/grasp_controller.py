"""The grasp controller: observe, grasp by touch, lift, and place upright."""


import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePolynomial

from fusion_systems import hand
from fusion_systems.grasping import (HandArmKinematics, object_shape, palm_axes_for,
                                     place_target, plan_side_grasp)

PHASES = ("observe", "pregrasp", "approach", "close", "reopen", "squeeze", "lift",
          "transport", "place", "release", "retreat", "done", "failed")
_HOLDING = ("squeeze", "lift", "transport", "place")
_N = len(hand.FINGER_NAMES)
_THUMB = hand.FINGER_NAMES.index("thumb")
# Squeezing may close past CLOSED_HAND, to this fraction of the sweep.
_MAX_CLOSURE = 1.2


@dataclasses.dataclass
class GraspControllerConfig:
    """Settings of the GraspController (SI units; times are simulated s).

    Mutable (not frozen) so that ``yaml_load_typed`` can fill it inside a
    scenario; the controller validates and copies it when constructed.
    """

    # The object to grasp (a name in fusion_systems.objects.OBJECT_NAMES).
    object_name: str = "can"
    # Where the object's footprint centre is to be set down (z: the table).
    p_W_target: list[float] = dataclasses.field(default_factory=lambda: [0.45, 0.15, 0.0])
    # Control period (s); outputs change only at these ticks.
    period: float = 0.01
    # A valid estimate must persist this long before the controller acts.
    observe_time: float = 0.2
    pregrasp_duration: float = 2.0
    approach_duration: float = 1.0
    # Time for a finger to sweep from open to closed.
    close_duration: float = 1.5
    squeeze_duration: float = 0.8
    lift_duration: float = 1.0
    transport_duration: float = 1.5
    place_duration: float = 1.5
    release_duration: float = 0.6
    retreat_duration: float = 1.0
    pregrasp_distance: float = 0.07
    lift_height: float = 0.12
    # The object's base this high above the target at the end of transport.
    place_height: float = 0.04
    # The place trajectory aims this far below the table (touch stops it).
    place_overshoot: float = 0.01
    retreat_distance: float = 0.08
    # |f| above this (N) is a contact.
    contact_force: float = 0.3
    # Normal force each finger (not the thumb, which opposes them) squeezes to.
    grip_force: float = 5.0
    # Closure rate per newton of force error (1/(N s)); and its limit (1/s).
    squeeze_gain: float = 0.02
    squeeze_rate_limit: float = 0.3
    # The thumb closes this much (of its open-to-closed sweep) past contact.
    thumb_preload: float = 0.03
    # Holding fewer than two contacts (or no thumb) this long means dropped.
    lost_time: float = 0.15
    # Touch-down: the fingers carry less than this fraction of the lifted load.
    touch_load_fraction: float = 0.5
    # Retries after a closure that found too few contacts, and the palm shift
    # (m) per retry towards the side that touched; before a retry or a
    # re-grasp the palm backs off regrasp_backoff (m) as the hand opens.
    max_retries: int = 2
    retry_shift: float = 0.015
    # Re-grasp from touch: after this much squeeze (s; time for the fused
    # estimate to update) the object centre, estimated in the palm frame, is
    # compared with where the planned grasp expects it; further off than
    # regrasp_threshold (m, ignoring the offset along the object's up axis)
    # reopens and re-plans from the estimate latched then, at most
    # max_regrasps times. The lift waits for the check.
    regrasp_settle: float = 0.08
    regrasp_threshold: float = 0.005
    regrasp_backoff: float = 0.03
    max_regrasps: int = 2
    # Integral action (1/s) on the arm joints against gravity sag, and its cap.
    arm_integral_gain: float = 3.0
    arm_integral_limit: float = 0.05

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming the first bad setting."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and not (np.isfinite(value) and value >= 0)):
                raise ValueError(f"GraspControllerConfig.{field.name} must be a finite "
                                 f"non-negative number, got {value!r}")
        if self.period <= 0:
            raise ValueError(f"GraspControllerConfig.period must be positive, got {self.period}")
        if len(self.p_W_target) != 3 or not np.all(np.isfinite(self.p_W_target)):
            raise ValueError(f"GraspControllerConfig.p_W_target must be 3 numbers, "
                             f"got {self.p_W_target!r}")


@dataclasses.dataclass(frozen=True)
class _Memory:
    """The controller's abstract state (replaced, never mutated)."""

    phase: str = "observe"
    status: str = "waiting for a valid object estimate"
    t_phase: float = 0.0
    arm_traj: PiecewisePolynomial | None = None
    closure: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(_N))
    closure_rate: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(_N))
    contact_closure: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(_N, np.nan))
    valid_since: float | None = None
    X_WO: RigidTransform | None = None
    X_PO: RigidTransform | None = None
    shift_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    retries: int = 0
    # The palm pose the current grasp was planned to close at; the re-grasps
    # made so far; whether this squeeze has been checked against the plan;
    # and whether m.X_WO was latched from touch (plan from it, not the input).
    X_WP_plan: RigidTransform | None = None
    regrasps: int = 0
    checked: bool = False
    latched: bool = False
    arm_integral: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(len(hand.ARM_JOINTS)))
    load0: float = 0.0
    lost_since: float | None = None
    confirmed_seen: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(_N, dtype=bool))


class GraspController(LeafSystem):
    """Grasps an upright object by touch, lifts it and places it upright.

    Phases: observe (hold HOME until the estimate has been valid for
    ``observe_time``) -> pregrasp -> approach -> close (each finger closes
    until its sensor reads |f| > contact_force; fewer than two contacts or no
    thumb contact -> reopen and retry, shifted towards what touched) ->
    squeeze (fingers to grip_force, thumb held just past contact; after
    ``regrasp_settle``, if the estimate now puts the object more than
    ``regrasp_threshold`` from where the planned grasp expects it in the palm
    frame, reopen, back off and re-plan from that estimate, latched, at most
    ``max_regrasps`` times) -> lift ->
    transport -> place (lower until the fingers feel the table take the load)
    -> release -> retreat -> done. ``failed`` holds still and says why.
    Arm motions are cubic joint-space trajectories between IK solutions.

    .. pydrake_system::

        name: GraspController
        input_ports:
        - X_WO_estimate
        - estimate_valid (optional)
        - X_PO_estimate (optional)
        - contact_valid (optional)
        - wrenches
        - plant_state
        output_ports:
        - desired_state
        - phase
        - status
        - done

    ``X_WO_estimate`` is an abstract RigidTransform; when ``estimate_valid``
    (1) is connected it gates it. The estimate is latched when the grasp is
    planned, again before the approach and on retries; ``X_PO_estimate`` (or,
    unconnected, the palm pose times X_WO_estimate) is latched before
    transport. ``wrenches`` (6n, [tau; f] per finger in FINGER_NAMES order,
    in the sensor frames) drive touch; ``contact_valid`` (n), when connected,
    must also confirm the contacts a grasp counts. ``plant_state`` is the
    hand-arm's [q; v]. ``desired_state`` ([q_d; v_d] in hand.ALL_JOINTS
    order, for the plant's desired-state input), ``phase``, ``status`` and
    ``done`` (1 when done or failed) come from state.
    """

    def __init__(self, config: GraspControllerConfig | None = None, *,
                 X_WBase: RigidTransform = RigidTransform()):
        super().__init__()
        config = GraspControllerConfig() if config is None else dataclasses.replace(config)
        config.p_W_target = list(config.p_W_target)   # a copy the caller cannot change
        config.validate()
        self._config = config
        self._kin = HandArmKinematics(X_WBase=X_WBase)
        self._shape = object_shape(config.object_name)
        self._p_WBase = X_WBase.translation()
        nq = len(hand.ALL_JOINTS)
        self._nq = nq
        self._q_home = np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS])
        open_ = np.array([hand.OPEN_HAND[j] for j in hand.HAND_JOINTS])
        closed = np.array([hand.CLOSED_HAND[j] for j in hand.HAND_JOINTS])
        self._q_open, self._q_sweep = open_, closed - open_
        self._finger_of_joint = np.array([hand.FINGER_NAMES.index(f)
                                          for f in hand.FINGER_NAMES
                                          for _ in hand.FINGER_JOINTS[f]])
        self._tip_bodies = [info.tip_body for info in hand.fingertip_infos()]

        self._X_WO_port = self.DeclareAbstractInputPort(
            "X_WO_estimate", AbstractValue.Make(RigidTransform()))
        self._estimate_valid_port = self.DeclareVectorInputPort("estimate_valid", 1)
        self._X_PO_port = self.DeclareAbstractInputPort(
            "X_PO_estimate", AbstractValue.Make(RigidTransform()))
        self._contact_valid_port = self.DeclareVectorInputPort("contact_valid", _N)
        self._wrenches_port = self.DeclareVectorInputPort("wrenches", 6 * _N)
        self._plant_state_port = self.DeclareVectorInputPort("plant_state", 2 * nq)

        self._desired = self.DeclareDiscreteState(
            np.concatenate([self._q_home, np.zeros(nq)]))
        self._memory = self.DeclareAbstractState(AbstractValue.Make(_Memory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, 0.0, self._update)

        self._desired_state_port = self.DeclareStateOutputPort("desired_state", self._desired)
        memory_ticket = {self.abstract_state_ticket(self._memory)}
        self._phase_port = self.DeclareAbstractOutputPort(
            "phase", lambda: AbstractValue.Make(""),
            lambda c, out: out.set_value(self._mem(c).phase),
            prerequisites_of_calc=memory_ticket)
        self._status_port = self.DeclareAbstractOutputPort(
            "status", lambda: AbstractValue.Make(""),
            lambda c, out: out.set_value(self._mem(c).status),
            prerequisites_of_calc=memory_ticket)
        self._done_port = self.DeclareVectorOutputPort(
            "done", 1,
            lambda c, out: out.SetAtIndex(0, float(self._mem(c).phase in ("done", "failed"))),
            prerequisites_of_calc=memory_ticket)

    # ---- helpers -------------------------------------------------------------
    @property
    def config(self) -> GraspControllerConfig:
        return self._config

    def _mem(self, context) -> _Memory:
        return context.get_abstract_state(self._memory).get_value()

    def _estimate(self, context) -> RigidTransform | None:
        if not self._X_WO_port.HasValue(context):
            return None
        if (self._estimate_valid_port.HasValue(context)
                and self._estimate_valid_port.Eval(context)[0] < 0.5):
            return None
        X = self._X_WO_port.Eval(context)
        if not np.all(np.isfinite(X.GetAsMatrix4())):
            return None
        return X

    def _ik(self, q_seed, X_WP: RigidTransform):
        return self._kin.solve_palm(q_seed, p_WQ=X_WP.translation(),
                                    axes=palm_axes_for(X_WP.rotation()))

    def _arm_traj(self, t0, q_arm_points, durations) -> PiecewisePolynomial:
        breaks = t0 + np.concatenate([[0.0], np.cumsum(durations)])
        samples = np.column_stack(q_arm_points)
        zero = np.zeros(len(hand.ARM_JOINTS))
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            breaks, samples, zero, zero)

    def _full_q(self, q_arm, closure):
        return np.concatenate([q_arm, self._q_open + closure[self._finger_of_joint]
                               * self._q_sweep])

    def _go(self, m: _Memory, t, phase, status, **changes) -> _Memory:
        return dataclasses.replace(m, phase=phase, status=status, t_phase=t, **changes)

    def _vertical_load(self, q, forces_S) -> float:
        """Sum over fingertips of the z force (W) the object applies."""
        load = 0.0
        for body, f_S in zip(self._tip_bodies, forces_S):
            load += (self._kin.frame_pose(q, body).rotation() @ f_S)[2]
        return load

    # ---- the update ----------------------------------------------------------
    def _update(self, context, state):
        cfg = self._config
        t = context.get_time()
        m = self._mem(context)
        x_d = context.get_discrete_state(self._desired).get_value()
        q_d_prev = x_d[:self._nq]
        x = self._plant_state_port.Eval(context)
        q = np.asarray(x[:self._nq])
        wrenches = np.asarray(self._wrenches_port.Eval(context)).reshape(_N, 6)
        forces = wrenches[:, 3:]
        magnitudes = np.linalg.norm(forces, axis=1)
        touching = magnitudes > cfg.contact_force
        confirmed = touching.copy()
        if self._contact_valid_port.HasValue(context):
            confirmed &= np.asarray(self._contact_valid_port.Eval(context)) > 0.5
        try:
            m = self._step_phase(context, m, t, q, q_d_prev, forces, magnitudes,
                                 touching, confirmed)
        except (RuntimeError, ValueError) as e:   # IK or input trouble: stop, say why
            m = self._go(m, t, "failed", f"{m.phase}: {e}")

        # Fingers: integrate the closure rates.
        closure = np.clip(m.closure + cfg.period * m.closure_rate, 0.0, _MAX_CLOSURE)
        m = dataclasses.replace(m, closure=closure)
        # Arm: trajectory plus integral action against gravity sag.
        if m.arm_traj is not None:
            q_arm = m.arm_traj.value(t).ravel()
            v_arm = m.arm_traj.EvalDerivative(t, 1).ravel() \
                if t < m.arm_traj.end_time() else np.zeros(len(q_arm))
        else:
            q_arm, v_arm = self._q_home[:len(hand.ARM_JOINTS)], np.zeros(len(hand.ARM_JOINTS))
        integral = m.arm_integral
        if m.phase not in ("place", "release", "failed"):
            n_arm = len(hand.ARM_JOINTS)
            integral = np.clip(integral + cfg.arm_integral_gain * cfg.period
                               * (q_arm - q[:n_arm]),
                               -cfg.arm_integral_limit, cfg.arm_integral_limit)
            m = dataclasses.replace(m, arm_integral=integral)
        q_d = self._full_q(q_arm + integral, closure)
        v_d = np.concatenate([v_arm, m.closure_rate[self._finger_of_joint] * self._q_sweep])
        in_range = (closure > 0.0) & (closure < _MAX_CLOSURE)
        v_d[len(hand.ARM_JOINTS):] *= in_range[self._finger_of_joint]
        state.get_mutable_discrete_state(self._desired).set_value(np.concatenate([q_d, v_d]))
        state.get_mutable_abstract_state(self._memory).set_value(m)

    def _step_phase(self, context, m, t, q, q_d_prev, forces, magnitudes, touching,
                    confirmed) -> _Memory:
        cfg = self._config
        elapsed = t - m.t_phase
        arm_done = m.arm_traj is None or t >= m.arm_traj.end_time()
        n_arm = len(hand.ARM_JOINTS)
        q_arm_now = q_d_prev[:n_arm] - m.arm_integral

        if m.phase == "observe":
            X_WO = self._estimate(context)
            if X_WO is None:
                return dataclasses.replace(m, valid_since=None)
            if m.valid_since is None:
                return dataclasses.replace(m, valid_since=t)
            if t - m.valid_since < cfg.observe_time:
                return m
            grasp = self._plan_grasp(X_WO, m.shift_W)
            q_seed = self._full_q(q_arm_now, m.closure)
            q_hover = self._checked_ik(q_seed, grasp.X_WP_hover, "hover")
            q_pre = self._checked_ik(q_hover, grasp.X_WP_pregrasp, "pre-grasp")
            traj = self._arm_traj(t, [q_arm_now, q_hover[:n_arm], q_pre[:n_arm]],
                                  [0.6 * cfg.pregrasp_duration, 0.4 * cfg.pregrasp_duration])
            return self._go(m, t, "pregrasp", "moving to the pre-grasp", arm_traj=traj,
                            X_WO=X_WO)

        if m.phase in ("pregrasp", "reopen"):
            if not arm_done or (m.phase == "reopen" and np.any(m.closure > 0)):
                return m
            X_WO = None if m.latched else self._estimate(context)
            X_WO = m.X_WO if X_WO is None else X_WO
            grasp = self._plan_grasp(X_WO, m.shift_W)
            q_grasp = self._checked_ik(self._full_q(q_arm_now, m.closure),
                                       grasp.X_WP_grasp, "grasp")
            traj = self._arm_traj(t, [q_arm_now, q_grasp[:n_arm]], [cfg.approach_duration])
            return self._go(m, t, "approach", "approaching the grasp", arm_traj=traj,
                            X_WO=X_WO, X_WP_plan=self._kin.palm_pose(q_grasp),
                            closure_rate=np.zeros(_N))

        if m.phase == "approach":
            if not arm_done:
                return m
            return self._go(m, t, "close", "closing until touch",
                            closure_rate=np.full(_N, 1.0 / cfg.close_duration),
                            contact_closure=np.full(_N, np.nan),
                            confirmed_seen=np.zeros(_N, dtype=bool))

        if m.phase == "close":
            contact = m.contact_closure.copy()
            newly = touching & np.isnan(contact)
            contact[newly] = m.closure[newly]
            rate = np.where(np.isnan(contact) & (m.closure < 1.0), 1.0 / cfg.close_duration, 0.0)
            m = dataclasses.replace(m, contact_closure=contact, closure_rate=rate,
                                    confirmed_seen=m.confirmed_seen | confirmed)
            if np.any(rate > 0):
                return m
            # A finger that touched counts even if it has bounced off since:
            # squeezing brings it back.
            found = ~np.isnan(contact) & m.confirmed_seen
            if found[_THUMB] and found.sum() >= 2:
                return self._go(m, t, "squeeze",
                                f"{int(found.sum())} contacts; squeezing", checked=False)
            return self._retry(m, t, q_arm_now, found)

        if m.phase in _HOLDING:
            holding = touching.sum() >= 2 and touching[_THUMB]
            lost_since = None if holding else (t if m.lost_since is None else m.lost_since)
            if lost_since is not None and t - lost_since >= cfg.lost_time:
                return self._retreat(m, t, q_arm_now, "failed",
                                     f"{m.phase}: lost the object ({int(touching.sum())} contacts)")
            m = dataclasses.replace(m, closure_rate=self._squeeze_rates(m, magnitudes),
                                    lost_since=lost_since)

        if m.phase == "squeeze":
            if not m.checked and elapsed >= cfg.regrasp_settle:
                m = dataclasses.replace(m, checked=True)
                offset, X_WO_now = self._grasp_offset(context, q, m)
                if offset > cfg.regrasp_threshold and m.regrasps < cfg.max_regrasps:
                    return self._regrasp(m, t, q_arm_now, X_WO_now, offset)
            if elapsed < cfg.squeeze_duration or not m.checked:
                return m
            q_plan = self._full_q(q_arm_now, m.closure)
            X_WP = self._kin.palm_pose(q_plan)
            X_WP_lift = RigidTransform(X_WP.rotation(),
                                       X_WP.translation() + [0, 0, cfg.lift_height])
            q_lift = self._checked_ik(q_plan, X_WP_lift, "lift")
            traj = self._arm_traj(t, [q_arm_now, q_lift[:n_arm]], [cfg.lift_duration])
            return self._go(m, t, "lift", "lifting", arm_traj=traj)

        if m.phase == "lift":
            if not arm_done or elapsed < cfg.lift_duration + 0.2:
                return m
            X_PO = self._X_PO_estimate(context, q, m)
            q_above = self._place_ik(q, X_PO, cfg.place_height, "above the target")
            traj = self._arm_traj(t, [q_arm_now, q_above[:n_arm]], [cfg.transport_duration])
            return self._go(m, t, "transport", "carrying to the target", arm_traj=traj,
                            X_PO=X_PO, load0=self._vertical_load(q, forces))

        if m.phase == "transport":
            if not arm_done:
                return m
            q_down = self._place_ik(q, m.X_PO, -cfg.place_overshoot, "the target")
            traj = self._arm_traj(t, [q_arm_now, q_down[:n_arm]], [cfg.place_duration])
            return self._go(m, t, "place", "lowering onto the table", arm_traj=traj)

        if m.phase == "place":
            load = self._vertical_load(q, forces)
            touched = m.load0 < 0 and load > cfg.touch_load_fraction * m.load0
            if not (touched or arm_done):
                return m
            hold = self._arm_traj(t, [q_arm_now, q_arm_now], [1e-3])
            why = ("the table took the load" if touched
                   else "lowered fully without feeling the table")
            return self._go(m, t, "release", f"releasing: {why}", arm_traj=hold,
                            closure_rate=np.full(_N, -1.0 / cfg.release_duration))

        if m.phase == "release":
            if np.any(m.closure > 0):
                return m
            return self._retreat(m, t, q_arm_now, "retreat", "retreating")

        if m.phase == "retreat":
            if arm_done:
                return self._go(m, t, "done", "placed; done")
            return m
        return m

    # ---- phase helpers -------------------------------------------------------
    def _plan_grasp(self, X_WO, shift_W):
        X = RigidTransform(X_WO.rotation(), X_WO.translation() + shift_W)
        try:
            return plan_side_grasp(X, self._shape, p_WBase=self._p_WBase,
                                   pregrasp_distance=self._config.pregrasp_distance)
        except ValueError as e:
            raise RuntimeError(str(e)) from e

    def _checked_ik(self, q_seed, X_WP, what):
        result = self._ik(q_seed, X_WP)
        if not result.success or result.position_error > 0.005:
            raise RuntimeError(f"no IK solution for the {what} pose "
                               f"(palm error {result.position_error * 1e3:.1f} mm)")
        return result.q

    def _place_ik(self, q, X_PO, height, what):
        p_PQ, p_WQ, z_P = place_target(X_PO, self._config.p_W_target, clearance=height)
        for tolerance in (0.01, 0.05, 0.15):
            result = self._kin.solve_palm(q, p_PQ=p_PQ, p_WQ=p_WQ,
                                          axes=(((z_P), (0.0, 0.0, 1.0)),),
                                          angle_tolerance=tolerance)
            if result.success and result.position_error < 0.002:
                return result.q
        raise RuntimeError(f"no IK solution placing the object at {what}")

    def _X_PO_estimate(self, context, q, m) -> RigidTransform:
        if self._X_PO_port.HasValue(context):
            X_PO = self._X_PO_port.Eval(context)
            if np.all(np.isfinite(X_PO.GetAsMatrix4())):
                return X_PO
        X_WO = self._estimate(context)
        X_WO = m.X_WO if X_WO is None else X_WO
        return self._kin.palm_pose(q).inverse() @ X_WO

    def _grasp_offset(self, context, q, m) -> tuple[float, RigidTransform | None]:
        """How far (m) the estimated object centre is from where the planned
        grasp expects it, in the palm frame and ignoring the object's up axis
        (a side grasp does not fix it); and the estimate X_WO now."""
        X_WO = self._estimate(context)
        if X_WO is None or m.X_WO is None or m.X_WP_plan is None:
            return 0.0, None
        X_WP = self._kin.palm_pose(q)
        X_PO_now = self._X_PO_estimate(context, q, m)
        X_PO_plan = m.X_WP_plan.inverse() @ m.X_WO
        d_P = X_PO_now.translation() - X_PO_plan.translation()
        z_P = X_PO_now.rotation().col(2)
        d_P = d_P - np.dot(d_P, z_P) * z_P
        return float(np.linalg.norm(d_P)), X_WP @ X_PO_now

    def _regrasp(self, m, t, q_arm_now, X_WO_now, offset) -> _Memory:
        """Reopens and re-plans from X_WO_now, latched: while the hand is
        open the estimate input may fall back on vision."""
        return self._reopen(m, t, q_arm_now,
                            f"re-grasp {m.regrasps + 1}: touch puts the object "
                            f"{offset * 1e3:.1f} mm from the planned grasp",
                            X_WO=X_WO_now, latched=True, shift_W=np.zeros(3),
                            regrasps=m.regrasps + 1)

    def _squeeze_rates(self, m, magnitudes) -> np.ndarray:
        cfg = self._config
        rate = np.clip(cfg.squeeze_gain * (cfg.grip_force - magnitudes),
                       -cfg.squeeze_rate_limit, cfg.squeeze_rate_limit)
        rate[np.isnan(m.contact_closure)] = 0.0     # fingers that found nothing stay put
        thumb_goal = m.contact_closure[_THUMB] + cfg.thumb_preload
        rate[_THUMB] = np.clip((thumb_goal - m.closure[_THUMB]) / cfg.period,
                               -cfg.squeeze_rate_limit, cfg.squeeze_rate_limit)
        return rate

    def _retry(self, m, t, q_arm_now, found) -> _Memory:
        cfg = self._config
        names = [f for f, ok in zip(hand.FINGER_NAMES, found) if ok] or ["none"]
        if m.retries >= cfg.max_retries:
            return self._retreat(m, t, q_arm_now, "failed",
                                 f"grasp failed after {m.retries} retries (contacts: {names})")
        R_WP = self._kin.palm_pose(self._full_q(q_arm_now, m.closure)).rotation()
        fingers = found.copy()
        fingers[_THUMB] = False
        if found[_THUMB] and not fingers.any():
            step = -R_WP.col(1)          # only the thumb touched: object on its side
        elif fingers.any() and not found[_THUMB]:
            step = R_WP.col(1)           # only fingers touched: object on their side
        else:
            step = R_WP.col(0)           # nothing touched: object further away
        shift = m.shift_W + cfg.retry_shift * np.array([step[0], step[1], 0.0])
        return self._reopen(m, t, q_arm_now, f"retry {m.retries + 1}: contacts {names}",
                            shift_W=shift, retries=m.retries + 1)

    def _reopen(self, m, t, q_arm_now, status, **changes) -> _Memory:
        """Opens the hand while the palm backs off regrasp_backoff along -x_P;
        the next approach is planned when both are done."""
        cfg = self._config
        q_now = self._full_q(q_arm_now, m.closure)
        X_WP = self._kin.palm_pose(q_now)
        X_back = RigidTransform(X_WP.rotation(), X_WP.translation()
                                - cfg.regrasp_backoff * X_WP.rotation().col(0))
        q_back = self._checked_ik(q_now, X_back, "back-off")
        traj = self._arm_traj(t, [q_arm_now, q_back[:len(hand.ARM_JOINTS)]],
                              [cfg.release_duration])
        return self._go(m, t, "reopen", status, arm_traj=traj,
                        closure_rate=np.full(_N, -1.0 / cfg.release_duration),
                        contact_closure=np.full(_N, np.nan), **changes)

    def _retreat(self, m, t, q_arm_now, phase, status) -> _Memory:
        cfg = self._config
        q_now = self._full_q(q_arm_now, m.closure)
        X_WP = self._kin.palm_pose(q_now)
        p = X_WP.translation() - cfg.retreat_distance * X_WP.rotation().col(0) + [0, 0, 0.05]
        result = self._ik(q_now, RigidTransform(X_WP.rotation(), p))
        q_arm_goal = result.q[:len(hand.ARM_JOINTS)] if result.success else q_arm_now
        traj = self._arm_traj(t, [q_arm_now, q_arm_goal], [cfg.retreat_duration])
        return self._go(m, t, phase, status, arm_traj=traj,
                        closure_rate=np.full(_N, -1.0 / cfg.release_duration))

    # ---- ports ---------------------------------------------------------------
    def get_X_WO_estimate_input_port(self):
        return self._X_WO_port

    def get_estimate_valid_input_port(self):
        return self._estimate_valid_port

    def get_X_PO_estimate_input_port(self):
        return self._X_PO_port

    def get_contact_valid_input_port(self):
        return self._contact_valid_port

    def get_wrenches_input_port(self):
        return self._wrenches_port

    def get_plant_state_input_port(self):
        return self._plant_state_port

    def get_desired_state_output_port(self):
        return self._desired_state_port

    def get_phase_output_port(self):
        return self._phase_port

    def get_status_output_port(self):
        return self._status_port

    def get_done_output_port(self):
        return self._done_port
