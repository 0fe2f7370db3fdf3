"""Contact localisation accuracy: the hand grasps objects on the table in
simulation; each fingertip contact that the robot's sensing chain localises
is compared with Drake's ContactResults.

The arm is placed by inverse kinematics with the palm facing the object from
the side (thumb opposing the three fingers across the object); the fingers
close by ramping their PD targets until each tip feels 0.3 N, then hold at
``q_contact + delta`` with ``delta`` tuned, per finger, until the measured
force is near the requested grip force (the thumb's target is the sum of the
fingers' it opposes). The statistics count the contacts whose force in
ContactResults is at least 1 N. Point contact everywhere (tips: sphere
r = 9.5 mm, 1e6 N/m; objects: 1e6 N/m), so each tip-object pair has one
contact point; the penetration (F / 5e5 N/m, 10 um at 5 N) is not modelled by
the localiser and is part of the measured error. Drake's contact point is the
midpoint of the overlap, about half the penetration inside the tip surface.

The robot's chain, per condition, in the same simulation: FingertipForceSensors
(raw wrench) -> WrenchCompensator (its tip model, tared at 0.1 s with the hand
open in free space) -> ContactLocaliser (its tip surface model) on the
forward kinematics of JointEncoders' readings through HandArmKinematics
(its kinematic model). Conditions: ``ideal`` (no error anywhere), ``nano17``
(the Nano17's noise and quantisation), each realistic error source alone on
top of ``nano17``, and ``all``. The errors are reported in the palm frame P
(what the pose rectifier fits, with the robot's own palm pose) and in W.
The paper's real sensor: 0.266 mm (Bimbo et al., Section III-B).

Compliant tips (``compliant_tips``, ``compliant_tips_all``, and both with the
localiser's pad model, ``compliant_tips_pad_model*``) run in a second
simulation of hand_arm_compliant.sdf under hydroelastic_with_fallback; the
truth is then each patch's centroid (on the object's surface). ``--lift``
also raises the gripped can with both tip models.

Usage:
    python benchmarks/contact_localisation.py [--tiny] [--lift] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import (AddRigidHydroelasticProperties, ProximityProperties,
                              RoleAssign)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, ContactModel,
                                     MultibodyPlant)
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from fusion_systems import hand, objects
from fusion_systems.contact_sensing import configs as realistic
from fusion_systems.contact_sensing import noise as nano17
from fusion_systems.contact_sensing.configs import (ContactLocaliserConfig,
                                                    JointEncoderConfig,
                                                    KinematicErrorConfig,
                                                    WrenchCompensationConfig)
from fusion_systems.contact_sensing.noise import FingertipSensorConfig
from fusion_systems.grasping.kinematics import HandArmKinematics
from fusion_systems.systems.contact_localiser import ContactLocaliser
from fusion_systems.systems.fingertip_sensors import (ConnectFingertipSensors,
                                                       FingertipForceSensors)
from fusion_systems.systems.joint_encoders import JointEncoders
from fusion_systems.systems.wrench_compensator import WrenchCompensator

TIME_STEP = 1e-3
CONTROL_PERIOD = 0.01
CONTACT_FORCE = 0.3   # N: a closing finger stops here
CLOSING_RATE = 0.8    # rad/s on every flexion joint
MAX_CLOSING_TIME = 1.5
TUNING_ROUNDS = 6
TUNING_TIME = 0.15
# Grip force per unit delta (N/rad): a first guess, tuned per finger.
GRIP_PER_RAD = 150.0
# The compensators take the open hand's reading as zero over this window.
TARE_WINDOW = (0.05, 0.1)
# Tessellation of a rigid primitive (the can's cylinder) for hydroelastic
# contact with the compliant tips.
RIGID_RESOLUTION_HINT = 0.003  # m
PAPER_RMS_MM = 0.266  # Bimbo et al., Section III-B: their Nano17 fingertips


@dataclasses.dataclass
class Condition:
    """One sensing chain's error sources (every default: none)."""

    sensor: dict = dataclasses.field(default_factory=dict)
    compensation: dict = dataclasses.field(default_factory=dict)
    encoders: dict = dataclasses.field(default_factory=dict)
    kinematics: dict = dataclasses.field(default_factory=dict)
    localiser: dict = dataclasses.field(default_factory=dict)

    def configs(self, seed: int):
        ideal_sensor = dict(force_noise_std=0.0, torque_noise_std=0.0, quantise=False)
        return (FingertipSensorConfig(**(ideal_sensor | self.sensor), seed=seed),
                WrenchCompensationConfig(**self.compensation, seed=seed),
                JointEncoderConfig(**self.encoders, seed=seed),
                KinematicErrorConfig(**self.kinematics, seed=seed),
                ContactLocaliserConfig(**self.localiser))


