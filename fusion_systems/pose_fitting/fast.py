"""Our rectifier: robust point-to-plane Levenberg-Marquardt on SE(3).

Like the paper it moves the contacts to the object (it fits X_OP, then
inverts), but each iteration makes one KD-tree query for all contacts against
the whole model (no regions), linearises point-to-plane residuals
m . (p - s) analytically in a twist [w, v] of the contacts (w, v in O), and
updates X_OP <- exp([w, v]) X_OP, a minimal parameterisation with no
quaternion norm to fix. Extras over the paper:

- a robust loss (Cauchy by default) with IRLS weights whose scale starts wide
  and shrinks (graduated non-convexity): far from the solution every contact
  pulls, near it a bad contact stops pulling once the others agree;
- contacts far from their nearest sample along its tangent plane use the
  direction to the sample instead of its normal (point-to-point), so a plane
  far away does not stall them;
- the contact-normal term (the paper's first future work): |m x n| with n the
  measured contact normal in O, zero when the surface normal at the match is
  parallel (or antiparallel) to it;
- a one-sided penetration term for spheres (fingertips not in contact) that
  the object must not swallow (the paper's second future work);
- an optional prior toward the initial estimate (``prior_weight``);
- the step is taken only in the observable subspace: along directions the
  residuals leave free (eigenvalues of the scaled J^T W J below
  ``unobservable_threshold``) the initial estimate is kept;
- failing fits (contacts left off the surface) are retried by least squares
  and from the model's centroid, and the best kept (see :func:`fit_fast`).

A grasp has a handful of contacts, so numpy's cost per call (about a
microsecond), not arithmetic, sets the time of an iteration: the loop keeps
the pose as one small matrix (see :func:`_wrapped_pose`), computes the
rotation step in closed form on floats, and makes as few numpy calls as it can.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from fusion_systems.pose_fitting.model_index import ModelIndex
from fusion_systems.pose_fitting.observability import (
    contact_rows, cross, eigh, free_from_eigen, normal_rows)
from fusion_systems.pose_fitting.result import PoseFit, RectifierOptions

_MAX_ROTATION_STEP = 0.5  # rad: beyond this the linearisation means little
_MAX_DAMPING = 1e8  # the step has vanished
_FAR_SPACINGS = 3.0  # tangential offset (in sample spacings) beyond which a contact is far
_SCALE_SHRINK = 0.25  # per accepted step, of the robust loss's scale


# --- the pose, wrapped -------------------------------------------------------
#
# X_OP = (R, t) is carried as the (4, 5) matrix G = [R^T; t^T] with its first
# two columns repeated: then [p_P, 1] @ G is each contact in O "wrapped",
# [p_x, p_y, p_z, p_x, p_y], whose shifted views give row-wise cross products
# in two numpy calls (:func:`_cross_wrapped`), and a step is one matrix product.

def _wrapped_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """G of X_OP = (R, t)."""
    G = np.empty((4, 5))
    G[:3, :3] = R.T
    G[3, :3] = t
    G[:, 3:] = G[:, :2]
    return G


def _pose_of(G: np.ndarray):
    """(R, t) of X_OP from its G."""
    return G[:3, :3].T, G[3, :3]


def _cross_wrapped(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Row-wise a x b into ``out`` (M, 3) from wrapped (M, 5) rows of a and b:
    (a x b)_i = a_(i+1) b_(i+2) - a_(i+2) b_(i+1), indices mod 3."""
    np.multiply(a[:, 1:4], b[:, 2:5], out=out)
    out -= a[:, 2:5] * b[:, 1:4]
    return out


