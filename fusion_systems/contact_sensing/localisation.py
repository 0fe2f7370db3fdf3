"""Intrinsic contact sensing (Bicchi, Salisbury and Brock 1993).

A 6-axis force/torque sensor under a convex fingertip surface measures the
wrench ``F_S = [tau; f]`` (Drake ``SpatialForce`` order) that the object
applies to the fingertip, about the origin of the sensor frame S and expressed
in S. A single contact at the point C on the surface, with outward unit normal
``n`` (out of the fingertip, into the object) and a torsional moment ``k``
about ``n`` (soft-finger torsion), explains it when::

    tau = p_SC x f + k n,   C on the surface,   f . n < 0.

``f . n < 0`` is the sign convention: the force the object applies presses
INTO the fingertip. The normal component is ``f_n = -f . n > 0`` and the
tangential component ``f_t = f + f_n n`` must lie in the friction cone,
``|f_t| <= mu f_n``.

On a closed convex surface the equations have two solutions, the point where
the line of action enters the surface and the one where it leaves; the entry
point is the one where the force presses in, so it is the one returned. A
force pulling the surface is therefore indistinguishable, from the wrench
alone, from a push on the far side (the negated wrench is explained by a push
at another point); what can be detected is a force tangent to the surface (the
line of action misses it) and a force outside the friction cone.

Sphere: closed form. Writing ``r = p_SC - center`` and ``sigma = k / R``, the
torque about the centre is ``tau_o = r x f + sigma r``; splitting ``r`` along
and across ``f`` gives a quadratic in ``sigma**2`` with exactly one
non-negative root. Ellipsoid: Levenberg-Marquardt (scipy ``least_squares``)
on the point ``r = diag(a) u / |u|``, started where the wrench's central axis
enters the ellipsoid and at the point whose normal opposes ``f``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.math import SpatialForce
from scipy.optimize import least_squares

from fusion_systems.contact_sensing.surfaces import Ellipsoid, Sphere

# Reasons reported with valid=False (valid estimates report "ok").
REASON_OK = "ok"
REASON_NOT_FINITE = "wrench is not finite"
REASON_SMALL_FORCE = "force below min_force"
REASON_MISSES = "line of action misses the surface (force tangent to it)"
REASON_FRICTION = "force outside the friction cone"
REASON_NO_SOLUTION = "no point on the surface explains the wrench"

# A force whose normal component is below this fraction of |f| is tangent.
_TANGENT_TOLERANCE = 1e-9
# Ellipsoid solve: the relative residual a solution must reach.
_ELLIPSOID_RESIDUAL_TOLERANCE = 1e-9


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


@dataclasses.dataclass(frozen=True)
class ContactEstimate:
    """One localised contact, in the sensor frame S.

    Attributes:
        p_SC: The contact point C on the surface (m), shape (3,).
        n_S: The unit surface normal at C, out of the fingertip into the
            object, shape (3,).
        torsion: The torsional moment k about ``n_S`` (N m).
        valid: Whether the wrench is explained by a contact pressing into the
            surface inside the friction cone.
        reason: ``"ok"`` or why the estimate is not valid. When not valid,
            ``p_SC`` is the surface centre, ``n_S`` zero and ``torsion`` 0:
            never NaN.
    """

    p_SC: np.ndarray
    n_S: np.ndarray
    torsion: float
    valid: bool
    reason: str


@dataclasses.dataclass(frozen=True)
class ContactEstimates:
    """K localised contacts (see :class:`ContactEstimate`), as arrays.

    Attributes:
        p_SC: (K, 3) contact points in S (m).
        n_S: (K, 3) unit outward normals in S (zero where not valid).
        torsion: (K,) torsional moments (N m).
        valid: (K,) bool mask.
        reason: K reason strings (``"ok"`` where valid).
    """

    p_SC: np.ndarray
    n_S: np.ndarray
    torsion: np.ndarray
    valid: np.ndarray
    reason: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.reason)

    def __getitem__(self, i: int) -> ContactEstimate:
        return ContactEstimate(_readonly(self.p_SC[i]), _readonly(self.n_S[i]),
                               float(self.torsion[i]), bool(self.valid[i]),
                               self.reason[i])


def _check_surface(surface) -> None:
    if not isinstance(surface, (Sphere, Ellipsoid)):
        raise ValueError(
            f"surface must be a Sphere or an Ellipsoid, got {type(surface).__name__}")


def _check_options(friction_coefficient, min_force) -> tuple[float, float]:
    try:
        mu = float(friction_coefficient)
    except (TypeError, ValueError):
        mu = np.nan
    if not mu > 0:  # also rejects NaN; inf (no friction limit) is allowed
        raise ValueError(
            f"friction_coefficient must be positive, got {friction_coefficient!r}")
    try:
        f_min = float(min_force)
    except (TypeError, ValueError):
        f_min = np.nan
    if not (np.isfinite(f_min) and f_min >= 0):
        raise ValueError(f"min_force must be finite and >= 0, got {min_force!r}")
    return mu, f_min


def _as_wrenches(F_S, *, batch: bool) -> np.ndarray:
    """F_S as a (K, 6) float array (K = 1 unless ``batch``)."""
    if isinstance(F_S, SpatialForce):
        F_S = F_S.get_coeffs()
    elif batch and isinstance(F_S, (list, tuple)) and F_S and all(
            isinstance(F, SpatialForce) for F in F_S):
        F_S = [F.get_coeffs() for F in F_S]
    try:
        wrenches = np.asarray(F_S, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"F_S must be a SpatialForce or numeric [tau; f], got {type(F_S).__name__}")
    if batch:
        if wrenches.ndim != 2 or wrenches.shape[1] != 6:
            raise ValueError(f"F_S must have shape (K, 6), got {wrenches.shape}")
        return wrenches
    if wrenches.shape != (6,):
        raise ValueError(
            f"F_S must be a SpatialForce or a 6-vector [tau; f], got shape {wrenches.shape}")
    return wrenches[np.newaxis]


def _classify(f, n, mu, solved):
    """Reasons (K,) for solved contacts: tangency, then the friction cone."""
    f_norm = np.linalg.norm(f, axis=1)
    f_n = -np.einsum("ij,ij->i", f, n)
    f_t = np.linalg.norm(f + f_n[:, None] * n, axis=1)
    reasons = np.full(len(f), REASON_OK, dtype=object)
    with np.errstate(invalid="ignore"):  # inf * 0 for a tangent force
        outside = f_t > mu * f_n
    reasons[outside] = REASON_FRICTION
    reasons[f_n <= _TANGENT_TOLERANCE * f_norm] = REASON_MISSES
    reasons[~solved] = REASON_NO_SOLUTION
    return reasons


def _solve_spheres(tau_o: np.ndarray, f: np.ndarray, radius: float):
    """Closed-form entry-point solutions r (K,3) and sigma = k / R (K,)."""
    R2 = radius * radius
    F2 = np.einsum("ij,ij->i", f, f)
    f_hat = f / np.sqrt(F2)[:, None]
    t_par = np.einsum("ij,ij->i", tau_o, f_hat)
    t_perp = tau_o - t_par[:, None] * f_hat
    T2 = np.einsum("ij,ij->i", t_perp, t_perp)
    # R^2 s^2 + b s + c = 0 for s = sigma^2; c <= 0 so one root is >= 0.
    # Pick the form without cancellation.
    b = F2 * R2 - t_par**2 - T2
    c = -F2 * t_par**2
    root = np.sqrt(b * b - 4.0 * R2 * c)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(b > 0, -2.0 * c / (b + root), (root - b) / (2.0 * R2))
    s = np.where(np.isfinite(s), np.maximum(s, 0.0), 0.0)
    # The entry point has r . f < 0, so sigma has the sign opposite to t_par.
    sigma = -np.copysign(np.sqrt(s), t_par)
    # (sigma + [. x f]) r_perp = t_perp inverted on the plane across f.
    r_perp = (sigma[:, None] * t_perp - np.cross(t_perp, f)) / (s + F2)[:, None]
    # Along f: alpha = t_par / sigma, or from |r| = R when sigma is small.
    alpha_sq = np.maximum(R2 - np.einsum("ij,ij->i", r_perp, r_perp), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha_from_sigma = t_par / sigma
    use_sqrt = (alpha_sq > 0.25 * R2) | (sigma == 0)
    alpha = np.where(use_sqrt, -np.sqrt(alpha_sq), alpha_from_sigma)
    r = r_perp + alpha[:, None] * f_hat
    return r, sigma


def _ellipsoid_candidates(tau_o, f, axes):
    """Starting points on the ellipsoid: central-axis entry and the point
    whose normal opposes f."""
    F2 = f @ f
    f_hat = f / np.sqrt(F2)
    D = 1.0 / axes**2
    starts = []
    p0 = np.cross(f, tau_o) / F2  # the central axis: p0 + lambda f_hat
    qa, qb, qc = f_hat @ (D * f_hat), 2.0 * p0 @ (D * f_hat), p0 @ (D * p0) - 1.0
    disc = qb * qb - 4.0 * qa * qc
    if disc > 0:
        starts.append(p0 + (-qb - np.sqrt(disc)) / (2.0 * qa) * f_hat)
    support = -(axes**2) * f_hat
    starts.append(support / np.sqrt(support @ (D * support)))
    return starts


def _solve_ellipsoid(tau_o, f, axes):
    """Best entry-point solution (r, k, solved) for one wrench."""
    D = 1.0 / axes**2
    scale = np.sqrt(f @ f) * axes.max()

    def point_normal(u):
        r = axes * u / np.linalg.norm(u)
        g = D * r
        return r, g / np.linalg.norm(g)

    def residual(u):
        r, n = point_normal(u)
        e = tau_o - np.cross(r, f)
        return np.append((e - (e @ n) * n) / scale, np.linalg.norm(u) - 1.0)

    best = None
    for r0 in _ellipsoid_candidates(tau_o, f, axes):
        sol = least_squares(residual, r0 / axes, method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        r, n = point_normal(sol.x)
        pressing = f @ n < 0
        converged = np.linalg.norm(sol.fun[:3]) < _ELLIPSOID_RESIDUAL_TOLERANCE
        rank = (not converged, not pressing)
        if best is None or rank < best[0]:
            k = (tau_o - np.cross(r, f)) @ n
            best = (rank, r, n, k)
            if rank == (False, False):
                break
    _, r, n, k = best
    return r, n, k, not best[0][0]


def localise_contacts(F_S, surface: Sphere | Ellipsoid, *,
                      friction_coefficient: float = 1.0,
                      min_force: float = 1e-6) -> ContactEstimates:
    """Localises the contact of each of K wrenches on one fingertip surface.

    Vectorised over all K in closed form for a :class:`Sphere`; one
    iterative solve per wrench for an :class:`Ellipsoid`.

    Args:
        F_S: (K, 6) wrenches [tau; f] (N m, N) that the object applies to the
            fingertip, about S's origin, in S; or a list of SpatialForce.
        surface: The fingertip surface in S.
        friction_coefficient: mu of the friction cone |f_t| <= mu f_n
            (``np.inf`` accepts any tangential force).
        min_force: Wrenches with |f| below this (N) report no contact.

    Returns:
        ContactEstimates with arrays over K; invalid rows hold the surface
        centre, a zero normal and zero torsion, never NaN.

    Raises:
        ValueError: naming the argument, for a wrong shape or type of F_S, a
            surface that is not a Sphere or Ellipsoid, or a non-positive
            friction coefficient or negative min_force.
    """
    wrenches = _as_wrenches(F_S, batch=True)
    _check_surface(surface)
    mu, f_min = _check_options(friction_coefficient, min_force)
    return _localise(wrenches, surface, mu, f_min)


def localise_contact(F_S, surface: Sphere | Ellipsoid, *,
                     friction_coefficient: float = 1.0,
                     min_force: float = 1e-6) -> ContactEstimate:
    """Localises one contact from the wrench at the fingertip sensor.

    Args:
        F_S: The wrench the object applies to the fingertip, about S's
            origin, expressed in S: a SpatialForce or a 6-vector [tau; f]
            (N m, N).
        surface: The fingertip surface (Sphere or Ellipsoid) in S.
        friction_coefficient: mu of the friction cone |f_t| <= mu f_n.
        min_force: A force below this (N) reports no contact.

    Returns:
        The ContactEstimate (see the module docstring for the conventions).

    Raises:
        ValueError: naming the argument, as :func:`localise_contacts`.
    """
    wrenches = _as_wrenches(F_S, batch=False)
    _check_surface(surface)
    mu, f_min = _check_options(friction_coefficient, min_force)
    return _localise(wrenches, surface, mu, f_min)[0]


def _localise(wrenches: np.ndarray, surface, mu: float,
              f_min: float) -> ContactEstimates:
    K = len(wrenches)
    center = np.asarray(surface.center)
    p_SC = np.tile(center, (K, 1))
    n_S = np.zeros((K, 3))
    torsion = np.zeros(K)
    reasons = np.full(K, REASON_OK, dtype=object)

    finite = np.all(np.isfinite(wrenches), axis=1)
    reasons[~finite] = REASON_NOT_FINITE
    f_norm = np.linalg.norm(np.where(finite[:, None], wrenches[:, 3:], 0.0), axis=1)
    strong = finite & (f_norm >= f_min) & (f_norm > 0)
    reasons[finite & ~strong] = REASON_SMALL_FORCE

    idx = np.flatnonzero(strong)
    if len(idx):
        f = wrenches[idx, 3:]
        tau_o = wrenches[idx, :3] - np.cross(center, f)
        if isinstance(surface, Sphere):
            r, sigma = _solve_spheres(tau_o, f, surface.radius)
            n = r / surface.radius
            k = sigma * surface.radius
            solved = np.all(np.isfinite(r), axis=1)
        else:
            axes = np.asarray(surface.semi_axes)
            sols = [_solve_ellipsoid(t, fi, axes) for t, fi in zip(tau_o, f)]
            r = np.array([s[0] for s in sols])
            n = np.array([s[1] for s in sols])
            k = np.array([s[2] for s in sols])
            solved = np.array([s[3] for s in sols])
        solved &= np.all(np.isfinite(n), axis=1) & np.isfinite(k)
        safe = solved[:, None]
        sub_reasons = _classify(f, np.where(safe, n, 0.0), mu, solved)
        good = sub_reasons == REASON_OK
        reasons[idx] = sub_reasons
        p_SC[idx[good]] = center + r[good]
        n_S[idx[good]] = n[good]
        torsion[idx[good]] = k[good]

    valid = np.array(reasons == REASON_OK, dtype=bool)
    valid.setflags(write=False)
    return ContactEstimates(_readonly(p_SC), _readonly(n_S), _readonly(torsion),
                            valid, tuple(reasons.tolist()))