# The cited magnitudes (fusion_systems.contact_sensing.noise and .configs).
NANO17 = dict(force_noise_std=nano17.NANO17_FORCE_RESOLUTION,
              torque_noise_std=nano17.NANO17_TORQUE_RESOLUTION, quantise=True)
SOURCES = {
    "ft_bias_drift": Condition(sensor=dict(
        force_bias_std=nano17.NANO17_FORCE_BIAS_STD,
        torque_bias_std=nano17.NANO17_TORQUE_BIAS_STD,
        force_drift_rate=nano17.NANO17_FORCE_DRIFT_RATE,
        torque_drift_rate=nano17.NANO17_TORQUE_DRIFT_RATE)),
    "ft_calibration": Condition(sensor=dict(gain_error_std=nano17.NANO17_GAIN_ERROR_STD,
                                            coupling_std=nano17.NANO17_COUPLING_STD)),
    "tip_inertial_model": Condition(compensation=dict(
        mass_error_fraction=realistic.TIP_MASS_ERROR_FRACTION,
        com_error_std=realistic.TIP_COM_ERROR)),
    "encoders": Condition(encoders=dict(
        position_resolution=realistic.DYNAMIXEL_X_RESOLUTION,
        position_noise_std=realistic.JOINT_ANGLE_NOISE_STD,
        velocity_noise_std=realistic.ENCODER_VELOCITY_NOISE_STD)),
    "kinematics": Condition(kinematics=dict(
        link_position_error_std=realistic.LINK_POSITION_ERROR_STD,
        joint_offset_error_std=realistic.JOINT_OFFSET_ERROR_STD)),
    "fingertip_geometry": Condition(localiser=dict(
        surface_radius_error=realistic.TIP_RADIUS_ERROR,
        surface_center_error=list(realistic.TIP_CENTER_OFFSET_ERROR))),
}


def _conditions() -> dict[str, Condition]:
    out = {"ideal": Condition(), "nano17": Condition(sensor=dict(NANO17))}
    for name, source in SOURCES.items():
        out[name] = dataclasses.replace(source, sensor=NANO17 | source.sensor)
    merged = Condition()
    for source in SOURCES.values():
        for field in dataclasses.fields(Condition):
            getattr(merged, field.name).update(getattr(source, field.name))
    merged.sensor = NANO17 | merged.sensor
    out["all"] = merged
    return out


CONDITIONS = _conditions()


@dataclasses.dataclass(frozen=True)
class Grasp:
    """A side grasp of ``object`` standing at (0.5, 0, 0) turned by ``yaw``:
    the palm faces +x_W at ``height``, ``gap`` in front of the object's near
    face, ``depth`` (m) the object's half extent along x_W."""

    object: str
    yaw: float
    depth: float
    height: float
    gap: float = 0.012
    thumb_opposition: float = 0.0

    def X_WO(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(0, 0, self.yaw), [0.5, 0.0, 0.0005])

    def p_WP(self) -> np.ndarray:
        return np.array([0.5 - self.depth - self.gap, 0.0, self.height])


