"""The grasp sequence as pure code: one ``Phase`` enum and one small function
per phase (no Systems).

``GraspSequencer.step(memory, inputs)`` advances a :class:`GraspMemory` by one
control tick; the ``GraspController`` system only reads its ports into a
:class:`GraspInputs`, calls it, and writes the result. Phases::

    observe -> pregrasp (-> probe) -> approach -> close (-> reopen -> approach ...)
    -> squeeze (-> reopen: re-grasp from touch) -> lift (-> regrip)
    -> transport -> place -> release -> retreat -> done; failed on any error.
"""

import dataclasses
import enum

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from fusion_systems import hand
from fusion_systems.grasping.kinematics import HandArmKinematics, palm_axes_for
from fusion_systems.grasping.poses import ObjectShape, place_target
from fusion_systems.grasping.selection import (PROBE_GAIN, candidate_grasps,
                                               felt_shift, predict_probe,
                                               probe_information, score_grasp)


class Phase(enum.StrEnum):
    """The controller's phases (their values are what logs and JSON hold)."""

    OBSERVE = "observe"
    PREGRASP = "pregrasp"
    PROBE = "probe"
    APPROACH = "approach"
    CLOSE = "close"
    REOPEN = "reopen"
    SQUEEZE = "squeeze"
    LIFT = "lift"
    REGRIP = "regrip"
    TRANSPORT = "transport"
    PLACE = "place"
    RELEASE = "release"
    RETREAT = "retreat"
    DONE = "done"
    FAILED = "failed"


# The phases with the object in the hand.
HOLDING = frozenset({Phase.SQUEEZE, Phase.LIFT, Phase.REGRIP, Phase.TRANSPORT,
                     Phase.PLACE})
# The phases with the object carried clear of the table.
CARRIED = frozenset({Phase.LIFT, Phase.REGRIP, Phase.TRANSPORT})
# The phases that end a trial.
FINAL = frozenset({Phase.DONE, Phase.FAILED})
# The phase in which the fingertip sensors are tared: the hand is open and
# still at home, in free space, as users re-zero before a grasp.
TARE = Phase.OBSERVE

_N = len(hand.FINGER_NAMES)
_N_ARM = len(hand.ARM_JOINTS)
_THUMB = hand.FINGER_NAMES.index("thumb")
# Squeezing may close past CLOSED_HAND, to this fraction of the sweep.
_MAX_CLOSURE = 1.2


@dataclasses.dataclass
class GraspControllerConfig:
    """Settings of the grasp sequence (SI units; times are simulated s)."""

    # The object to grasp (a name in fusion_systems.objects.OBJECT_NAMES).
    object_name: str = "can"
    # Where the object's footprint centre is to be set down (z: the table).
    p_W_target: list[float] = dataclasses.field(
        default_factory=lambda: [0.45, 0.15, 0.0])
    # Control period (s); outputs change only at these ticks.
    period: float = 0.01
    # A valid estimate must persist this long before the controller acts.
    observe_time: float = 0.2
    # Durations of the arm motions and of a finger's open-to-closed sweep.
    pregrasp_duration: float = 2.0
    approach_duration: float = 1.0
    close_duration: float = 1.5
    squeeze_duration: float = 0.8
    lift_duration: float = 1.0
    transport_duration: float = 1.5
    place_duration: float = 1.5
    release_duration: float = 0.6
    retreat_duration: float = 1.0
    # Palm stand-off of the pre-grasp, and the lift (m).
    pregrasp_distance: float = 0.07
    lift_height: float = 0.12
    # The object's base this high above the target at the end of transport.
    place_height: float = 0.04
    # The place trajectory aims this far below the table (touch stops it).
    place_overshoot: float = 0.01
    # Whether the lowering onto the table is planned again from the estimate
    # at the end of transport, so that motion in the hand while carrying (a
    # push) moves where the object is put; False: the whole placement is
    # planned from the estimate latched when transport begins.
    place_from_latest: bool = False
    retreat_distance: float = 0.08
    # |f| above this (N) is a contact.
    contact_force: float = 0.3
    # Normal force each finger (not the thumb, which opposes them) squeezes to.
    grip_force: float = 5.0
    # Closure rate per newton of force error (1/(N s)).
    squeeze_gain: float = 0.02
    # Limit of the squeeze's closure rate (1/s).
    squeeze_rate_limit: float = 0.3
    # The thumb closes this much (of its open-to-closed sweep) past contact.
    thumb_preload: float = 0.03
    # Holding fewer than two contacts (or no thumb) this long means dropped.
    lost_time: float = 0.15
    # Touch-down: the fingers carry less than this fraction of the lifted load.
    touch_load_fraction: float = 0.5
    # Retries after a closure that found too few contacts.
    max_retries: int = 2
    # Palm shift (m) per retry towards the side that touched.
    retry_shift: float = 0.015
    # After this much squeeze (s) the estimated object centre (palm frame)
    # is compared with where the plan expects it.
    regrasp_settle: float = 0.08
    # Further off than this (m, ignoring the object's up axis): re-grasp.
    regrasp_threshold: float = 0.005
    # The palm backs off this far (m) as the hand reopens.
    regrasp_backoff: float = 0.03
    # Re-grasps at most.
    max_regrasps: int = 2
    # In-hand re-grip once lifted (issue 11's in-hand re-grasp): these
    # fingers, one at a time, open by regrip_opening (of their sweep) over
    # regrip_duration, close again until touch, and squeeze back for
    # regrip_settle before the next one lets go; the thumb holds throughout,
    # so the contacts change while the object is held. Empty: no re-grip.
    regrip_fingers: list[str] = dataclasses.field(default_factory=list)
    regrip_opening: float = 0.15
    regrip_duration: float = 0.3
    regrip_settle: float = 0.4
    # Active touch (beyond the paper): when the planned grasp's predicted
    # contacts leave a direction free or weakly seen that a probe of the
    # object's near side would constrain (selection.PROBE_GAIN), this finger
    # (empty: never probe) curls to probe_closure at the pre-grasp, in free
    # space as fast as the hand opens (release_duration per sweep; closure
    # 1.0 puts a finger's tip on the palm's centre line, its sphere the
    # finger's foremost point), the palm advances towards the grasp over
    # probe_duration until the tip touches, holds probe_hold while the
    # rectifier takes the contact in, backs off to the pre-grasp and the
    # finger opens; the approach is then planned from the estimate moved to
    # where the tip touched.
    probe_finger: str = ""
    probe_closure: float = 1.0
    probe_duration: float = 3.0
    probe_hold: float = 0.3
    # Integral action (1/s) on the arm joints against gravity sag.
    arm_integral_gain: float = 3.0
    # Cap of the integral action (rad).
    arm_integral_limit: float = 0.05

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and not (np.isfinite(value) and value >= 0)):
                raise ValueError(
                    f"GraspControllerConfig.{field.name} must be a finite "
                    f"non-negative number, got {value!r}")
        if self.period <= 0:
            raise ValueError("GraspControllerConfig.period must be positive, "
                             f"got {self.period}")
        if (len(self.p_W_target) != 3
                or not np.all(np.isfinite(self.p_W_target))):
            raise ValueError("GraspControllerConfig.p_W_target must be 3 "
                             f"numbers, got {self.p_W_target!r}")
        self.p_W_target = [float(v) for v in self.p_W_target]
        fingers = [f for f in hand.FINGER_NAMES if f != "thumb"]
        if (not all(f in fingers for f in self.regrip_fingers)
                or len(set(self.regrip_fingers)) != len(self.regrip_fingers)):
            raise ValueError(
                "GraspControllerConfig.regrip_fingers must name distinct "
                f"fingers among {fingers} (the thumb holds), got "
                f"{self.regrip_fingers!r}")
        if self.probe_finger and self.probe_finger not in fingers:
            raise ValueError(
                "GraspControllerConfig.probe_finger must be empty (no "
                f"probe) or one of {fingers}, got {self.probe_finger!r}")
        if self.probe_finger and not 0.0 < self.probe_closure <= _MAX_CLOSURE:
            raise ValueError(
                "GraspControllerConfig.probe_closure must be in (0, "
                f"{_MAX_CLOSURE}], got {self.probe_closure}")


