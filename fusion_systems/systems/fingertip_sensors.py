"""Fingertip 6-axis force/torque sensors from the plant's weld reactions."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialAcceleration, SpatialForce, SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import BasicVector, LeafSystem

from fusion_systems.contact_sensing.noise import (FingertipSensorConfig, draw_bias,
                                                  measure, step_drift)

__all__ = ["FingertipForceSensors", "FingertipSensorConfig", "Fingertip",
           "resolve_fingertips"]


@dataclasses.dataclass(frozen=True)
class Fingertip:
    """A fingertip resolved in a plant: its sensor weld joint, tip body (the
    weld's child), the pose of the sensor frame S (the joint's child frame
    Jc) in the tip body T, and the tip surface in S (None if not given)."""

    finger: str
    joint: object
    body: object
    X_TS: RigidTransform
    surface: object = None


def _field(info, name: str, position: int):
    if hasattr(info, name):
        return getattr(info, name)
    return info[position]


def resolve_fingertips(plant: MultibodyPlant, fingertip_infos: Sequence, *,
                       model_instance: ModelInstanceIndex | None = None
                       ) -> tuple[Fingertip, ...]:
    """Looks up each fingertip's sensor joint and tip body in ``plant``.

    Args:
        plant: A finalised MultibodyPlant.
        fingertip_infos: Items with ``finger``, ``sensor_joint``, ``tip_body``
            (and optionally ``surface``) attributes, like
            ``fusion_systems.hand.FingertipInfo``, or tuples in that order;
            the joint and body may be names or the plant's objects.
        model_instance: Where to look names up (default: anywhere, unique).

    Raises:
        ValueError: if the plant is not finalised, a name is unknown, the
            joint is not a weld, or the tip is not the weld's child.
    """
    if not plant.is_finalized():
        raise ValueError("plant must be finalised")
    if len(fingertip_infos) == 0:
        raise ValueError("fingertip_infos must not be empty")
    tips = []
    for info in fingertip_infos:
        try:
            finger = _field(info, "finger", 0)
            joint = _field(info, "sensor_joint", 1)
            body = _field(info, "tip_body", 2)
        except (IndexError, TypeError):
            raise ValueError(
                f"fingertip_infos: expected (finger, sensor_joint, tip_body), got {info!r}")
        surface = getattr(info, "surface", info[3] if isinstance(info, tuple)
                          and len(info) > 3 else None)
        lookup = () if model_instance is None else (model_instance,)
        try:
            if isinstance(joint, str):
                joint = plant.GetJointByName(joint, *lookup)
            if isinstance(body, str):
                body = plant.GetBodyByName(body, *lookup)
        except RuntimeError as e:
            raise ValueError(f"fingertip_infos: finger {finger!r}: {e}") from None
        if joint.type_name() != "weld":
            raise ValueError(
                f"fingertip_infos: sensor joint {joint.name()!r} must be a weld, "
                f"is {joint.type_name()!r}")
        if joint.child_body().index() != body.index():
            raise ValueError(
                f"fingertip_infos: tip body {body.name()!r} must be the child of "
                f"sensor joint {joint.name()!r}")
        X_TS = joint.frame_on_child().GetFixedPoseInBodyFrame()
        tips.append(Fingertip(str(finger), joint, body, X_TS, surface))
    return tuple(tips)


class FingertipForceSensors(LeafSystem):
    """Per fingertip, the wrench the environment applies to the tip, measured
    by a 6-axis F/T sensor at the tip's weld.

    The weld's reaction ``F_TJc_Jc`` (from the plant's reaction-forces port,
    indexed by ``int(joint.index())``) is the force on the tip T from the
    distal link. Newton-Euler on the tip, ``F_joint + F_gravity + F_contact =
    d/dt(momentum)``, gives ``F_contact``, the wrench that whatever touches
    the tip applies to it, independent of the tip's own weight and inertia.
    It is reported about the origin of S (the joint's child frame Jc),
    expressed in S, in ``SpatialForce`` order [tau; f], with the configured
    noise, sampled periodically (discrete state; the output is the state).

    .. pydrake_system::

        name: FingertipForceSensors
        input_ports:
        - reaction_forces
        - body_poses
        - body_spatial_accelerations
        - body_spatial_velocities (optional)
        output_ports:
        - wrenches

    ``wrenches`` is 6n: finger i's [tau; f] at 6i..6i+5, in the order of
    ``fingertip_infos``. Leaving ``body_spatial_velocities`` unconnected
    drops the velocity-product (gyroscopic, centripetal) terms of the tip's
    inertia, which are tiny for a fingertip.
    """

    def __init__(self, plant: MultibodyPlant, fingertip_infos: Sequence, *,
                 config: FingertipSensorConfig = FingertipSensorConfig(),
                 model_instance: ModelInstanceIndex | None = None):
        """
        Args:
            plant: The finalised plant the tips belong to.
            fingertip_infos: See :func:`resolve_fingertips`.
            config: Sampling period and noise model.
            model_instance: Where to look the joint and body names up.
        """
        super().__init__()
        if not isinstance(config, FingertipSensorConfig):
            raise ValueError(f"config must be a FingertipSensorConfig, got {config!r}")
        self._tips = resolve_fingertips(plant, fingertip_infos,
                                        model_instance=model_instance)
        self._config = config
        n = len(self._tips)
        self._g_W = np.asarray(plant.gravity_field().gravity_vector())
        self._inertia = []
        for tip in self._tips:
            M = tip.body.default_spatial_inertia()
            self._inertia.append((M.get_mass(), np.asarray(M.get_com()),
                                  M.CalcRotationalInertia().ShiftToCenterOfMass(
                                      M.get_mass(), M.get_com()).CopyToFullMatrix3()))

        self.reaction_forces_input = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()]))
        self.body_poses_input = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self.body_spatial_accelerations_input = self.DeclareAbstractInputPort(
            "body_spatial_accelerations", AbstractValue.Make([SpatialAcceleration()]))
        self.body_spatial_velocities_input = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))

        bias = draw_bias(config, n, np.random.default_rng([config.seed, 0]))
        self._wrench_state = self.DeclareDiscreteState(6 * n)
        # Bias and drift (6n each), then the sample count and the seed.
        self._noise_state = self.DeclareDiscreteState(
            BasicVector(np.concatenate([bias.ravel(), np.zeros(6 * n),
                                        [0.0, float(config.seed)]])))
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._sample)
        self.wrenches_output = self.DeclareStateOutputPort("wrenches", self._wrench_state)

    @property
    def fingertips(self) -> tuple[Fingertip, ...]:
        """The resolved fingertips, in output order."""
        return self._tips

    @property
    def config(self) -> FingertipSensorConfig:
        return self._config

    def set_seed(self, context, seed: int) -> None:
        """Reseeds the noise in ``context``: redraws the bias, zeroes drift."""
        n = len(self._tips)
        bias = draw_bias(self._config, n, np.random.default_rng([int(seed), 0]))
        context.SetDiscreteState(self._noise_state, np.concatenate(
            [bias.ravel(), np.zeros(6 * n), [0.0, float(int(seed))]]))

    def CalcTrueWrenches(self, context) -> np.ndarray:
        """The noise-free wrenches (n, 6), [tau; f] in S, from the inputs."""
        reactions = self.reaction_forces_input.Eval(context)
        X_WB = self.body_poses_input.Eval(context)
        A_WB = self.body_spatial_accelerations_input.Eval(context)
        V_WB = (self.body_spatial_velocities_input.Eval(context)
                if self.body_spatial_velocities_input.HasValue(context) else None)
        wrenches = np.empty((len(self._tips), 6))
        for i, (tip, (mass, p_TTcm, I_Tcm)) in enumerate(zip(self._tips, self._inertia)):
            b = int(tip.body.index())
            X_WT = X_WB[b]
            R_WT = X_WT.rotation().matrix()
            X_WS = X_WT @ tip.X_TS
            R_WS = X_WS.rotation().matrix()
            p_WS = X_WS.translation()
            p_TcmW = R_WT @ p_TTcm  # from To to Tcm, in W
            p_WTcm = X_WT.translation() + p_TcmW
            I_W = R_WT @ I_Tcm @ R_WT.T
            alpha, a_To = A_WB[b].rotational(), A_WB[b].translational()
            w = np.zeros(3) if V_WB is None else V_WB[b].rotational()
            # Rate of change of the tip's momentum, about Tcm.
            a_Tcm = a_To + np.cross(alpha, p_TcmW) + np.cross(w, np.cross(w, p_TcmW))
            f_net = mass * a_Tcm
            tau_net_Tcm = I_W @ alpha + np.cross(w, I_W @ w)
            # Joint reaction on T, about So, re-expressed in W.
            F_joint = reactions[int(tip.joint.index())]
            f_joint = R_WS @ F_joint.translational()
            tau_joint_So = R_WS @ F_joint.rotational()
            f_contact = f_net - mass * self._g_W - f_joint
            # Moments about So: the net one shifted from Tcm, less the joint's
            # (gravity acts at Tcm).
            p_SoTcm = p_WTcm - p_WS
            tau_contact_So = (tau_net_Tcm + np.cross(p_SoTcm, f_net)
                              - np.cross(p_SoTcm, mass * self._g_W) - tau_joint_So)
            wrenches[i, :3] = R_WS.T @ tau_contact_So
            wrenches[i, 3:] = R_WS.T @ f_contact
        return wrenches

    def _sample(self, context, discrete_state) -> None:
        n = len(self._tips)
        noise = context.get_discrete_state(self._noise_state).get_value()
        bias = noise[:6 * n].reshape(n, 6)
        drift = noise[6 * n:12 * n].reshape(n, 6)
        count, seed = int(noise[-2]), int(noise[-1])
        rng = np.random.default_rng([seed, 1, count])
        drift = step_drift(drift, self._config, self._config.period, rng)
        F_true = self.CalcTrueWrenches(context)
        reading = measure(F_true, self._config, bias=bias, drift=drift, rng=rng)
        # A NaN input (e.g. a diverged plant) is passed on as is: the
        # localiser reports it as not valid.
        discrete_state.set_value(self._wrench_state, reading.ravel())
        discrete_state.set_value(self._noise_state, np.concatenate(
            [bias.ravel(), drift.ravel(), [count + 1.0, float(seed)]]))