GRASPS = (
    Grasp("can", yaw=0.0, depth=objects.CAN_RADIUS, height=0.06),
    Grasp("003_cracker_box", yaw=np.pi / 2, depth=0.082, height=0.10),
    Grasp("010_potted_meat_can", yaw=0.0, depth=0.051, height=0.05),
)
FLEXION = {f: tuple(j for j in hand.FINGER_JOINTS[f] if not j.endswith("opposition"))
           for f in hand.FINGER_NAMES}


def arm_ik(p_WP: np.ndarray, hand_positions: dict) -> dict:
    """Arm joint angles putting the palm frame at p_WP with R_WP = I (palm
    normal +x_W, z_P up), hand joints fixed at ``hand_positions``."""
    plant = MultibodyPlant(0.0)
    model = hand.AddHandArm(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    hand.SetHandArmPositions(plant, context, model, hand.HOME_ARM | hand_positions)
    ik = InverseKinematics(plant, context)
    P = plant.GetFrameByName(hand.PALM_BODY, model)
    ik.AddPositionConstraint(P, np.zeros(3), plant.world_frame(), p_WP, p_WP)
    ik.AddOrientationConstraint(plant.world_frame(), RotationMatrix(), P,
                                RotationMatrix(), 1e-6)
    q, q0 = ik.q(), plant.GetPositions(context)
    for name in hand.HAND_JOINTS:
        i = plant.GetJointByName(name, model).position_start()
        ik.prog().AddBoundingBoxConstraint(q0[i], q0[i], q[i])
    ik.prog().SetInitialGuess(q, q0)
    result = Solve(ik.prog())
    if not result.is_success():
        raise RuntimeError(f"arm IK failed for the palm at {p_WP}")
    q_sol = result.GetSolution(q)
    return {j: float(q_sol[plant.GetJointByName(j, model).position_start()])
            for j in hand.ARM_JOINTS}


def _make_rigid_hydroelastic(plant, scene_graph, body) -> None:
    """Gives ``body``'s collision geometry rigid hydroelastic properties
    where it has none (the can's SDFormat has point-contact ones only; the
    catalogue's YCB hulls have them), so compliant tips touch it over a
    patch."""
    inspector = scene_graph.model_inspector()
    for geometry in plant.GetCollisionGeometriesForBody(body):
        props = ProximityProperties(inspector.GetProximityProperties(geometry))
        if props.HasGroup("hydroelastic"):
            continue
        AddRigidHydroelasticProperties(RIGID_RESOLUTION_HINT, props)
        scene_graph.AssignRole(plant.get_source_id(), geometry, props, RoleAssign.kReplace)


@dataclasses.dataclass
class SensingChain:
    sensors: FingertipForceSensors
    encoders: JointEncoders
    compensator: WrenchCompensator
    localiser: ContactLocaliser


def AddSensingChain(builder, plant, model, condition: Condition, *, seed: int,
                    tare_port) -> SensingChain:
    """The robot's sensing chain with ``condition``'s errors, fed by ``plant``."""
    sensor, compensation, encoder, kinematic, localiser_config = condition.configs(seed)
    infos = hand.fingertip_infos()
    sensors = builder.AddSystem(FingertipForceSensors(plant, infos, config=sensor,
                                                      model_instance=model))
    ConnectFingertipSensors(builder, plant, sensors)
    encoders = builder.AddSystem(JointEncoders(plant.num_positions(model),
                                               plant.num_velocities(model), config=encoder))
    builder.Connect(plant.get_state_output_port(model), encoders.get_state_input_port())
    kin = HandArmKinematics(kinematic_error=kinematic)
    compensator = builder.AddSystem(WrenchCompensator(
        kin.plant, infos, config=compensation, model_instance=kin.model,
        plant_context=kin.CreateModelContext()))
    localiser = builder.AddSystem(ContactLocaliser(
        kin.plant, infos, config=localiser_config, model_instance=kin.model,
        plant_context=kin.CreateModelContext()))
    builder.Connect(sensors.get_raw_wrenches_output_port(),
                    compensator.get_raw_wrenches_input_port())
    builder.Connect(tare_port, compensator.get_tare_input_port())
    for system in (compensator, localiser):
        builder.Connect(encoders.get_measured_state_output_port(),
                        system.get_measured_state_input_port())
    builder.Connect(compensator.get_wrenches_output_port(), localiser.get_wrenches_input_port())
    return SensingChain(sensors, encoders, compensator, localiser)


class GraspRun:
    """One simulation: the hand-arm, the table, one object, and one sensing
    chain per condition."""

    def __init__(self, grasp: Grasp, *, seed: int, compliant: bool = False,
                 conditions: dict | None = None):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, TIME_STEP)
        plant.set_contact_model(ContactModel.kHydroelasticWithFallback if compliant
                                else ContactModel.kPoint)
        self.model = hand.AddHandArm(plant, compliant_tips=compliant)
        objects.AddTable(plant)
        object_instance = objects.AddObject(plant, grasp.object)
        self.object_body = plant.GetBodyByName(objects.OBJECT_BODY_NAME, object_instance)
        if compliant:
            _make_rigid_hydroelastic(plant, scene_graph, self.object_body)
        plant.Finalize()
        self.plant, self.scene_graph, self.compliant = plant, scene_graph, compliant
        infos = hand.fingertip_infos()
        self.tips = [plant.GetBodyByName(i.tip_body, self.model) for i in infos]
        # A zero-order hold holds its last segment's value past the end.
        tare_times = [0.0, TARE_WINDOW[0], TARE_WINDOW[1], TARE_WINDOW[1] + 1.0]
        self.tare = builder.AddSystem(TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold(tare_times, [[0.0, 1.0, 0.0, 0.0]])))
        self.chains = {name: AddSensingChain(builder, plant, self.model, condition,
                                             seed=seed, tare_port=self.tare.get_output_port())
                       for name, condition in (conditions or CONDITIONS).items()}
        n_act = plant.num_actuated_dofs(self.model)
        self.source = builder.AddSystem(ConstantVectorSource(np.zeros(2 * n_act)))
        builder.Connect(self.source.get_output_port(),
                        plant.get_desired_state_input_port(self.model))
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyContextFromRoot(self.context)

        self.q_desired = hand.OPEN_HAND | {"thumb_opposition": grasp.thumb_opposition}
        self.q_desired |= arm_ik(grasp.p_WP(), self.q_desired)
        hand.SetHandArmPositions(plant, self.plant_context, self.model, self.q_desired)
        plant.SetFreeBodyPose(self.plant_context, self.object_body, grasp.X_WO())
        self._command()

    def _command(self):
        q = hand.positions_vector(self.plant, self.model, self.q_desired)
        self.source.get_mutable_source_value(
            self.source.GetMyContextFromRoot(self.context)).set_value(np.r_[q, 0 * q])

    def advance(self, dt: float):
        self.simulator.AdvanceTo(self.context.get_time() + dt)

    def tip_forces(self, label="ideal") -> np.ndarray:
        """The contact force magnitudes the ``label`` chain's compensator reports."""
        compensator = self.chains[label].compensator
        F = compensator.get_wrenches_output_port().Eval(
            compensator.GetMyContextFromRoot(self.context))
        return np.linalg.norm(np.reshape(F, (-1, 6))[:, 3:], axis=1)

    def joint_angle(self, name: str) -> float:
        return self.plant.GetJointByName(name, self.model).get_angle(self.plant_context)

    def close_and_grip(self, grip_force: float, contact_label: str = "ideal") -> dict:
        """Closes every finger until contact, then tunes its hold offset, on
        the forces the ``contact_label`` chain measures."""
        self.advance(0.1)
        contact_q, delta = {}, {}
        t_end = self.context.get_time() + MAX_CLOSING_TIME
        while len(contact_q) < len(hand.FINGER_NAMES) and self.context.get_time() < t_end:
            forces = self.tip_forces(contact_label)
            for finger, force in zip(hand.FINGER_NAMES, forces):
                if finger in contact_q:
                    continue
                if force > CONTACT_FORCE:
                    contact_q[finger] = {j: self.joint_angle(j) for j in FLEXION[finger]}
                    delta[finger] = grip_force / GRIP_PER_RAD * (3 if finger == "thumb" else 1)
                    self._hold(finger, contact_q, delta)
                else:
                    for j in FLEXION[finger]:
                        self.q_desired[j] += CLOSING_RATE * CONTROL_PERIOD
            self._command()
            self.advance(CONTROL_PERIOD)
        # The thumb balances the fingers it opposes: its target is their sum.
        targets = {f: grip_force for f in contact_q}
        if "thumb" in targets:
            targets["thumb"] = grip_force * max(len(contact_q) - 1, 1)
        for _ in range(TUNING_ROUNDS):
            self.advance(TUNING_TIME)
            forces = dict(zip(hand.FINGER_NAMES, self.tip_forces(contact_label)))
            for finger in contact_q:
                ratio = targets[finger] / max(forces[finger], 0.05)
                delta[finger] *= float(np.clip(ratio, 0.6, 1.6))
                self._hold(finger, contact_q, delta)
            self._command()
        self.advance(TUNING_TIME)
        return delta

    def _hold(self, finger, contact_q, delta):
        for j in FLEXION[finger]:
            self.q_desired[j] = contact_q[finger][j] + delta[finger]

    def ground_truth(self) -> dict:
        """Per tip touching only the object, in one point pair (or, with
        compliant tips, one hydroelastic patch): (p_WC, force on the tip in
        W); a patch's p_WC is its centroid, on the object's rigid surface."""
        results = self.plant.get_contact_results_output_port().Eval(self.plant_context)
        if self.compliant:
            return self._hydroelastic_truth(results)
        tip_index = {int(b.index()): i for i, b in enumerate(self.tips)}
        obj = int(self.object_body.index())
        pairs, other = {}, set()
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            for tip, partner, sign in ((a, b, -1.0), (b, a, 1.0)):
                if tip not in tip_index:
                    continue
                # contact_force() is the force on body B.
                entry = (np.array(info.contact_point()), sign * np.array(info.contact_force()))
                if partner == obj and tip_index[tip] not in pairs:
                    pairs[tip_index[tip]] = entry
                else:
                    other.add(tip_index[tip])
        return {i: v for i, v in pairs.items() if i not in other}

    def _hydroelastic_truth(self, results) -> dict:
        inspector = self.scene_graph.model_inspector()
        tip_index = {int(b.index()): i for i, b in enumerate(self.tips)}
        obj = int(self.object_body.index())
        pairs, other = {}, set()
        for k in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(k)
            surface = info.contact_surface()
            body_M = int(self.plant.GetBodyFromFrameId(
                inspector.GetFrameId(surface.id_M())).index())
            body_N = int(self.plant.GetBodyFromFrameId(
                inspector.GetFrameId(surface.id_N())).index())
            # F_Ac_W is the force on the body of geometry M, at the centroid.
            for tip, partner, sign in ((body_M, body_N, 1.0), (body_N, body_M, -1.0)):
                if tip not in tip_index:
                    continue
                entry = (np.array(surface.centroid()),
                         sign * np.array(info.F_Ac_W().translational()))
                if partner == obj and tip_index[tip] not in pairs:
                    pairs[tip_index[tip]] = entry
                else:
                    other.add(tip_index[tip])
        # A tip also in point contact (with the table, say) is not compared.
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            for body in (int(info.bodyA_index()), int(info.bodyB_index())):
                if body in tip_index:
                    other.add(tip_index[body])
        return {i: v for i, v in pairs.items() if i not in other}

    def localised(self, label: str):
        """(p_WC, p_PC, n_PC, valid) of the ``label`` chain's localiser."""
        localiser = self.chains[label].localiser
        ctx = localiser.GetMyContextFromRoot(self.context)
        return (np.reshape(localiser.get_p_WC_output_port().Eval(ctx), (-1, 3)),
                np.reshape(localiser.get_p_PC_output_port().Eval(ctx), (-1, 3)),
                np.reshape(localiser.get_n_PC_output_port().Eval(ctx), (-1, 3)),
                np.asarray(localiser.get_valid_output_port().Eval(ctx)) > 0.5)


