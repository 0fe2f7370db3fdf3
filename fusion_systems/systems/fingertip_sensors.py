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

from fusion_systems.contact_sensing.noise import (CounterRng, FingertipSensorConfig,
                                                  draw_bias, measure, step_drift)

__all__ = ["ConnectFingertipSensors", "FingertipForceSensors",
           "FingertipSensorConfig", "Fingertip", "resolve_fingertips"]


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
    Sample k's noise is a pure function of the seed and k (a counter-based
    stream, see :class:`~fusion_systems.contact_sensing.noise.CounterRng`),
    so a run is deterministic under a seed.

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
        self._body_indices = [int(tip.body.index()) for tip in self._tips]
        self._joint_indices = [int(tip.joint.index()) for tip in self._tips]
        self._mass = np.empty((n, 1))
        self._p_TTcm = np.empty((n, 3))
        self._I_Tcm = np.empty((n, 3, 3))
        self._K = np.empty((n, 6, 12))
        for i, tip in enumerate(self._tips):
            self._mass[i], self._p_TTcm[i], self._I_Tcm[i], self._K[i] = _tip_constants(
                tip.body.default_spatial_inertia(), tip.X_TS)
        self._noise = CounterRng()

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
        """The noise-free wrenches (n, 6), [tau; f] in S, from the inputs.

        All tips at once: per tip only the inputs are gathered in Python; each
        tip's constant geometry and inertia are folded into one 6 x 12 matrix
        at construction."""
        reactions = self.reaction_forces_input.Eval(context)
        X_WB = self.body_poses_input.Eval(context)
        A_WB = self.body_spatial_accelerations_input.Eval(context)
        bodies = self._body_indices
        n = len(bodies)
        R_WT = np.array([X_WB[b].GetAsMatrix34() for b in bodies])[:, :, :3]
        # Rows alpha, a_To - g and w (the tip's angular velocity) in W, then
        # re-expressed in T, where the tip's inertia is constant.
        q_W = np.empty((n, 3, 3))
        q_W[:, :2] = np.array([A_WB[b].get_coeffs() for b in bodies]).reshape(n, 2, 3)
        q_W[:, 1] -= self._g_W
        has_velocities = self.body_spatial_velocities_input.HasValue(context)
        if has_velocities:
            V_WB = self.body_spatial_velocities_input.Eval(context)
            q_W[:, 2] = [V_WB[b].rotational() for b in bodies]
        q_T = np.einsum("nji,nkj->nki", R_WT, q_W)
        u = np.zeros((n, 12))
        u[:, :6] = q_T[:, :2].reshape(n, 6)
        if has_velocities:
            # The velocity-product terms w x (I w) and m w x (w x c).
            w, c = q_T[:, 2], self._p_TTcm
            u[:, 6:9] = _cross(w, np.einsum("nij,nj->ni", self._I_Tcm, w))
            u[:, 9:] = self._mass * (w * np.einsum("ni,ni->n", w, c)[:, np.newaxis]
                                     - c * np.einsum("ni,ni->n", w, w)[:, np.newaxis])
        F_joint = np.array([reactions[j].get_coeffs() for j in self._joint_indices])
        return np.einsum("nij,nj->ni", self._K, u) - F_joint

    def _sample(self, context, discrete_state) -> None:
        n = len(self._tips)
        noise = context.get_discrete_state(self._noise_state).get_value()
        bias = noise[:6 * n].reshape(n, 6)
        drift = noise[6 * n:12 * n].reshape(n, 6)
        count, seed = int(noise[-2]), int(noise[-1])
        # The noise of sample `count` is a pure function of (seed, count).
        rng = self._noise.generator(seed, count)
        drift = step_drift(drift, self._config, self._config.period, rng)
        F_true = self.CalcTrueWrenches(context)
        reading = measure(F_true, self._config, bias=bias, drift=drift, rng=rng)
        # A NaN input (e.g. a diverged plant) is passed on as is: the
        # localiser reports it as not valid.
        discrete_state.set_value(self._wrench_state, reading.ravel())
        discrete_state.set_value(self._noise_state, np.concatenate(
            [bias.ravel(), drift.ravel(), [count + 1.0, float(seed)]]))


def _skew(v: np.ndarray) -> np.ndarray:
    """The matrix [v]x with [v]x b = v x b."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _tip_constants(M_TTo_T, X_TS: RigidTransform):
    """A tip's mass m, centre of mass c = p_TTcm, central inertia I_Tcm (in
    T), and K, the 6 x 12 map from u = [alpha; a_To - g; w x (I w);
    m w x (w x c)] (in T) to the wrench [tau; f] about So, in S, that the
    tip's motion needs besides gravity (Newton-Euler about Tcm, shifted to
    So; gravity acts at Tcm). The contact wrench is K u less the joint's."""
    m, c = M_TTo_T.get_mass(), np.asarray(M_TTo_T.get_com())
    I = M_TTo_T.CalcRotationalInertia().ShiftToCenterOfMass(m, c).CopyToFullMatrix3()
    C, D = _skew(c), _skew(c - X_TS.translation())  # D: from So to Tcm
    eye, zero = np.eye(3), np.zeros((3, 3))
    # f_e = m (a_To - g) - m [c]x alpha + m w x (w x c);
    # tau_So = I alpha + w x (I w) + [d]x f_e.
    L = np.block([[I - m * D @ C, m * D, eye, D],
                  [-m * C, m * eye, zero, eye]])
    R_ST = X_TS.rotation().matrix().T
    return m, c, I, np.kron(np.eye(2), R_ST) @ L


# The Levi-Civita symbol: a cross product over stacked vectors is one einsum,
# far cheaper than np.cross for a handful of 3-vectors.
_EPSILON = np.zeros((3, 3, 3))
_EPSILON[[0, 1, 2], [1, 2, 0], [2, 0, 1]] = 1.0
_EPSILON[[0, 2, 1], [2, 1, 0], [1, 0, 2]] = -1.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ijk,...j,...k->...i", _EPSILON, a, b)


def ConnectFingertipSensors(builder, plant: MultibodyPlant,
                            sensors: FingertipForceSensors) -> None:
    """Connects the four plant outputs ``sensors`` reads (reaction forces,
    body poses, spatial accelerations and velocities)."""
    builder.Connect(plant.get_reaction_forces_output_port(),
                    sensors.reaction_forces_input)
    builder.Connect(plant.get_body_poses_output_port(), sensors.body_poses_input)
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    sensors.body_spatial_accelerations_input)
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    sensors.body_spatial_velocities_input)