# What a set-down was planned from: the estimate latched when transport
# began, the one at the lowering (place_from_latest), or, when the arm
# cannot stand that one upright, its position with the latched one's
# orientation.
PLACE_PLANS = ("the estimate at transport's start",
               "the estimate at the lowering",
               "the estimate's position at the lowering, upright as at "
               "transport's start: its orientation cannot be set down upright")


def placing_phase(config: GraspControllerConfig) -> Phase:
    """The phase whose start latches the estimate the object is set down
    from: the lowering's with ``place_from_latest``, else transport's."""
    return Phase.PLACE if config.place_from_latest else Phase.TRANSPORT


@dataclasses.dataclass(frozen=True)
class GraspInputs:
    """What the sequencer reads at one tick.

    Attributes:
        t: the time (s).
        q: the hand-arm's joint angles (hand.ALL_JOINTS order).
        q_d_prev: the previous tick's commanded angles.
        forces_S: (n, 3) contact forces in the sensor frames (N).
        X_WO: the object estimate, None while there is no valid one.
        X_PO: the object estimate in the palm frame, None if not given.
    """

    t: float
    q: np.ndarray
    q_d_prev: np.ndarray
    forces_S: np.ndarray
    X_WO: RigidTransform | None = None
    X_PO: RigidTransform | None = None


@dataclasses.dataclass(frozen=True)
class GraspMemory:
    """The sequencer's state (replaced, never mutated)."""

    phase: Phase = Phase.OBSERVE
    status: str = "waiting for a valid object estimate"
    t_phase: float = 0.0
    arm_traj: PiecewisePolynomial | None = None
    closure: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(_N))
    closure_rate: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(_N))
    contact_closure: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(_N, np.nan))
    valid_since: float | None = None
    X_WO: RigidTransform | None = None
    X_PO: RigidTransform | None = None
    shift_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    retries: int = 0
    # The palm pose the current grasp was planned to close at; the re-grasps
    # made so far; whether this squeeze has been checked against the plan;
    # and whether X_WO was latched from touch (plan from it, not the input).
    X_WP_plan: RigidTransform | None = None
    regrasps: int = 0
    checked: bool = False
    latched: bool = False
    arm_integral: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(_N_ARM))
    load0: float = 0.0
    lost_since: float | None = None
    touched_seen: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(_N, dtype=bool))
    # The grasp last planned: its parameters and what its predicted
    # contacts leave free (the JSON record of :meth:`GraspSequencer.choose`).
    grasp_choice: dict | None = None
    # The re-grip: which of regrip_fingers lets go now, its stage ("open",
    # "close", "settle") and when that began.
    regrip: int = 0
    regrip_stage: str = "open"
    regrip_since: float = 0.0
    # Active touch: the probe's stage ("curl", "advance", "hold",
    # "retract", "release"), when that began, whether this trial has probed, and what
    # the probe planned and felt (the JSON record summary.json reports).
    probe_stage: str = ""
    probe_since: float = 0.0
    probed: bool = False
    # Which estimate the set-down was planned from (PLACE_PLANS; "": none
    # yet), which summary.json reports.
    place_plan: str = ""
    probe: dict | None = None