def _stepped(G: np.ndarray, w, v) -> np.ndarray:
    """G of exp([w, v]) X_OP: the contacts rotated by the rotation vector w
    and then moved by v (floats; Rodrigues' formula on floats is several times
    cheaper than building a pydrake RotationMatrix)."""
    wx, wy, wz = w
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle < 1e-15:
        c, s, C, x, y, z = 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    else:
        x, y, z = wx / angle, wy / angle, wz / angle
        c, s = math.cos(angle), math.sin(angle)
        C = 1.0 - c
    # dR = c I + s [k]x + C k k^T. D = [dR^T; v^T], wrapped like G: rows of
    # dR^T are columns of dR.
    r0 = (c + C * x * x, C * x * y + s * z, C * x * z - s * y)
    r1 = (C * x * y - s * z, c + C * y * y, C * y * z + s * x)
    r2 = (C * x * z + s * y, C * y * z - s * x, c + C * z * z)
    vx, vy, vz = v
    D = np.array([[*r0, r0[0], r0[1]], [*r1, r1[0], r1[1]], [*r2, r2[0], r2[1]],
                  [vx, vy, vz, vx, vy]])
    # [R^T; t^T] dR^T + [0; v^T] = [(dR R)^T; (dR t + v)^T].
    G_new = G[:, :3] @ D[:3]
    G_new[3] += D[3]
    return G_new


# --- the robust loss -----------------------------------------------------------

def _robust(r: np.ndarray, scale: float, loss: str):
    """(IRLS weights, cost) of the residuals under ``loss`` with ``scale``."""
    if loss == "cauchy":
        z = r / scale
        z *= z
        return 1.0 / (1.0 + z), 0.5 * scale**2 * float(np.log1p(z).sum())
    if loss == "huber":
        a = np.abs(r)
        weights = np.minimum(1.0, scale / np.maximum(a, 1e-300))
        cost = np.where(a <= scale, 0.5 * r**2, scale * (a - 0.5 * scale))
        return weights, float(cost.sum())
    return np.ones_like(r), 0.5 * float(r @ r)


def _robust_cost(r: np.ndarray, scale: float, loss: str) -> float:
    """The cost alone of :func:`_robust`."""
    if loss == "cauchy":
        z = r / scale
        z *= z
        return 0.5 * scale**2 * float(np.log1p(z).sum())
    return _robust(r, scale, loss)[1]


