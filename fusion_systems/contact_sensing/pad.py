"""Compliant spherical fingertip pads: how deep an object presses into one.

Intrinsic contact sensing (``localisation.py``) puts the contact where the
wrench's line of action enters the undeformed tip. A rubber pad yields: the
object's surface sits a depth ``d`` inside the undeformed sphere, and the
line of action passes through the contact patch's centroid there, at about
``R - d`` from the centre. Localising on the concentric sphere of radius
``R - d(f_n)`` puts the contact on the object's surface.

The depth follows the hydroelastic model of the pad (Elandt et al. 2019,
Drake's compliant hydroelastic sphere): pressure ``p = E (1 - r / R)`` at
distance ``r`` from the centre. Against a flat, rigid surface at depth ``d``
the patch is a disc, and integrating ``p`` over it gives the normal force

    f_n = pi E (d^2 - 2 d^3 / (3 R)),   0 <= d <= R,

increasing in ``d`` up to ``pi E R^2 / 3``. The object's curvature is not
known to the localiser; a convex object presses deeper than this flat-surface
depth for the same force.
"""

from __future__ import annotations

import numpy as np

from fusion_systems.contact_sensing.localisation import (ContactEstimates,
                                                         localise_contacts)
from fusion_systems.contact_sensing.surfaces import Sphere

# Newton steps on f_n(d): from d = sqrt(f_n / (pi E)), the small-depth root,
# three reach rounding for d < R / 2 (the cubic term is then small).
_NEWTON_STEPS = 3
# Passes of localise -> depth -> localise: the normal force moves with the
# localised normal, by a fraction of a percent after the second pass.
_PASSES = 2

REASON_SATURATED = ("normal force beyond what the pad holds (it would press "
                    "through the whole pad)")


def _check_modulus(modulus) -> float:
    if not (np.isfinite(modulus) and modulus > 0):
        raise ValueError(f"pad modulus must be positive (Pa), got {modulus!r}")
    return float(modulus)


def pad_depth(normal_force, radius: float, modulus: float) -> np.ndarray:
    """How deep (m) a flat rigid surface presses into a compliant sphere.

    Args:
        normal_force: (K,) or scalar normal forces (N); negative ones count
            as 0.
        radius: the pad's undeformed radius R (m).
        modulus: its hydroelastic modulus E (Pa).

    Returns:
        The depths d (m), the same shape as ``normal_force``, at most R (a
        force beyond ``pi E R^2 / 3`` would push through the whole pad).
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"pad radius must be positive (m), got {radius!r}")
    E = _check_modulus(modulus)
    f = np.maximum(np.asarray(normal_force, float), 0.0)
    if not np.all(np.isfinite(f)):
        raise ValueError("normal_force must be finite")
    R = float(radius)
    d = np.minimum(np.sqrt(f / (np.pi * E)), R)
    for _ in range(_NEWTON_STEPS):
        residual = np.pi * E * (d * d - 2.0 * d ** 3 / (3.0 * R)) - f
        slope = 2.0 * np.pi * E * d * (1.0 - d / R)
        step = np.divide(residual, slope, out=np.zeros_like(d), where=slope > 0)
        d = np.clip(d - step, 0.0, R)
    return d


def localise_contacts_on_pad(F_S, sphere: Sphere, modulus: float, *,
                             friction_coefficient: float = 1.0,
                             min_force: float = 1e-6) -> ContactEstimates:
    """:func:`localise_contacts` on a compliant spherical pad: each wrench
    localised on the sphere shrunk by its own pad depth (see the module
    docstring), so the contact lies on the object's surface, not on the
    undeformed tip.

    Args:
        F_S: (K, 6) wrenches [tau; f] about S's origin, in S.
        sphere: the pad's undeformed surface in S (the localiser's model).
        modulus: the pad's hydroelastic modulus as the robot believes it (Pa).
        friction_coefficient, min_force: as :func:`localise_contacts`.
    """
    if not isinstance(sphere, Sphere):
        raise ValueError("a compliant pad is modelled as a Sphere, got "
                         f"{type(sphere).__name__}")
    _check_modulus(modulus)
    wrenches = np.asarray(F_S, float).reshape(-1, 6)
    estimates = localise_contacts(wrenches, sphere,
                                  friction_coefficient=friction_coefficient,
                                  min_force=min_force)
    for _ in range(_PASSES):
        # f is the force on the tip; the normal n points into the object.
        f_n = -np.einsum("ki,ki->k", wrenches[:, 3:], estimates.n_S)
        depth = pad_depth(np.where(estimates.valid, f_n, 0.0), sphere.radius, modulus)
        rows = [_saturated(sphere) if d >= sphere.radius else
                localise_contacts(wrench[None], Sphere(sphere.radius - d, sphere.center),
                                  friction_coefficient=friction_coefficient,
                                  min_force=min_force)
                if d > 0 else None for wrench, d in zip(wrenches, depth.tolist())]
        estimates = _merged(estimates, rows)
    return estimates


def _saturated(sphere: Sphere) -> ContactEstimates:
    """The one-row estimate of a wrench the pad model cannot place (not
    valid, as :class:`ContactEstimate` describes one)."""
    return ContactEstimates(np.asarray([sphere.center], float), np.zeros((1, 3)),
                            np.zeros(1), np.zeros(1, bool), (REASON_SATURATED,))


def _merged(estimates: ContactEstimates, rows) -> ContactEstimates:
    """``estimates`` with row k replaced by ``rows[k]`` (one-row estimates)
    where that is not None."""
    p_SC, n_S = estimates.p_SC.copy(), estimates.n_S.copy()
    torsion, valid = estimates.torsion.copy(), estimates.valid.copy()
    reason = list(estimates.reason)
    for k, row in enumerate(rows):
        if row is not None:
            p_SC[k], n_S[k] = row.p_SC[0], row.n_S[0]
            torsion[k], valid[k], reason[k] = row.torsion[0], row.valid[0], row.reason[0]
    return ContactEstimates(p_SC, n_S, torsion, valid, tuple(reason))
