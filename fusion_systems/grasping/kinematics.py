"""The robot's kinematic model of the hand-arm: forward kinematics and the
palm's inverse kinematics (Drake InverseKinematics), with optional seeded
kinematic-model errors so that its FK differs from the simulated plant's."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex
from pydrake.solvers import Solve

from fusion_systems import hand
from fusion_systems.contact_sensing.configs import KinematicErrorConfig


@dataclasses.dataclass(frozen=True)
class IkResult:
    """One IK solve.

    Attributes:
        q: the hand-arm's joint angles (rad), in ``hand.ALL_JOINTS`` order.
        success: whether the solver met every constraint.
        position_error: distance (m) of the reached palm point from the target.
        angle_error: the largest orientation error (rad) of the constrained
            palm axes.
    """

    q: np.ndarray
    success: bool
    position_error: float
    angle_error: float


def _move_joint_frame(plant: MultibodyPlant, context, joint, dp: np.ndarray,
                      angle: float) -> bool:
    """Moves ``joint``'s frame on its parent by ``dp`` and turns it about
    the joint axis by ``angle`` in ``context``, so that FK at q is the old
    FK at q + angle; through the child frame when the parent frame is a
    body frame. False if neither frame can be moved."""
    axis = (joint.revolute_axis() if joint.type_name() == "revolute"
            else np.array([0.0, 0.0, 1.0]))
    R_offset = RotationMatrix(AngleAxis(angle, axis))
    parent, child = joint.frame_on_parent(), joint.frame_on_child()
    if isinstance(parent, FixedOffsetFrame):
        X_PF = parent.GetPoseInParentFrame(context)
        parent.SetPoseInParentFrame(context, RigidTransform(
            X_PF.rotation() @ R_offset, X_PF.translation() + dp))
    elif isinstance(child, FixedOffsetFrame):
        # X_FM(q + a) X_MC = X_FM(q) (R(a) X_MC): turn and move M in C.
        X_CM = child.GetPoseInParentFrame(context)
        X_MC = RigidTransform(R_offset) @ X_CM.inverse() @ RigidTransform(-dp)
        child.SetPoseInParentFrame(context, X_MC.inverse())
    else:
        return False
    return True


def ApplyKinematicErrors(plant: MultibodyPlant, context, model: ModelInstanceIndex,
                         config: KinematicErrorConfig) -> dict:
    """Perturbs the joint frames of ``model`` in ``context`` (a parameter
    change: ``plant`` itself is untouched), so FK in ``context`` is the
    robot's imperfect model of the real hand-arm.

    Each joint's frame on its parent link moves by a vector drawn from
    N(0, link_position_error_std^2 I) (a link-length and mounting error)
    and each revolute joint's frame turns about the joint axis by an angle
    drawn from N(0, joint_offset_error_std^2) (an encoder zero offset: the
    model's angle q is the real joint's q + offset). A joint whose parent
    frame is a body frame (the base joint) is perturbed through its child
    frame instead. Draws come from ``config.seed`` in joint-index order.

    Returns:
        ``{joint name: (p_error (m, 3,), angle_error (rad))}``.
    """
    if not isinstance(config, KinematicErrorConfig):
        raise ValueError(f"config must be a KinematicErrorConfig, got {config!r}")
    rng = np.random.default_rng([config.seed, 2])
    errors = {}
    for index in plant.GetJointIndices(model):
        joint = plant.get_joint(index)
        dp = rng.standard_normal(3) * config.link_position_error_std
        angle = 0.0
        if joint.type_name() == "revolute":
            angle = float(rng.standard_normal() * config.joint_offset_error_std)
        if config.is_exact():
            continue
        if not _move_joint_frame(plant, context, joint, dp, angle):
            continue
        errors[joint.name()] = (dp, angle)
    return errors


class HandArmKinematics:
    """The robot's own kinematic model of the hand-arm, for forward and
    inverse kinematics: a plant holding only the hand-arm, whose context may
    carry kinematic-model errors (:func:`ApplyKinematicErrors`), and its
    geometry (``scene_graph``: the robot's visual model, for its
    self-filter).

    Args:
        X_WBase: where the arm base is welded (as in the simulation).
        kinematic_error: the model's errors (default: exact).
    """

    def __init__(self, *, X_WBase: RigidTransform = RigidTransform(),
                 kinematic_error: KinematicErrorConfig | None = None):
        self.plant = MultibodyPlant(0.0)
        self.scene_graph = SceneGraph()
        self.plant.RegisterAsSourceForSceneGraph(self.scene_graph)
        self.model = hand.AddHandArm(self.plant, X_WBase=X_WBase)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.kinematic_error = kinematic_error or KinematicErrorConfig()
        self.joint_errors = ApplyKinematicErrors(self.plant, self.context, self.model,
                                                 self.kinematic_error)
        self._ik_context = self.context.Clone()
        # What a calibration corrected (correct_joint_zeros), rad by joint.
        self.joint_zero_corrections: dict = {}
        self.palm_frame = self.plant.GetFrameByName(hand.PALM_BODY, self.model)
        self.X_WBase = X_WBase
        names = hand.actuated_joint_names(self.plant, self.model)
        starts = [self.plant.GetJointByName(j, self.model).position_start() for j in names]
        if names != hand.ALL_JOINTS or starts != list(range(len(names))):
            raise RuntimeError("hand-arm joints are not in hand.ALL_JOINTS order")

    def correct_joint_zeros(self, offsets: dict) -> None:
        """Corrects the model's joint zeros (a calibration's result): FK at
        q becomes the uncorrected model's FK at q + ``offsets[joint]`` (rad,
        by joint name), in this model's context and in every context made
        from it afterwards (``CreateModelContext``), IK included.

        Raises:
            ValueError: on a name that is not a revolute joint of the
                hand-arm, or an offset that is not finite.
        """
        for name, angle in offsets.items():
            joint = (self.plant.GetJointByName(name, self.model)
                     if self.plant.HasJointNamed(name, self.model) else None)
            if joint is None or joint.type_name() != "revolute":
                raise ValueError(f"offsets: {name!r} is not a revolute joint "
                                 "of the hand-arm")
            if not np.isfinite(angle):
                raise ValueError(f"offsets[{name!r}] must be finite, got {angle!r}")
            for context in (self.context, self._ik_context):
                _move_joint_frame(self.plant, context, joint, np.zeros(3),
                                  float(angle))
        self.joint_zero_corrections = dict(offsets)

    def palm_pose(self, q: np.ndarray) -> RigidTransform:
        """X_WP at joint angles ``q``."""
        self.plant.SetPositions(self.context, np.asarray(q, float))
        return self.palm_frame.CalcPoseInWorld(self.context)

    def frame_pose(self, q: np.ndarray, body_name: str) -> RigidTransform:
        """X_WB of a hand-arm body at joint angles ``q``."""
        self.plant.SetPositions(self.context, np.asarray(q, float))
        return self.plant.GetBodyByName(body_name, self.model).EvalPoseInWorld(self.context)

    def CreateModelContext(self):
        """A copy of the model's context (its kinematic errors included),
        for a system that evaluates this model on its own."""
        return self.context.Clone()

    def solve_palm(self, q_seed: np.ndarray, *, p_PQ=(0.0, 0.0, 0.0),
                   p_WQ, position_tolerance: float = 2e-4,
                   axes: tuple = (), angle_tolerance: float = 0.01) -> IkResult:
        """Arm angles putting the palm point Q at ``p_WQ``, the fingers held.

        Args:
            q_seed: the current joint angles; the initial guess, the cost's
                nominal, and the fixed finger angles.
            p_PQ: the point Q in the palm frame P.
            p_WQ: where Q should be, in W.
            position_tolerance: half-width (m) of the position box.
            axes: pairs ``(a_P, b_W)``: the palm axis a_P should point along
                the world direction b_W, within ``angle_tolerance`` (rad).
            angle_tolerance: see ``axes``.
        """
        q_seed = np.asarray(q_seed, dtype=float)
        if q_seed.shape != (self.plant.num_positions(),):
            raise ValueError(f"q_seed: expected {self.plant.num_positions()} angles, "
                             f"got shape {q_seed.shape}")
        p_WQ = np.asarray(p_WQ, float)
        # The IK evaluates the model in its own context, errors included.
        ik = InverseKinematics(self.plant, self._ik_context, with_joint_limits=True)
        q = ik.q()
        prog = ik.get_mutable_prog()
        world = self.plant.world_frame()
        tol = np.full(3, position_tolerance)
        ik.AddPositionConstraint(self.palm_frame, np.asarray(p_PQ, float), world,
                                 p_WQ - tol, p_WQ + tol)
        for a_P, b_W in axes:
            ik.AddAngleBetweenVectorsConstraint(self.palm_frame, np.asarray(a_P, float),
                                                world, np.asarray(b_W, float),
                                                0.0, angle_tolerance)
        fingers = slice(len(hand.ARM_JOINTS), None)
        prog.AddBoundingBoxConstraint(q_seed[fingers], q_seed[fingers], q[fingers])
        prog.AddQuadraticErrorCost(np.eye(len(q_seed)) * 1e-2, q_seed, q)
        prog.SetInitialGuess(q, q_seed)
        result = Solve(prog)
        q_sol = result.GetSolution(q)
        return self._report(q_sol, result.is_success(), p_PQ, p_WQ, axes)

    def _report(self, q, success, p_PQ, p_WQ, axes) -> IkResult:
        X_WP = self.palm_pose(q)
        position_error = float(np.linalg.norm(X_WP @ np.asarray(p_PQ, float) - p_WQ))
        angle_error = 0.0
        for a_P, b_W in axes:
            a_W = X_WP.rotation() @ (np.asarray(a_P, float) / np.linalg.norm(a_P))
            b = np.asarray(b_W, float) / np.linalg.norm(b_W)
            angle_error = max(angle_error, float(np.arccos(np.clip(a_W @ b, -1, 1))))
        return IkResult(q=q, success=bool(success), position_error=position_error,
                        angle_error=angle_error)


def palm_axes_for(R_WP: RotationMatrix) -> tuple:
    """The (a_P, b_W) axis pairs asking for palm orientation ``R_WP``."""
    R = R_WP.matrix()
    return (((1.0, 0.0, 0.0), R[:, 0]), ((0.0, 0.0, 1.0), R[:, 2]))