def _sample_records(run: GraspRun) -> list[dict]:
    truth = run.ground_truth()
    sensed = {label: run.localised(label) for label in run.chains}
    reference = next(iter(run.chains))  # the ideal chain
    ideal = run.chains[reference].compensator
    f_S = np.reshape(ideal.get_wrenches_output_port().Eval(
        ideal.GetMyContextFromRoot(run.context)), (-1, 6))[:, 3:]
    X_WS = [run.plant.EvalBodyPoseInWorld(run.plant_context, tip.body) @ tip.X_TS
            for tip in run.chains[reference].sensors.fingertips]
    X_PW = run.plant.EvalBodyPoseInWorld(
        run.plant_context, run.plant.GetBodyByName(hand.PALM_BODY, run.model)).inverse()
    records = []
    for i, (p_WC, f_W) in truth.items():
        record = {"finger": hand.FINGER_NAMES[i], "force_N": float(np.linalg.norm(f_W))}
        p_PC = X_PW @ p_WC
        # The true contact normal, out of the tip into the object: on a
        # sphere, from its centre through the contact (the patch's centroid
        # lies on the object, so this is the object's normal there too).
        n_PC = X_PW.rotation() @ (p_WC - X_WS[i] @ np.array(hand.TIP_CENTER_S))
        n_PC /= np.linalg.norm(n_PC)
        for label, (p_W, p_P, n_P, valid) in sensed.items():
            record[f"{label}_valid"] = bool(valid[i])
            record[f"{label}_error_mm"] = (float(np.linalg.norm(p_P[i] - p_PC) * 1e3)
                                           if valid[i] else None)
            record[f"{label}_error_W_mm"] = (float(np.linalg.norm(p_W[i] - p_WC) * 1e3)
                                             if valid[i] else None)
            record[f"{label}_normal_error_deg"] = (float(np.degrees(np.arccos(
                np.clip(n_P[i] @ n_PC, -1.0, 1.0)))) if valid[i] else None)
        record["force_error_N"] = float(np.linalg.norm(X_WS[i].rotation() @ f_S[i] - f_W))
        records.append(record)
    return records


