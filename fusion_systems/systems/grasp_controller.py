"""The grasp controller: the pure grasp sequence
(``grasping.phases.GraspSequencer``) as a Drake system."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from fusion_systems import hand
from fusion_systems.grasping import HandArmKinematics, ObjectShape, object_shape
from fusion_systems.grasping.phases import (FINAL, TARE,
                                            GraspControllerConfig, GraspInputs,
                                            GraspMemory, GraspSequencer, Phase)

_N = len(hand.FINGER_NAMES)


def _finite_pose(port, context) -> RigidTransform | None:
    if not port.HasValue(context):
        return None
    X = port.Eval(context)
    return X if np.all(np.isfinite(X.GetAsMatrix4())) else None


class GraspController(LeafSystem):
    """Grasps an upright object by touch, lifts it and places it upright
    (the phases of ``grasping.phases``).

    .. pydrake_system::

        name: GraspController
        input_ports:
        - X_WO_estimate
        - estimate_valid (optional)
        - X_PO_estimate (optional)
        - wrenches
        - plant_state
        output_ports:
        - desired_state
        - phase
        - status
        - done
        - tare
        - probing

    ``X_WO_estimate`` is an abstract RigidTransform; when ``estimate_valid``
    (1) is connected it gates it. ``X_PO_estimate`` (or, unconnected, the
    palm pose times X_WO_estimate) is latched before transport (and read
    again at the lowering with ``place_from_latest``). ``wrenches``
    (6n, [tau; f] per finger in FINGER_NAMES order, in the sensor frames)
    drive touch; ``plant_state`` is the hand-arm's [q; v]. ``desired_state``
    ([q_d; v_d] in hand.ALL_JOINTS order, for the plant's desired-state
    input), ``phase`` (a :class:`Phase`), ``status``, ``done`` (1 when
    done or failed) and ``tare`` (1 while the fingertip sensors should be
    re-zeroed: the hand open and still in free space) and ``probing`` (1
    while the probe finger is out to touch: its contacts are the probe's,
    for the rectifier) come from state.
    """

    def __init__(self, config: GraspControllerConfig | None = None, *,
                 X_WBase: RigidTransform = RigidTransform(),
                 kinematics: HandArmKinematics | None = None,
                 shape: ObjectShape | None = None):
        """
        Args:
            config: the grasp sequence's settings.
            X_WBase: the arm base's pose in W.
            kinematics: the robot's kinematic model (default: the nominal
                hand-arm at X_WBase).
            shape: the object's hull the grasps are planned on (default:
                the catalogue's ``object_shape(config.object_name)``; the
                station passes the model the camera acquired).
        """
        super().__init__()
        config = dataclasses.replace(config or GraspControllerConfig())
        kinematics = kinematics or HandArmKinematics(X_WBase=X_WBase)
        self._sequencer = GraspSequencer(
            config, shape or object_shape(config.object_name),
            kinematics=kinematics, p_WBase=X_WBase.translation())
        nq = len(hand.ALL_JOINTS)
        self._nq = nq

        self._X_WO_port = self.DeclareAbstractInputPort(
            "X_WO_estimate", AbstractValue.Make(RigidTransform()))
        self._estimate_valid_port = self.DeclareVectorInputPort(
            "estimate_valid", 1)
        self._X_PO_port = self.DeclareAbstractInputPort(
            "X_PO_estimate", AbstractValue.Make(RigidTransform()))
        self._wrenches_port = self.DeclareVectorInputPort("wrenches", 6 * _N)
        self._plant_state_port = self.DeclareVectorInputPort(
            "plant_state", 2 * nq)

        self._desired = self.DeclareDiscreteState(
            np.concatenate([self._sequencer.q_home, np.zeros(nq)]))
        self._memory = self.DeclareAbstractState(
            AbstractValue.Make(GraspMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, 0.0,
                                                    self._update)

        self._desired_state_port = self.DeclareStateOutputPort(
            "desired_state", self._desired)
        memory_ticket = {self.abstract_state_ticket(self._memory)}
        self._phase_port = self.DeclareAbstractOutputPort(
            "phase", lambda: AbstractValue.Make(Phase.OBSERVE),
            lambda c, out: out.set_value(self.memory(c).phase),
            prerequisites_of_calc=memory_ticket)
        self._status_port = self.DeclareAbstractOutputPort(
            "status", lambda: AbstractValue.Make(""),
            lambda c, out: out.set_value(self.memory(c).status),
            prerequisites_of_calc=memory_ticket)
        self._done_port = self.DeclareVectorOutputPort(
            "done", 1,
            lambda c, out: out.SetAtIndex(0, float(self.memory(c).phase in FINAL)),
            prerequisites_of_calc=memory_ticket)
        self._tare_port = self.DeclareVectorOutputPort(
            "tare", 1,
            lambda c, out: out.SetAtIndex(0, float(self.memory(c).phase == TARE)),
            prerequisites_of_calc=memory_ticket)

        self._probing_port = self.DeclareVectorOutputPort(
            "probing", 1,
            lambda c, out: out.SetAtIndex(
                0, float(self._sequencer.probing(self.memory(c)))),
            prerequisites_of_calc=memory_ticket)

    @property
    def config(self) -> GraspControllerConfig:
        return self._sequencer.config

    def memory(self, context) -> GraspMemory:
        """The sequence's state in ``context``."""
        return context.get_abstract_state(self._memory).get_value()

    def _inputs(self, context) -> GraspInputs:
        x_d = context.get_discrete_state(self._desired).get_value()
        X_WO = _finite_pose(self._X_WO_port, context)
        if (self._estimate_valid_port.HasValue(context)
                and self._estimate_valid_port.Eval(context)[0] < 0.5):
            X_WO = None
        wrenches = np.asarray(self._wrenches_port.Eval(context)).reshape(_N, 6)
        return GraspInputs(
            t=context.get_time(),
            q=np.asarray(self._plant_state_port.Eval(context)[:self._nq]),
            q_d_prev=np.array(x_d[:self._nq]), forces_S=wrenches[:, 3:],
            X_WO=X_WO, X_PO=_finite_pose(self._X_PO_port, context))

    def _update(self, context, state):
        memory, x_d = self._sequencer.step(self.memory(context),
                                           self._inputs(context))
        state.get_mutable_discrete_state(self._desired).set_value(x_d)
        state.get_mutable_abstract_state(self._memory).set_value(memory)

    def get_X_WO_estimate_input_port(self):
        return self._X_WO_port

    def get_estimate_valid_input_port(self):
        return self._estimate_valid_port

    def get_X_PO_estimate_input_port(self):
        return self._X_PO_port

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

    def get_tare_output_port(self):
        return self._tare_port

    def get_probing_output_port(self):
        return self._probing_port
