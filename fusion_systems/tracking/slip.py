"""Slip evidence from the fingertips: a contact force near the edge of its
friction cone, or a contact moving over its tip.

Pure numpy on what the robot measures: the compensated contact forces and the
localised contacts, both in each fingertip's sensor frame S (so the fingers'
own motion does not count as the contact moving).
"""


import dataclasses

import numpy as np

__all__ = ["SlipConfig", "SlipEvidence", "slip_evidence"]


@dataclasses.dataclass
class SlipConfig:
    """When the fingertips say the object slips."""

    # The friction coefficient the robot believes its pads have on objects
    # (the contact localiser's cone, ContactLocaliserConfig's default).
    friction_coefficient: float = 1.0
    # A force whose tangential part exceeds this fraction of the cone's
    # limit is at the cone's edge.
    cone_fraction: float = 0.8
    # A contact moving over its tip faster than this (m/s), over the last
    # `tip_window_s` (a single tactile sample's localisation noise on the
    # compliant pads would be a speed of several cm/s), slides.
    tip_speed: float = 0.02
    tip_window_s: float = 0.1
    # Contacts with a smaller normal force are not judged (N).
    min_normal_force: float = 0.5
    # The filter's random walk is this many times wider (in variance) while
    # slipping, and for `hold_s` after the last evidence.
    noise_scale: float = 400.0
    hold_s: float = 0.3
    # A contact fit whose innovation has a larger normalised squared size
    # (chi-square, 6 dof: 99.9 % is 22.5) says the object moved in the hand.
    innovation_gate: float = 22.5
    # Whether a contact is judged only once it has been held through a
    # whole window (`tip_window_s` of samples in the hold): the grip
    # established, as slip detection is run in a grasp controller's hold
    # phase, after the contact's onset (Romano et al. 2011, IEEE T-RO
    # 27(6)), and the speed then over the window, as its noise argument
    # above asks. False (the default, at which README's tracking numbers
    # were measured) judges every contact from its first sample, the speed
    # from the oldest sample kept: at each squeeze the first samples compare
    # samples one period apart, and the forces and localisations of pads
    # still forming their patches read as slip.
    full_window: bool = False

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type is bool:
                continue
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"tracking.slip.{field.name} must be "
                                 f"positive, got {value!r}")


@dataclasses.dataclass(frozen=True)
class SlipEvidence:
    """Per finger: ``cone_ratio`` |f_t| / (mu |f_n|) (nan where not
    judged), ``tip_speed`` (m/s, nan where not judged); ``slipping`` and
    the ``reason`` in words ("" when not slipping); ``at_cone_edge`` and
    ``sliding``, which evidence it was."""

    cone_ratio: np.ndarray
    tip_speed: np.ndarray
    slipping: bool
    reason: str
    at_cone_edge: bool = False
    sliding: bool = False


def slip_evidence(f_S: np.ndarray, p_SC: np.ndarray, n_S: np.ndarray,
                  valid: np.ndarray, p_SC_before: np.ndarray | None,
                  dt: float, config: SlipConfig) -> SlipEvidence:
    """The slip evidence of one tactile sample.

    Args:
        f_S: (n, 3) the force the object applies on each tip, in S (N).
        p_SC, n_S: (n, 3) the localised contact points and normals (out of
            the tip) in S.
        valid: (n,) bool, the fingers in contact.
        p_SC_before: (n, 3) the contacts ``dt`` seconds earlier (nan where
            there was none), or None.
        dt: seconds between the two samples.
        config: the thresholds.
    """
    f_S, n_S = np.asarray(f_S, float), np.asarray(n_S, float)
    valid = np.asarray(valid, bool)
    normal = -np.einsum("ni,ni->n", f_S, n_S)  # pressing into the tip
    tangential = np.linalg.norm(f_S + normal[:, None] * n_S, axis=1)
    judged = valid & (normal > config.min_normal_force)
    cone = np.where(judged, tangential / (config.friction_coefficient
                                          * np.maximum(normal, 1e-9)), np.nan)
    speed = np.full(len(valid), np.nan)
    if p_SC_before is not None and dt > 0:
        moved = np.linalg.norm(np.asarray(p_SC, float) - p_SC_before, axis=1)
        speed = np.where(judged & np.isfinite(moved), moved / dt, np.nan)
    reasons = []
    with np.errstate(invalid="ignore"):
        edge = np.flatnonzero(cone > config.cone_fraction)
        sliding = np.flatnonzero(speed > config.tip_speed)
    if len(edge):
        reasons.append(f"fingers {edge.tolist()} at the friction cone's edge")
    if len(sliding):
        reasons.append(f"contacts {sliding.tolist()} sliding over the tips")
    return SlipEvidence(cone, speed, bool(reasons), "; ".join(reasons),
                        bool(len(edge)), bool(len(sliding)))