# With compliant hydroelastic tips (hand_arm_compliant.sdf): the ideal chain
# and every error source, each with the localiser's rigid-tip model and with
# its pad model (the pads' modulus as the robot believes it).
_PAD = dict(pad_modulus=realistic.PAD_MODULUS_BELIEF)
COMPLIANT_CONDITIONS = {
    "compliant_tips": CONDITIONS["ideal"],
    "compliant_tips_all": CONDITIONS["all"],
    "compliant_tips_pad_model": dataclasses.replace(
        CONDITIONS["ideal"], localiser=dict(CONDITIONS["ideal"].localiser, **_PAD)),
    "compliant_tips_pad_model_all": dataclasses.replace(
        CONDITIONS["all"], localiser=dict(CONDITIONS["all"].localiser, **_PAD)),
}


def run_grasp(grasp: Grasp, grip_force: float, *, samples: int, seed: int,
              compliant: bool = False) -> dict:
    run = GraspRun(grasp, seed=seed, compliant=compliant,
                   conditions=COMPLIANT_CONDITIONS if compliant else CONDITIONS)
    delta = run.close_and_grip(grip_force, contact_label=next(iter(run.chains)))
    records = []
    for _ in range(samples):
        # Sample just after the localisers' 100 Hz update.
        t = run.context.get_time()
        run.advance(np.ceil(t / 0.01 + 1e-9) * 0.01 + 5e-4 - t)
        records += _sample_records(run)
    q_arm = {j: round(run.q_desired[j], 4) for j in hand.ARM_JOINTS}
    X_WO = run.plant.EvalBodyPoseInWorld(run.plant_context, run.object_body)
    forces = {}
    for r in records:
        forces.setdefault(r["finger"], []).append(r["force_N"])
    return {
        "object": grasp.object, "grip_target_N": grip_force, "seed": seed,
        "compliant_tips": compliant,
        "palm_p_W": grasp.p_WP().round(4).tolist(), "arm_joints": q_arm,
        "object_yaw": grasp.yaw, "hold_offsets_rad": {f: round(d, 4) for f, d in delta.items()},
        "mean_force_N": {f: round(float(np.mean(v)), 3) for f, v in forces.items()},
        "object_moved_mm": float(np.linalg.norm(
            X_WO.translation() - grasp.X_WO().translation()) * 1e3),
        "records": records,
    }