@dataclasses.dataclass(frozen=True)
class _Tick:
    """One tick's inputs with what every phase derives from them."""

    inputs: GraspInputs
    elapsed: float
    arm_done: bool
    q_arm_now: np.ndarray
    magnitudes: np.ndarray
    touching: np.ndarray


class GraspSequencer:
    """Grasps an upright object by touch, lifts it and places it upright.

    observe holds HOME until the estimate has been valid ``observe_time``;
    close closes each finger until |f| > contact_force (fewer than two
    contacts or no thumb: reopen and retry, shifted towards what touched);
    squeeze drives the fingers to grip_force, and after ``regrasp_settle``
    re-grasps from the (latched) estimate if it puts the object more than
    ``regrasp_threshold`` from the plan; place lowers until the fingers feel
    the table take the load. Arm motions are cubic joint-space trajectories
    between IK solutions of the robot's kinematic model.

    Each grasp is chosen among ``selection.candidate_grasps`` by what its
    predicted contacts on ``shape`` (the robot's model) tell
    (``selection.score_grasp``): the best one the arm reaches. A retry after
    a close that touched with too few fingers re-plans from the estimate
    (the rectifier's output, or the one latched from touch) moved along the
    pinch axis to agree with what the fingers felt (``selection.felt_shift``).
    """

    def __init__(self, config: GraspControllerConfig, shape: ObjectShape, *,
                 kinematics: HandArmKinematics, p_WBase: np.ndarray):
        self.config = config
        self._kin = kinematics
        self._shape = shape
        self._p_WBase = np.asarray(p_WBase, float)
        self.q_home = np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS])
        open_ = np.array([hand.OPEN_HAND[j] for j in hand.HAND_JOINTS])
        closed = np.array([hand.CLOSED_HAND[j] for j in hand.HAND_JOINTS])
        self._q_open, self._q_sweep = open_, closed - open_
        self._finger_of_joint = np.array([
            hand.FINGER_NAMES.index(f) for f in hand.FINGER_NAMES
            for _ in hand.FINGER_JOINTS[f]])
        self._tip_bodies = [info.tip_body for info in hand.fingertip_infos()]
        self._tip_radius = hand.TIP_RADIUS
        self._closures, self._p_PT = self._fingertip_sweeps()
        self._probe_finger = (hand.FINGER_NAMES.index(config.probe_finger)
                              if config.probe_finger else None)
        if self._probe_finger is not None:
            self._p_PT_probe = np.array([
                np.interp(config.probe_closure, self._closures,
                          self._p_PT[:, self._probe_finger, j])
                for j in range(3)])
        self._steps = {
            Phase.OBSERVE: self._observe, Phase.PREGRASP: self._plan_approach,
            Phase.REOPEN: self._plan_approach, Phase.PROBE: self._probe,
            Phase.APPROACH: self._approach,
            Phase.CLOSE: self._close, Phase.SQUEEZE: self._squeeze,
            Phase.LIFT: self._lift, Phase.REGRIP: self._regrip,
            Phase.TRANSPORT: self._transport,
            Phase.PLACE: self._place, Phase.RELEASE: self._release,
            Phase.RETREAT: self._retreat_done}

    def step(self, m: GraspMemory, inputs: GraspInputs
             ) -> tuple[GraspMemory, np.ndarray]:
        """Advances one tick; returns the new memory and the desired state
        [q_d; v_d] in hand.ALL_JOINTS order."""
        cfg = self.config
        magnitudes = np.linalg.norm(inputs.forces_S, axis=1)
        tick = _Tick(
            inputs=inputs, elapsed=inputs.t - m.t_phase,
            arm_done=m.arm_traj is None or inputs.t >= m.arm_traj.end_time(),
            q_arm_now=inputs.q_d_prev[:_N_ARM] - m.arm_integral,
            magnitudes=magnitudes, touching=magnitudes > cfg.contact_force)
        try:
            if m.phase in HOLDING:
                m = self._hold(m, tick)
            if m.phase in self._steps:
                m = self._steps[m.phase](m, tick)
        except (RuntimeError, ValueError) as e:  # IK or input trouble: say why
            m = self._go(m, inputs.t, Phase.FAILED, f"{m.phase}: {e}")
        return self._command(m, inputs)

    # ---- the command --------------------------------------------------------
    def _command(self, m: GraspMemory, inputs: GraspInputs):
        cfg = self.config
        t = inputs.t
        closure = np.clip(m.closure + cfg.period * m.closure_rate, 0.0,
                          _MAX_CLOSURE)
        m = dataclasses.replace(m, closure=closure)
        if m.arm_traj is not None:
            q_arm = m.arm_traj.value(t).ravel()
            v_arm = (m.arm_traj.EvalDerivative(t, 1).ravel()
                     if t < m.arm_traj.end_time() else np.zeros(len(q_arm)))
        else:
            q_arm, v_arm = self.q_home[:_N_ARM], np.zeros(_N_ARM)
        integral = m.arm_integral
        if m.phase not in (Phase.PLACE, Phase.RELEASE, Phase.FAILED):
            integral = np.clip(
                integral + cfg.arm_integral_gain * cfg.period
                * (q_arm - inputs.q[:_N_ARM]),
                -cfg.arm_integral_limit, cfg.arm_integral_limit)
            m = dataclasses.replace(m, arm_integral=integral)
        q_d = self._full_q(q_arm + integral, closure)
        v_d = np.concatenate([
            v_arm, m.closure_rate[self._finger_of_joint] * self._q_sweep])
        in_range = (closure > 0.0) & (closure < _MAX_CLOSURE)
        v_d[_N_ARM:] *= in_range[self._finger_of_joint]
        return m, np.concatenate([q_d, v_d])

    # ---- one function per phase ----------------------------------------------
    def _observe(self, m, k: _Tick):
        t, X_WO = k.inputs.t, k.inputs.X_WO
        if X_WO is None:
            return dataclasses.replace(m, valid_since=None)
        if m.valid_since is None:
            return dataclasses.replace(m, valid_since=t)
        if t - m.valid_since < self.config.observe_time:
            return m
        grasp, choice, (q_hover, q_pre) = self._plan_grasp(
            X_WO, m.shift_W, self._full_q(k.q_arm_now, m.closure),
            ("hover", "pre-grasp"))
        duration = self.config.pregrasp_duration
        traj = self._arm_traj(t, [k.q_arm_now, q_hover[:_N_ARM], q_pre[:_N_ARM]],
                              [0.6 * duration, 0.4 * duration])
        return self._go(m, t, Phase.PREGRASP, "moving to the pre-grasp",
                        arm_traj=traj, X_WO=X_WO, grasp_choice=choice)

    def _plan_approach(self, m, k: _Tick):
        """pregrasp and reopen: once the arm (and the opening hand) is done,
        plan the approach from the estimate (or the latched one); the first
        time, probe first when the plan says a probe would tell more."""
        if not k.arm_done or (m.phase == Phase.REOPEN and np.any(m.closure > 0)):
            return m
        X_WO = None if m.latched else k.inputs.X_WO
        X_WO = m.X_WO if X_WO is None else X_WO
        grasp, choice, (q_grasp,) = self._plan_grasp(
            X_WO, m.shift_W, self._full_q(k.q_arm_now, m.closure), ("grasp",))
        probe = choice.get("probe")
        if not m.probed and probe is not None and probe["planned"]:
            rate = np.zeros(_N)
            rate[self._probe_finger] = 1.0 / self.config.release_duration
            return self._go(
                m, k.inputs.t, Phase.PROBE,
                f"probing: the {self.config.probe_finger} curls",
                X_WO=X_WO, X_WP_plan=self._kin.palm_pose(q_grasp),
                grasp_choice=choice, closure_rate=rate, probe_stage="curl",
                probe_since=k.inputs.t, probe=dict(probe))
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_grasp[:_N_ARM]],
                              [self.config.approach_duration])
        return self._go(m, k.inputs.t, Phase.APPROACH, "approaching the grasp",
                        arm_traj=traj, X_WO=X_WO,
                        X_WP_plan=self._kin.palm_pose(q_grasp),
                        closure_rate=np.zeros(_N), grasp_choice=choice)

    def _probe(self, m, k: _Tick):
        """Active touch: curl the probe finger, advance the palm towards the
        grasp until its tip touches, hold, back off to the pre-grasp (the
        curled tip moves forward as the finger opens), open it; then plan
        the approach from the estimate moved along the approach to where
        the tip touched."""
        cfg = self.config
        f, t = self._probe_finger, k.inputs.t
        rate = np.zeros(_N)
        stage, touching = m.probe_stage, bool(k.touching[f])
        if stage == "curl" and not touching:
            if m.closure[f] < cfg.probe_closure - 1e-9:
                rate[f] = min(1.0 / cfg.release_duration,
                              (cfg.probe_closure - m.closure[f]) / cfg.period)
                return dataclasses.replace(m, closure_rate=rate)
            q_grasp = self._checked_ik(self._full_q(k.q_arm_now, m.closure),
                                       m.X_WP_plan, "probe")
            traj = self._arm_traj(t, [k.q_arm_now, q_grasp[:_N_ARM]],
                                  [cfg.probe_duration])
            return dataclasses.replace(
                m, closure_rate=rate, arm_traj=traj, probe_stage="advance",
                probe_since=t, status=f"probing: the palm advances until the "
                f"{cfg.probe_finger} touches")
        if stage in ("curl", "advance") and (touching or k.arm_done):
            return self._probe_felt(m, k, touching)
        if stage == "advance" or (stage == "hold"
                                  and t - m.probe_since < cfg.probe_hold):
            return m
        if stage == "hold":
            X_WP_plan = m.X_WP_plan
            X_WP_back = RigidTransform(
                X_WP_plan.rotation(), X_WP_plan.translation()
                - cfg.pregrasp_distance * X_WP_plan.rotation().col(0))
            q_back = self._checked_ik(self._full_q(k.q_arm_now, m.closure),
                                      X_WP_back, "probe's back-off")
            traj = self._arm_traj(t, [k.q_arm_now, q_back[:_N_ARM]],
                                  [cfg.release_duration])
            return dataclasses.replace(m, probe_stage="retract", arm_traj=traj,
                                       probe_since=t,
                                       status="probing: backing off")
        if stage == "retract" and not k.arm_done:
            return m
        if m.closure[f] > 0:
            rate[f] = -1.0 / cfg.release_duration
            return dataclasses.replace(m, closure_rate=rate,
                                       probe_stage="release")
        return self._plan_approach(
            dataclasses.replace(m, probed=True, probe_stage="",
                                closure_rate=rate), k)

    def _probe_felt(self, m, k: _Tick, touching: bool):
        """The probe's tip touched (or its advance ended): hold the palm
        where the encoders put it, and move the estimate along the approach
        by how much nearer the tip touched than the plan predicted."""
        cfg = self.config
        X_WP = self._kin.palm_pose(k.inputs.q)
        x_P = m.X_WP_plan.rotation().col(0)
        remaining = float((m.X_WP_plan.translation() - X_WP.translation()) @ x_P)
        advance = cfg.pregrasp_distance - remaining
        felt = {"touched": touching, "advance_mm": round(1e3 * advance, 2)}
        X_WO = m.X_WO
        predicted = m.probe["predicted_advance_mm"]
        if touching and predicted is not None:
            nearer = 1e-3 * predicted - advance
            X_WO = RigidTransform(X_WO.rotation(),
                                  X_WO.translation() - nearer * x_P)
            felt["estimate_moved_mm"] = round(-1e3 * nearer, 2)
        q_meas = k.inputs.q[:_N_ARM]
        hold = (self._arm_traj(k.inputs.t, [q_meas, q_meas], [1e-3])
                if touching else m.arm_traj)
        return dataclasses.replace(
            m, closure_rate=np.zeros(_N), arm_traj=hold, X_WO=X_WO,
            latched=m.latched or touching,
            probe_stage="hold" if touching else "retract",
            probe_since=k.inputs.t, probe={**m.probe, **felt},
            status=(f"probing: the {cfg.probe_finger} touches" if touching
                    else "probing: the advance found nothing"))

    def probing(self, m: GraspMemory) -> bool:
        """Whether the probe finger is out to touch (its contacts are the
        probe's): curling, advancing or holding (not backing off, when the
        contact slides off the tip)."""
        return m.phase == Phase.PROBE and m.probe_stage in ("curl", "advance",
                                                             "hold")

    def _approach(self, m, k: _Tick):
        if not k.arm_done:
            return m
        return self._go(m, k.inputs.t, Phase.CLOSE, "closing until touch",
                        closure_rate=np.full(_N, 1.0 / self.config.close_duration),
                        contact_closure=np.full(_N, np.nan),
                        touched_seen=np.zeros(_N, dtype=bool))

    def _close(self, m, k: _Tick):
        contact = m.contact_closure.copy()
        newly = k.touching & np.isnan(contact)
        contact[newly] = m.closure[newly]
        rate = np.where(np.isnan(contact) & (m.closure < 1.0),
                        1.0 / self.config.close_duration, 0.0)
        m = dataclasses.replace(m, contact_closure=contact, closure_rate=rate,
                                touched_seen=m.touched_seen | k.touching)
        if np.any(rate > 0):
            return m
        # A finger that touched counts even if it has bounced off since:
        # squeezing brings it back.
        found = ~np.isnan(contact) & m.touched_seen
        if found[_THUMB] and found.sum() >= 2:
            return self._go(m, k.inputs.t, Phase.SQUEEZE,
                            f"{int(found.sum())} contacts; squeezing",
                            checked=False)
        return self._retry(m, k, found)

    def _hold(self, m, k: _Tick):
        """Every holding phase: fail when the object is lost, else squeeze."""
        holding = k.touching.sum() >= 2 and k.touching[_THUMB]
        t = k.inputs.t
        lost_since = None if holding else (
            t if m.lost_since is None else m.lost_since)
        if lost_since is not None and t - lost_since >= self.config.lost_time:
            return self._retreat(
                m, k, Phase.FAILED,
                f"{m.phase}: lost the object ({int(k.touching.sum())} contacts)")
        return dataclasses.replace(
            m, closure_rate=self._squeeze_rates(m, k.magnitudes),
            lost_since=lost_since)

    def _squeeze(self, m, k: _Tick):
        cfg = self.config
        if not m.checked and k.elapsed >= cfg.regrasp_settle:
            m = dataclasses.replace(m, checked=True)
            offset, X_WO_now = self._grasp_offset(m, k)
            if offset > cfg.regrasp_threshold and m.regrasps < cfg.max_regrasps:
                return self._reopen(
                    m, k, f"re-grasp {m.regrasps + 1}: touch puts the object "
                    f"{offset * 1e3:.1f} mm from the planned grasp",
                    X_WO=X_WO_now, latched=True, shift_W=np.zeros(3),
                    regrasps=m.regrasps + 1)
        if k.elapsed < cfg.squeeze_duration or not m.checked:
            return m
        q_plan = self._full_q(k.q_arm_now, m.closure)
        X_WP = self._kin.palm_pose(q_plan)
        X_WP_lift = RigidTransform(X_WP.rotation(),
                                   X_WP.translation() + [0, 0, cfg.lift_height])
        q_lift = self._checked_ik(q_plan, X_WP_lift, "lift")
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_lift[:_N_ARM]],
                              [cfg.lift_duration])
        return self._go(m, k.inputs.t, Phase.LIFT, "lifting", arm_traj=traj)

    def _lift(self, m, k: _Tick):
        cfg = self.config
        if not k.arm_done or k.elapsed < cfg.lift_duration + 0.2:
            return m
        if cfg.regrip_fingers:
            return self._go(m, k.inputs.t, Phase.REGRIP,
                            f"re-gripping: {cfg.regrip_fingers[0]} lets go",
                            regrip=0, regrip_stage="open",
                            regrip_since=k.inputs.t)
        return self._start_transport(m, k)

    def _regrip(self, m, k: _Tick):
        """One finger at a time: open, close until touch, settle; then the
        next, and after the last, transport (planned from the estimate the
        new contacts gave). The others squeeze as in every holding phase."""
        cfg = self.config
        name = cfg.regrip_fingers[m.regrip]
        finger = hand.FINGER_NAMES.index(name)
        t = k.inputs.t
        since = t - m.regrip_since
        rate = m.closure_rate.copy()
        if m.regrip_stage == "open":
            if since < cfg.regrip_duration:
                rate[finger] = -cfg.regrip_opening / cfg.regrip_duration
                return dataclasses.replace(m, closure_rate=rate)
            return dataclasses.replace(
                m, regrip_stage="close", regrip_since=t,
                status=f"re-gripping: {name} closes again")
        if m.regrip_stage == "close":
            # Back in touch, or as long as the sweep to the closed hand takes.
            if not k.touching[finger] and since < cfg.close_duration:
                rate[finger] = 1.0 / cfg.close_duration
                return dataclasses.replace(m, closure_rate=rate)
            contact = m.contact_closure.copy()
            contact[finger] = m.closure[finger]
            return dataclasses.replace(
                m, regrip_stage="settle", regrip_since=t,
                contact_closure=contact,
                status=(f"re-gripping: {name} " + (
                    "touches again" if k.touching[finger]
                    else "found nothing")))
        if since < cfg.regrip_settle:
            return m
        if m.regrip + 1 < len(cfg.regrip_fingers):
            following = cfg.regrip_fingers[m.regrip + 1]
            return dataclasses.replace(
                m, regrip=m.regrip + 1, regrip_stage="open", regrip_since=t,
                status=f"re-gripping: {following} lets go")
        return self._start_transport(m, k)

    def _start_transport(self, m, k: _Tick):
        cfg = self.config
        X_PO = self._X_PO_estimate(m, k)
        q_above = self._place_ik(k.inputs.q, X_PO, cfg.place_height,
                                 "above the target")
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_above[:_N_ARM]],
                              [cfg.transport_duration])
        return self._go(m, k.inputs.t, Phase.TRANSPORT, "carrying to the target",
                        arm_traj=traj, X_PO=X_PO, place_plan=PLACE_PLANS[0],
                        load0=self._vertical_load(k.inputs))

    def _transport(self, m, k: _Tick):
        if not k.arm_done:
            return m
        plans = [(m.X_PO, m.place_plan)]
        if self.config.place_from_latest:
            X_PO_now = self._X_PO_estimate(m, k)
            # An object turned in the hand past what the arm can set upright
            # is set down where it now is, as upright as planned before.
            plans[:0] = [(X_PO_now, PLACE_PLANS[1]),
                         (RigidTransform(m.X_PO.rotation(), X_PO_now.translation()),
                          PLACE_PLANS[2])]
        for X_PO, plan in plans[:-1]:
            try:
                q_down = self._place_ik(k.inputs.q, X_PO,
                                        -self.config.place_overshoot, "the target")
                break
            except RuntimeError:
                continue
        else:
            X_PO, plan = plans[-1]
            q_down = self._place_ik(k.inputs.q, X_PO, -self.config.place_overshoot,
                                    "the target")
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_down[:_N_ARM]],
                              [self.config.place_duration])
        return self._go(m, k.inputs.t, Phase.PLACE,
                        f"lowering onto the table, planned from {plan}",
                        arm_traj=traj, X_PO=X_PO, place_plan=plan)

    def _place(self, m, k: _Tick):
        load = self._vertical_load(k.inputs)
        touched = m.load0 < 0 and load > self.config.touch_load_fraction * m.load0
        if not (touched or k.arm_done):
            return m
        hold = self._arm_traj(k.inputs.t, [k.q_arm_now, k.q_arm_now], [1e-3])
        why = ("the table took the load" if touched
               else "lowered fully without feeling the table")
        return self._go(m, k.inputs.t, Phase.RELEASE, f"releasing: {why}",
                        arm_traj=hold, closure_rate=np.full(
                            _N, -1.0 / self.config.release_duration))

    def _release(self, m, k: _Tick):
        if np.any(m.closure > 0):
            return m
        return self._retreat(m, k, Phase.RETREAT, "retreating")

    def _retreat_done(self, m, k: _Tick):
        if k.arm_done:
            return self._go(m, k.inputs.t, Phase.DONE, "placed; done")
        return m

    # ---- helpers -------------------------------------------------------------
    def _go(self, m, t, phase: Phase, status: str, **changes) -> GraspMemory:
        return dataclasses.replace(m, phase=phase, status=status, t_phase=t,
                                   **changes)

    def _full_q(self, q_arm, closure):
        return np.concatenate([
            q_arm, self._q_open + closure[self._finger_of_joint] * self._q_sweep])

    def _arm_traj(self, t0, q_arm_points, durations) -> PiecewisePolynomial:
        breaks = t0 + np.concatenate([[0.0], np.cumsum(durations)])
        zero = np.zeros(_N_ARM)
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            breaks, np.column_stack(q_arm_points), zero, zero)

    def _vertical_load(self, inputs: GraspInputs) -> float:
        """Sum over fingertips of the z force (W) the object applies."""
        return float(sum(
            (self._kin.frame_pose(inputs.q, body).rotation() @ f_S)[2]
            for body, f_S in zip(self._tip_bodies, inputs.forces_S)))

    def _fingertip_sweeps(self) -> tuple[np.ndarray, np.ndarray]:
        """The closures (N,) and each fingertip sphere's centre p_PT
        (N, n, 3) in P along the hand's closing sweep, in the robot's
        kinematic model (the palm's pose does not matter)."""
        closures = np.linspace(0.0, _MAX_CLOSURE, 61)
        tip_center_S = np.asarray(hand.TIP_CENTER_S, float)
        p_PT = np.empty((len(closures), _N, 3))
        for i, c in enumerate(closures):
            q = self._full_q(self.q_home[:_N_ARM], np.full(_N, c))
            X_PW = self._kin.palm_pose(q).inverse()
            for j, body in enumerate(self._tip_bodies):
                p_PT[i, j] = (X_PW @ self._kin.frame_pose(q, body)) @ tip_center_S
        return closures, p_PT

    def choose(self, X_WO: RigidTransform) -> list[tuple]:
        """The candidate grasps of an object estimated at ``X_WO``, best
        first: ``(record, SideGrasp, GraspScore)``, the record what
        summary.json reports of the chosen one. The order: feasible (the
        thumb and a finger predicted to touch) first, then fewer free
        directions, then the candidates' own order (the nominal grasp
        first). A better constrained weakest direction alone does not
        displace the nominal grasp: preferring it moved the can's grasp
        12 mm deeper and 7.5 mm lower, where the fit slid along the can's
        free axis (Sweep seed 0: 39.6 mm fused over the hold and placed
        5.4 mm off, against 18.1 mm and 3.3 mm with the nominal grasp)."""
        try:
            candidates = candidate_grasps(
                X_WO, self._shape, p_WBase=self._p_WBase,
                pregrasp_distance=self.config.pregrasp_distance)
        except ValueError as e:
            raise RuntimeError(str(e)) from e
        scored = []
        for params, grasp in candidates:
            X_PO = grasp.X_WP_grasp.inverse() @ X_WO
            score = score_grasp(self._shape, X_PO, self._closures, self._p_PT,
                                self._tip_radius, thumb=_THUMB)
            record = {**params, "free_directions": list(score.free_directions),
                      **self._probe_plan(X_PO, score),
                      "predicted_contacts": [
                          f for f, ok in zip(hand.FINGER_NAMES,
                                             score.contacts.found) if ok],
                      "weakest_information": round(score.weakest, 6),
                      "candidates": len(candidates)}
            scored.append((record, grasp, score))
        scored.sort(key=lambda c: (not c[2].feasible, len(c[2].free_directions)))
        return scored

    def _probe_plan(self, X_PO, score) -> dict:
        """The probe of the grasp whose palm frame P holds the object at
        ``X_PO``: {"probe": {...}}, or {} without a probe finger. It is
        planned when the tip is predicted to touch and the contact to leave
        fewer directions free or the weakest PROBE_GAIN times better seen."""
        if self._probe_finger is None:
            return {}
        probe = predict_probe(self._shape, X_PO, self._p_PT_probe,
                              self._tip_radius, self.config.pregrasp_distance)
        after, weakest = probe_information(score, probe, self._shape)
        found = bool(probe.found[0])
        return {"probe": {
            "finger": self.config.probe_finger,
            "planned": found and (
                len(after) < len(score.free_directions)
                or weakest >= PROBE_GAIN * score.weakest),
            "predicted_advance_mm": (round(1e3 * float(probe.closure[0]), 2)
                                     if found else None),
            "free_directions_after": list(after),
            "weakest_information_after": round(weakest, 6)}}

    def _plan_grasp(self, X_WO, shift_W, q_seed, poses):
        """The best reachable candidate grasp (:meth:`choose`) of the object
        at ``X_WO`` moved by ``shift_W``: (SideGrasp, its record, the IK
        solutions of ``poses``, each a "hover", "pre-grasp" or "grasp",
        solved in turn from ``q_seed``)."""
        X = RigidTransform(X_WO.rotation(), X_WO.translation() + shift_W)
        attribute = {"hover": "X_WP_hover", "pre-grasp": "X_WP_pregrasp",
                     "grasp": "X_WP_grasp"}
        error = None
        for rank, (record, grasp, _) in enumerate(self.choose(X)):
            try:
                q, solutions = q_seed, []
                for what in poses:
                    q = self._checked_ik(q, getattr(grasp, attribute[what]), what)
                    solutions.append(q)
            except RuntimeError as e:
                error = error or e
                continue
            return grasp, {**record, "rank": rank}, tuple(solutions)
        raise error

    def _checked_ik(self, q_seed, X_WP, what):
        result = self._kin.solve_palm(q_seed, p_WQ=X_WP.translation(),
                                      axes=palm_axes_for(X_WP.rotation()))
        if not result.success or result.position_error > 0.005:
            raise RuntimeError(
                f"no IK solution for the {what} pose "
                f"(palm error {result.position_error * 1e3:.1f} mm)")
        return result.q

    def _place_ik(self, q, X_PO, height, what):
        p_PQ, p_WQ, z_P = place_target(X_PO, self.config.p_W_target,
                                       clearance=height)
        for tolerance in (0.01, 0.05, 0.15):
            result = self._kin.solve_palm(q, p_PQ=p_PQ, p_WQ=p_WQ,
                                          axes=((z_P, (0.0, 0.0, 1.0)),),
                                          angle_tolerance=tolerance)
            if result.success and result.position_error < 0.002:
                return result.q
        raise RuntimeError(f"no IK solution placing the object at {what}")

    def _X_PO_estimate(self, m, k: _Tick) -> RigidTransform:
        if k.inputs.X_PO is not None:
            return k.inputs.X_PO
        X_WO = m.X_WO if k.inputs.X_WO is None else k.inputs.X_WO
        return self._kin.palm_pose(k.inputs.q).inverse() @ X_WO

    def _grasp_offset(self, m, k: _Tick) -> tuple[float, RigidTransform | None]:
        """How far (m) the estimated object centre is from where the planned
        grasp expects it, in the palm frame and ignoring the object's up axis
        (a side grasp does not fix it); and the estimate X_WO now."""
        if k.inputs.X_WO is None or m.X_WO is None or m.X_WP_plan is None:
            return 0.0, None
        X_PO_now = self._X_PO_estimate(m, k)
        X_PO_plan = m.X_WP_plan.inverse() @ m.X_WO
        d_P = X_PO_now.translation() - X_PO_plan.translation()
        z_P = X_PO_now.rotation().col(2)
        d_P = d_P - np.dot(d_P, z_P) * z_P
        return (float(np.linalg.norm(d_P)),
                self._kin.palm_pose(k.inputs.q) @ X_PO_now)

    def _squeeze_rates(self, m, magnitudes) -> np.ndarray:
        cfg = self.config
        rate = np.clip(cfg.squeeze_gain * (cfg.grip_force - magnitudes),
                       -cfg.squeeze_rate_limit, cfg.squeeze_rate_limit)
        rate[np.isnan(m.contact_closure)] = 0.0  # fingers that found nothing
        thumb_goal = m.contact_closure[_THUMB] + cfg.thumb_preload
        rate[_THUMB] = np.clip((thumb_goal - m.closure[_THUMB]) / cfg.period,
                               -cfg.squeeze_rate_limit, cfg.squeeze_rate_limit)
        return rate

    def _retry(self, m, k: _Tick, found) -> GraspMemory:
        cfg = self.config
        names = [f for f, ok in zip(hand.FINGER_NAMES, found) if ok] or ["none"]
        if m.retries >= cfg.max_retries:
            return self._retreat(
                m, k, Phase.FAILED,
                f"grasp failed after {m.retries} retries (contacts: {names})")
        X_WP = self._kin.palm_pose(self._full_q(k.q_arm_now, m.closure))
        R_WP = X_WP.rotation()
        # What was learnt: the estimate (the one latched from touch, else the
        # rectifier's output, fused when it has fitted) moved along the
        # pinch axis until the hull meets the tips that touched and clears
        # those that swept through.
        X_WO = m.X_WO if m.latched or k.inputs.X_WO is None else k.inputs.X_WO
        if X_WO is not None and found.any():
            felt = np.where(found, m.contact_closure, np.nan)
            s = felt_shift(self._shape, X_WP.inverse() @ X_WO, self._closures,
                           self._p_PT, self._tip_radius, felt,
                           np.array([0.0, 1.0, 0.0]),
                           swept_to=float(m.closure.max()))
            if s is not None:
                X_WO_felt = RigidTransform(
                    X_WO.rotation(), X_WO.translation() + s * R_WP.col(1))
                return self._reopen(
                    m, k, f"retry {m.retries + 1}: contacts {names}; the "
                    f"estimate moved {s * 1e3:.1f} mm along the pinch to "
                    "meet them", X_WO=X_WO_felt, latched=True,
                    shift_W=np.zeros(3), retries=m.retries + 1)
        fingers = found.copy()
        fingers[_THUMB] = False
        if found[_THUMB] and not fingers.any():
            step = -R_WP.col(1)  # only the thumb touched: object on its side
        elif fingers.any() and not found[_THUMB]:
            step = R_WP.col(1)   # only fingers touched: object on their side
        else:
            step = R_WP.col(0)   # nothing touched: object further away
        shift = m.shift_W + cfg.retry_shift * np.array([step[0], step[1], 0.0])
        return self._reopen(m, k, f"retry {m.retries + 1}: contacts {names}",
                            shift_W=shift, retries=m.retries + 1)

    def _reopen(self, m, k: _Tick, status, **changes) -> GraspMemory:
        """Opens the hand while the palm backs off regrasp_backoff along -x_P;
        the next approach is planned when both are done."""
        cfg = self.config
        q_now = self._full_q(k.q_arm_now, m.closure)
        X_WP = self._kin.palm_pose(q_now)
        X_back = RigidTransform(X_WP.rotation(), X_WP.translation()
                                - cfg.regrasp_backoff * X_WP.rotation().col(0))
        q_back = self._checked_ik(q_now, X_back, "back-off")
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_back[:_N_ARM]],
                              [cfg.release_duration])
        return self._go(m, k.inputs.t, Phase.REOPEN, status, arm_traj=traj,
                        closure_rate=np.full(_N, -1.0 / cfg.release_duration),
                        contact_closure=np.full(_N, np.nan), **changes)

    def _retreat(self, m, k: _Tick, phase: Phase, status) -> GraspMemory:
        cfg = self.config
        q_now = self._full_q(k.q_arm_now, m.closure)
        X_WP = self._kin.palm_pose(q_now)
        p = (X_WP.translation() - cfg.retreat_distance * X_WP.rotation().col(0)
             + [0, 0, 0.05])
        result = self._kin.solve_palm(q_now, p_WQ=p,
                                      axes=palm_axes_for(X_WP.rotation()))
        q_arm_goal = result.q[:_N_ARM] if result.success else k.q_arm_now
        traj = self._arm_traj(k.inputs.t, [k.q_arm_now, q_arm_goal],
                              [cfg.retreat_duration])
        return self._go(m, k.inputs.t, phase, status, arm_traj=traj,
                        closure_rate=np.full(_N, -1.0 / cfg.release_duration))
