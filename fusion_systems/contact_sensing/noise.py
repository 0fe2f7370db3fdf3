"""A 6-axis force/torque sensor's noise model (pure numpy).

Defaults are an ATI Nano17 (SI-12-0.12 calibration): resolution 1/320 N and
1/64 N mm, Gaussian noise of the size of one resolution step, quantisation to
the resolution, and optional constant bias and random-walk drift. Wrenches are
in Drake ``SpatialForce`` order [tau; f] (N m, N).
"""

from __future__ import annotations

import dataclasses

import numpy as np

NANO17_FORCE_RESOLUTION = 1.0 / 320.0  # N
NANO17_TORQUE_RESOLUTION = 1.0 / 64.0 * 1e-3  # N m (1/64 N mm)


@dataclasses.dataclass
class FingertipSensorConfig:
    """How the fingertip F/T sensors sample and corrupt the true wrench.

    Attributes:
        period: Sampling period (s); 1 kHz by default.
        force_resolution: Quantisation step of each force axis (N).
        torque_resolution: Quantisation step of each torque axis (N m).
        force_noise_std: Standard deviation of white Gaussian force noise (N).
        torque_noise_std: Standard deviation of white torque noise (N m).
        force_bias_std: Standard deviation of each sensor's constant force
            bias, drawn once from the seed (N).
        torque_bias_std: The same for the torque bias (N m).
        force_drift_rate: Random-walk drift of the force, standard deviation
            per square-root second (N / sqrt(s)).
        torque_drift_rate: The same for the torque (N m / sqrt(s)).
        quantise: Whether to round readings to the resolution.
        seed: Seeds the noise, bias and drift (deterministic).
    """

    period: float = 1e-3
    force_resolution: float = NANO17_FORCE_RESOLUTION
    torque_resolution: float = NANO17_TORQUE_RESOLUTION
    force_noise_std: float = NANO17_FORCE_RESOLUTION
    torque_noise_std: float = NANO17_TORQUE_RESOLUTION
    force_bias_std: float = 0.0
    torque_bias_std: float = 0.0
    force_drift_rate: float = 0.0
    torque_drift_rate: float = 0.0
    quantise: bool = True
    seed: int = 0

    def __post_init__(self):
        if not (np.isfinite(self.period) and self.period > 0):
            raise ValueError(f"period must be positive, got {self.period!r}")
        for name in ("force_resolution", "torque_resolution", "force_noise_std",
                     "torque_noise_std", "force_bias_std", "torque_bias_std",
                     "force_drift_rate", "torque_drift_rate"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if self.quantise and (self.force_resolution <= 0 or self.torque_resolution <= 0):
            raise ValueError("quantise needs positive force_resolution and torque_resolution")

    @classmethod
    def noise_free(cls, *, period: float = 1e-3) -> "FingertipSensorConfig":
        """An ideal sensor: no noise, bias, drift or quantisation."""
        return cls(period=period, force_noise_std=0.0, torque_noise_std=0.0,
                   quantise=False)


def _per_axis(torque: float, force: float) -> np.ndarray:
    return np.repeat([torque, force], 3)


def draw_bias(config: FingertipSensorConfig, num_sensors: int,
              rng: np.random.Generator) -> np.ndarray:
    """Each sensor's constant bias (num_sensors, 6)."""
    std = _per_axis(config.torque_bias_std, config.force_bias_std)
    return rng.standard_normal((num_sensors, 6)) * std


def step_drift(drift: np.ndarray, config: FingertipSensorConfig, dt: float,
               rng: np.random.Generator) -> np.ndarray:
    """Advances the random-walk drift (num_sensors, 6) by ``dt`` seconds."""
    rate = _per_axis(config.torque_drift_rate, config.force_drift_rate)
    return drift + rng.standard_normal(drift.shape) * rate * np.sqrt(dt)


def measure(F_true: np.ndarray, config: FingertipSensorConfig, *,
            bias: np.ndarray, drift: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """A reading (num_sensors, 6) of the true wrenches [tau; f]: true value
    plus bias, drift and white noise, quantised to the resolution."""
    std = _per_axis(config.torque_noise_std, config.force_noise_std)
    reading = F_true + bias + drift + rng.standard_normal(F_true.shape) * std
    if config.quantise:
        step = _per_axis(config.torque_resolution, config.force_resolution)
        reading = np.round(reading / step) * step
    return reading