def lift_check(*, compliant: bool, grip_force: float = 5.0, lift: float = 0.05) -> dict:
    """Grips the can and raises the palm by ``lift`` (1 mm per 20 ms, the
    fingers' targets held): how far the can rose, at the 1 ms step."""
    grasp = GRASPS[0]
    start = time.time()
    run = GraspRun(grasp, seed=0, compliant=compliant, conditions=COMPLIANT_CONDITIONS)
    run.close_and_grip(grip_force, contact_label="compliant_tips")
    z0 = run.plant.EvalBodyPoseInWorld(run.plant_context, run.object_body).translation()[2]
    fingers = {j: run.q_desired[j] for j in hand.HAND_JOINTS}
    steps = int(round(lift / 1e-3))
    for k in range(1, steps + 1):
        run.q_desired |= arm_ik(grasp.p_WP() + [0.0, 0.0, lift * k / steps], fingers)
        run._command()
        run.advance(0.02)
    run.advance(0.5)
    z1 = run.plant.EvalBodyPoseInWorld(run.plant_context, run.object_body).translation()[2]
    return {"compliant_tips": compliant, "grip_target_N": grip_force,
            "palm_lift_mm": lift * 1e3, "object_lift_mm": float((z1 - z0) * 1e3),
            "held_forces_N": run.tip_forces("compliant_tips").round(3).tolist(),
            "wall_time_s": round(time.time() - start, 1)}