def _robust_scale(abs_r: list, options: RectifierOptions) -> float:
    """max(robust_scale, 1.5 median |r|) of the residuals' magnitudes: on a
    handful of floats Python's sort beats np.median by several times."""
    a = sorted(abs_r)
    return max(options.robust_scale, 1.5 * a[len(a) // 2])


# --- residuals and their Jacobian ----------------------------------------------

class _State:
    """The residuals at one candidate pose (see :meth:`_Problem.evaluate`).

    Attributes: G (the pose, wrapped), pw and mw (the contacts and the
    directions m of their residuals in O, wrapped), r (the residuals m . (p - s)),
    squared (|p - s|^2), abs_r (|r| as floats), extra_cost (the normal,
    obstacle and prior terms), and those terms' data when they are on.
    """

    __slots__ = ("G", "pw", "mw", "r", "squared", "abs_r", "extra_cost",
                 "prior", "n", "normals", "e", "obstacle")

    def __init__(self, G, pw, mw, r, squared):
        self.G, self.pw, self.mw, self.r, self.squared = G, pw, mw, r, squared
        self.abs_r = list(map(abs, r.tolist()))
        self.extra_cost = 0.0
        self.prior = self.n = self.normals = self.e = self.obstacle = None

    @property
    def contacts_only(self) -> bool:
        """No normal term and no active penetration term."""
        return self.e is None and (self.obstacle is None or not len(self.obstacle[2]))


class _Problem:
    """Residuals and their Jacobian at candidates X_OP (as G)."""

    def __init__(self, index: ModelIndex, p_PC, n_PC, obstacles_P,
                 options: RectifierOptions, R_init: np.ndarray, t_init: np.ndarray,
                 loss: str):
        self.index = index
        self.loss = loss
        self.R_init, self.t_init = R_init, t_init
        self.ph_PC = np.hstack([p_PC, np.ones((len(p_PC), 1))])
        self.n_PC = n_PC if options.normal_weight > 0 else None
        self.oh_P = (np.hstack([obstacles_P, np.ones((len(obstacles_P), 1))])
                     if options.obstacle_radius > 0 and len(obstacles_P) else None)
        self.options = options
        self.far_squared = (_FAR_SPACINGS * index.spacing) ** 2

    def evaluate(self, G: np.ndarray) -> _State:
        """The residuals at X_OP = G, with one KD-tree query for all contacts
        (and one for all obstacles)."""
        index, options = self.index, self.options
        pw = self.ph_PC @ G
        p = pw[:, :3]
        rows = index.nearest_rows(p)
        s, mw = rows[:, :3], rows[:, 3:]
        d = p - s
        # Row-wise dot products as (a * b).sum(1): several times cheaper than
        # einsum on a handful of rows.
        r = (d * mw[:, :3]).sum(1)
        squared = (d * d).sum(1)
        normals = mw[:, :3]
        # Far from the surface (beyond a few sample spacings along the
        # tangent plane) the sample's plane misleads: use the direction to the
        # sample instead, a point-to-point residual.
        far = squared - r * r > self.far_squared
        if far.any():
            length = np.sqrt(squared[far])
            mw = mw.copy()
            mw[far, :3] = d[far] / length[:, None]
            mw[far, 3:] = mw[far, :2]
            r[far] = length
        state = _State(G, pw, mw, r, squared)
        if options.prior_weight > 0:
            # The contacts' motion since the start, [L w, v] (w the rotation
            # vector of R R_init^T, v = t - R R_init^T t_init).
            R, t = _pose_of(G)
            dR = R @ self.R_init.T
            aa = RotationMatrix(dR).ToAngleAxis()
            state.prior = np.concatenate([(index.radius * aa.angle()) * aa.axis(),
                                          t - dR @ self.t_init])
            state.extra_cost += 0.5 * options.prior_weight * float(state.prior @ state.prior)
        if self.n_PC is not None:
            state.n = self.n_PC @ G[:3, :3]
            state.normals = normals
            state.e = (options.normal_weight * cross(normals, state.n)).reshape(-1)
            state.extra_cost += 0.5 * float(state.e @ state.e)
        if self.oh_P is not None:
            c = (self.oh_P @ G)[:, :3]
            rows = index.nearest_rows(c)
            sc, mc = rows[:, :3], rows[:, 3:6]
            depth = options.obstacle_radius - ((c - sc) * mc).sum(1)
            active = depth > 0
            state.obstacle = (c[active], mc[active], options.obstacle_weight * depth[active])
            state.extra_cost += 0.5 * float(np.sum(state.obstacle[2] ** 2))
        return state

    def cost(self, state: _State, scale: float) -> float:
        return _robust_cost(state.r, scale, self.loss) + state.extra_cost

    def linearise(self, state: _State, scale: float):
        """(H, g, cost) of the IRLS Gauss-Newton model of the data terms in
        the scaled twist (L w, v): H = Js^T W Js, g = Js^T W residuals (the
        prior, H = prior_weight I, is added by the caller)."""
        options, L = self.options, self.index.radius
        weights, cost = _robust(state.r, scale, self.loss)
        # [J | r] with J = [p x m, m] (rotation columns scaled by 1 / L): one
        # product gives both H = J^T W J and g = J^T W r.
        A = np.empty((len(state.r), 7))
        _cross_wrapped(state.pw, state.mw, A[:, :3])
        A[:, :3] *= 1.0 / L
        A[:, 3:6] = state.mw[:, :3]
        A[:, 6] = state.r
        AtWA = (A.T * weights) @ A
        H, g = AtWA[:6, :6], AtWA[:6, 6]
        if state.e is not None:
            Jn = options.normal_weight * normal_rows(state.normals, state.n)
            Jn[:, :3] /= L
            H += Jn.T @ Jn
            g += Jn.T @ state.e
        if state.obstacle is not None and len(state.obstacle[2]):
            c, mc, depth = state.obstacle
            # depth = radius - m . (c - s) falls as c moves along m.
            Jo = -options.obstacle_weight * contact_rows(c, mc)
            Jo[:, :3] /= L
            H += Jo.T @ Jo
            g += Jo.T @ depth
        return H, g, cost + state.extra_cost

    def distances(self, states: list) -> np.ndarray:
        """(len(states), M) contact distances (those of
        :func:`~fusion_systems.pose_fitting.model_index.plane_distances`), in
        one vectorised pass over the residuals already computed: the
        tangential offset is sqrt(|p - s|^2 - r^2), zero for far contacts."""
        r = np.array([state.r for state in states])
        squared = np.array([state.squared for state in states])
        tangential = np.sqrt(np.maximum(squared - r * r, 0.0))
        return np.hypot(r, np.maximum(tangential - _FAR_SPACINGS * self.index.spacing, 0.0))


def _iterate(problem: _Problem, state: _State, options: RectifierOptions):
    """Levenberg-Marquardt from ``state``: (visited states, iterations,
    settled, status, eigenvalues, eigenvectors at the last state)."""
    L, prior = problem.index.radius, options.prior_weight
    threshold = options.unobservable_threshold

    def prepare(state, scale):
        H, g, cost = problem.linearise(state, scale)
        if state.prior is not None:
            g = g + prior * state.prior
        # The prior's H is prior * I: same eigenvectors, eigenvalues + prior.
        eigenvalues, vectors = eigh(H)
        # Minus the Gauss-Newton step's coefficients in the eigenbasis, zero
        # along the free directions; damping divides them by (1 + damping).
        newton = (vectors.T @ g) / (eigenvalues + (prior + 1e-300))
        newton[eigenvalues <= threshold * max(eigenvalues[-1], 0.0)] = 0.0
        # The eigenbasis is orthonormal: |step| = |newton| / (1 + damping).
        return cost, eigenvalues, vectors, newton, math.sqrt(newton @ newton)

    # Graduated robustness: the loss starts as wide as the largest residual
    # (nearly least squares, so every far contact pulls) and shrinks at each
    # accepted step down to max(robust_scale, 1.5 median |r|), where an
    # outlier no longer pulls.
    scale = max(_robust_scale(state.abs_r, options), max(state.abs_r))
    cost, eigenvalues, vectors, newton, newton_norm = prepare(state, scale)
    # Marquardt's damping in the eigenbasis (lambda_i (1 + damping)): weakly
    # observable directions are not starved as a damping relative to the
    # largest eigenvalue would starve them.
    damping = options.initial_lambda
    visited, iterations = [state], 0
    while iterations < options.max_iterations:
        if newton_norm / (1.0 + damping) < options.step_tolerance:
            target = _robust_scale(state.abs_r, options)
            if scale <= target:
                return visited, iterations, True, "step below step_tolerance", eigenvalues, vectors
            scale = max(target, _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton, newton_norm = prepare(state, scale)
            continue
        step = (vectors @ (newton * (-1.0 / (1.0 + damping)))).tolist()
        w, v = [x / L for x in step[:3]], step[3:]
        angle = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        if angle > _MAX_ROTATION_STEP:
            shrink = _MAX_ROTATION_STEP / angle
            w, v = [x * shrink for x in w], [x * shrink for x in v]
        candidate = problem.evaluate(_stepped(state.G, w, v))
        iterations += 1
        if problem.cost(candidate, scale) < cost:
            state = candidate
            scale = max(_robust_scale(state.abs_r, options), _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton, newton_norm = prepare(state, scale)
            damping = max(damping / 3.0, 1e-9)
            # Contacts alone (no normal or active penetration term) fitted
            # closer than the sensor can tell: done, whatever the loss's scale
            # (every weight is about 1 at such residuals).
            if state.contacts_only and max(state.abs_r) < options.residual_tolerance:
                visited.append(state)
                return (visited, iterations, True, "residuals below residual_tolerance",
                        eigenvalues, vectors)
        else:
            # Halve the step at least: a Marquardt factor (1 + damping) with
            # a tiny damping would barely shorten it.
            damping = max(4.0 * damping, 1.0)
        visited.append(state)
        if damping > _MAX_DAMPING:
            return (visited, iterations, True, "no step lowers the cost (a local minimum)",
                    eigenvalues, vectors)
    return (visited, iterations, False, f"reached max_iterations ({options.max_iterations})",
            eigenvalues, vectors)


def fit_fast(index: ModelIndex, p_PC: np.ndarray, X_PO_init: RigidTransform, *,
             n_PC: np.ndarray | None, obstacles_P: np.ndarray,
             options: RectifierOptions, time_lookup_s: float) -> PoseFit:
    """Runs the method on validated inputs (see :func:`rectify_pose`).

    When the robust fit settles with contacts farther than ``robust_scale``
    from the surface, it may be a local minimum in which the robust loss gave
    up on a contact that is not an outlier: a least-squares fit is then run
    from there; if contacts are still off, the fit starts again with the
    contacts' centroid moved onto the model's (the usual ICP start). The
    result with the most contacts within ``robust_scale`` (then the smallest
    largest distance) is kept. Only failing fits pay for these retries.
    """
    start = time.perf_counter()
    # X_OP = X_PO_init^-1: R_OP = R_PO^T, t_OP = -R_PO^T p_PO.
    R_PO = X_PO_init.rotation().matrix()
    R_init, t_init = R_PO.T, -(X_PO_init.translation() @ R_PO)
    M = len(p_PC)

    def score(distances):
        d = distances.tolist()
        return (sum(x <= options.robust_scale for x in d), -max(d))

    def attempt(G, loss, note):
        problem = _Problem(index, p_PC, n_PC, obstacles_P, options, R_init, t_init, loss)
        visited, iterations, settled, status, eigenvalues, vectors = _iterate(
            problem, problem.evaluate(G), options)
        history = problem.distances(visited)
        return {"visited": visited, "history": history, "score": score(history[-1]),
                "iterations": iterations, "settled": settled, "status": status + note,
                "eigen": (eigenvalues, vectors)}

    G_init = _wrapped_pose(R_init, t_init)
    best = attempt(G_init, options.robust_loss, "")
    total_iterations = best["iterations"]
    if options.robust_loss != "none" and best["score"][0] < M:
        retry = attempt(best["visited"][-1].G, "none", " (after a least-squares retry)")
        total_iterations += retry["iterations"]
        if retry["score"] > best["score"]:
            best = retry
    if best["score"][0] < M:
        centroid = np.mean(p_PC @ R_init.T + t_init, axis=0)
        retry = attempt(_wrapped_pose(R_init, t_init + index.centre - centroid),
                        options.robust_loss, " (after restarting from the model's centroid)")
        total_iterations += retry["iterations"]
        if retry["score"] > best["score"]:
            best = retry

    visited, history, settled, status = (best["visited"], best["history"],
                                         best["settled"], best["status"])
    eigenvalues, vectors = best["eigen"]
    iterations = best["iterations"]  # those of the attempt kept, as history
    if total_iterations > iterations:
        status += f"; {total_iterations} iterations over all attempts"
    distances = history[-1]
    converged = settled and -best["score"][1] <= options.tolerance
    if settled and not converged:
        far = np.flatnonzero(distances > options.tolerance)
        status += (f"; contacts {far.tolist()} end farther than tolerance "
                   f"({options.tolerance * 1e3:.3g} mm): outliers or a wrong minimum")
    # X_PO = X_OP^-1: R_PO = R_OP^T = G's 3x3 block, p_PO = -R_PO t_OP. A
    # product of a few rotation matrices: orthonormal to rounding.
    G = visited[-1].G
    R_PO = G[:3, :3].copy()
    X_PO = RigidTransform(RotationMatrix(R_PO), -(R_PO @ G[3, :3]))
    return PoseFit(X_PO=X_PO, converged=bool(converged), status=status,
                   iterations=iterations, distances=distances, history=history,
                   unobservable=free_from_eigen(eigenvalues, vectors, index.radius,
                                                threshold=options.unobservable_threshold),
                   time_regions_s=time_lookup_s,
                   time_iterations_s=time.perf_counter() - start)