def summarise(records: list[dict], label: str, *, min_force: float) -> dict:
    """RMS, max and median of the ``label`` chain's errors in P (and the RMS
    in W) over the valid contacts of at least ``min_force``."""
    kept = [r for r in records if r["force_N"] >= min_force and r[f"{label}_valid"]]
    missed = sum(1 for r in records if r["force_N"] >= min_force and not r[f"{label}_valid"])
    if not kept:
        return {"rms_error_mm": None, "rms_normal_error_deg": None, "max_error_mm": None,
                "contacts": 0, "missed": missed}
    errors = np.array([r[f"{label}_error_mm"] for r in kept])
    errors_W = np.array([r[f"{label}_error_W_mm"] for r in kept])
    normal_errors = np.array([r[f"{label}_normal_error_deg"] for r in kept])
    return {"rms_error_mm": float(np.sqrt(np.mean(errors**2))),
            "rms_normal_error_deg": float(np.sqrt(np.mean(normal_errors**2))),
            "max_error_mm": float(errors.max()),
            "median_error_mm": float(np.median(errors)),
            "rms_error_W_mm": float(np.sqrt(np.mean(errors_W**2))),
            "contacts": int(len(errors)), "missed": int(missed)}


def _parse(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tiny", action="store_true",
                        help="one grasp of the can at one grip force, few samples")
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--samples", type=int, default=None,
                        help="localiser samples per grasp (default 20, tiny 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lift", action="store_true",
                        help="also lift the can with point and compliant tips")
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    args = _parse(argv)

    grasps = GRASPS[:1] if args.tiny else GRASPS
    grip_forces = (3.0,) if args.tiny else (1.5, 3.0, 5.0)
    samples = args.samples or (3 if args.tiny else 20)
    runs = [(grasp, grip) for grasp in grasps for grip in grip_forces]
    results = []
    start = time.time()
    labels = list(CONDITIONS)
    print(f"{'object':22s} {'target N':>8s}  RMS error in P (mm): " + " ".join(
        f"{label:>10.10s}" for label in labels))
    for k, (grasp, grip) in enumerate(runs):
        # Each run draws its own errors (kinematic model, biases, ...).
        result = run_grasp(grasp, grip, samples=samples, seed=args.seed + k)
        results.append(result)
        stats = [summarise(result["records"], label, min_force=1.0)["rms_error_mm"]
                 for label in labels]
        print(f"{grasp.object:22s} {grip:8.1f}                       " + " ".join(
            f"{value:10.3f}" if value is not None else f"{'-':>10s}" for value in stats))
    compliant = []
    for k, (grasp, grip) in enumerate(runs[:1] if args.tiny else runs):
        compliant.append(run_grasp(grasp, grip, samples=samples, seed=args.seed + k,
                                   compliant=True))
        print(f"{grasp.object:22s} {grip:8.1f} compliant tips: " + ", ".join(
            f"{label} {summarise(compliant[-1]['records'], label, min_force=1.0)}"
            for label in COMPLIANT_CONDITIONS))
    records = [r for result in results for r in result["records"]]
    compliant_records = [r for result in compliant for r in result["records"]]
    summary = {
        "conditions": {label: summarise(records, label, min_force=1.0) for label in labels}
        | {label: summarise(compliant_records, label, min_force=1.0)
           for label in COMPLIANT_CONDITIONS},
        # Every compared contact down to the localiser's 0.2 N threshold.
        "all_contacts_above_0.2N": {label: summarise(records, label, min_force=0.2)
                                    for label in labels},
        "paper_rms_error_mm": PAPER_RMS_MM,
        "condition_configs": {label: dataclasses.asdict(condition)
                              for label, condition in CONDITIONS.items()},
        "grip_forces_N": list(grip_forces),
        "measured_forces_N": {stat: round(float(fn([r["force_N"] for r in records])), 3)
                              for stat, fn in (("min", np.min), ("median", np.median),
                                               ("max", np.max))} if records else {},
        "grasps": [{k: v for k, v in r.items() if k != "records"}
                   for r in results + compliant],
        "comparison": "contacts with a ground-truth force >= 1 N; error = |p_PC "
                      "(localiser, by the robot's kinematic model) - the ContactResults "
                      "contact point in the true palm frame| (rms_error_W_mm: the same "
                      "in W); each realistic source is added to the nano17 chain alone, "
                      "'all' has every one; grip_forces_N are the per-finger targets "
                      "(the thumb's is their sum), measured_forces_N the contacts' forces",
        "max_force_error_N": float(max((r["force_error_N"] for r in records), default=0.0)),
        # With compliant tips the ideal chain's force against the patch's
        # resultant.
        "compliant_max_force_error_N": float(max(
            (r["force_error_N"] for r in compliant_records), default=0.0)),
        "wall_time_s": round(time.time() - start, 1),
    }
    if args.lift:
        summary["lift_checks"] = [lift_check(compliant=c) for c in (False, True)]
        for check in summary["lift_checks"]:
            print(f"lift check: {check}")
    for label, stats in summary["conditions"].items():
        print(f"{label:20s} {stats}")
    print(f"paper (Bimbo et al., Section III-B): {PAPER_RMS_MM} mm")
    print(f"ideal chain's force vs ContactResults, max |error|: "
          f"{summary['max_force_error_N']:.2e} N")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
