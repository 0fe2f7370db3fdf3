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
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from fusion_systems.pose_fitting.model_index import ModelIndex, plane_distances
from fusion_systems.pose_fitting.observability import (
    contact_rows, cross, eigh, free_from_eigen, normal_rows)
from fusion_systems.pose_fitting.result import PoseFit, RectifierOptions

_MAX_ROTATION_STEP = 0.5  # rad: beyond this the linearisation means little
_MAX_DAMPING = 1e8  # the step has vanished
_FAR_SPACINGS = 3.0  # tangential offset (in sample spacings) beyond which a contact is far
_SCALE_SHRINK = 0.25  # per accepted step, of the robust loss's scale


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


class _Problem:
    """Residuals and their Jacobian at candidates X_OP = (R, t)."""

    def __init__(self, index: ModelIndex, p_PC, n_PC, obstacles_P,
                 options: RectifierOptions, R_init: np.ndarray, t_init: np.ndarray,
                 loss: str):
        self.index = index
        self.loss = loss
        self.R_init, self.t_init = R_init, t_init
        self.p_PC = p_PC
        self.n_PC = n_PC if options.normal_weight > 0 else None
        self.obstacles_P = (obstacles_P if options.obstacle_radius > 0
                            and len(obstacles_P) else None)
        self.options = options

    def evaluate(self, R: np.ndarray, t: np.ndarray) -> dict:
        """The residuals at X_OP = (R, t), with one KD-tree query for all
        contacts (and one for all obstacles)."""
        index, options = self.index, self.options
        p = self.p_PC @ R.T + t
        _, s, normals = index.nearest(p)
        d = p - s
        # Row-wise dot products as (a * b).sum(1): several times cheaper than
        # einsum on a handful of rows.
        r = (d * normals).sum(1)
        squared = (d * d).sum(1)
        # Far from the surface (beyond a few sample spacings along the
        # tangent plane) the sample's plane misleads: use the direction to the
        # sample instead, a point-to-point residual.
        far = squared - r * r > (_FAR_SPACINGS * index.spacing) ** 2
        m = normals
        if far.any():
            length = np.sqrt(squared[far])
            m = normals.copy()
            m[far] = d[far] / length[:, None]
            r = r.copy()
            r[far] = length
        state = {"R": R, "t": t, "p": p, "s": s, "m": m, "r": r, "extra_cost": 0.0}
        if options.prior_weight > 0:
            # The contacts' motion since the start, [L w, v] (w the rotation
            # vector of R R_init^T, v = t - R R_init^T t_init).
            dR = R @ self.R_init.T
            aa = RotationMatrix(dR).ToAngleAxis()
            state["prior"] = np.concatenate([(index.radius * aa.angle()) * aa.axis(),
                                             t - dR @ self.t_init])
            state["extra_cost"] += 0.5 * options.prior_weight * float(
                state["prior"] @ state["prior"])
        if self.n_PC is not None:
            state["n"] = self.n_PC @ R.T
            state["normals"] = normals
            e = options.normal_weight * cross(normals, state["n"])
            state["e"] = e.reshape(-1)
            state["extra_cost"] += 0.5 * float(state["e"] @ state["e"])
        if self.obstacles_P is not None:
            c = self.obstacles_P @ R.T + t
            _, sc, mc = index.nearest(c)
            depth = options.obstacle_radius - ((c - sc) * mc).sum(1)
            active = depth > 0
            state["obstacle"] = (c[active], mc[active],
                                 options.obstacle_weight * depth[active])
            state["extra_cost"] += 0.5 * float(np.sum(state["obstacle"][2] ** 2))
        return state

    def cost(self, state: dict, scale: float) -> float:
        return _robust_cost(state["r"], scale, self.loss) + state["extra_cost"]

    def linearise(self, state: dict, scale: float):
        """(H, g, cost) of the IRLS Gauss-Newton model of the data terms in
        the scaled twist (L w, v): H = Js^T W Js, g = Js^T W residuals (the
        prior, H = prior_weight I, is added by the caller)."""
        options, L = self.options, self.index.radius
        weights, cost = _robust(state["r"], scale, self.loss)
        # [J | r] with J's rotation columns scaled by 1 / L: one product
        # gives both H = J^T W J and g = J^T W r.
        p, m = state["p"], state["m"]
        A = np.concatenate([cross(p, m) * (1.0 / L), m, state["r"][:, None]], axis=1)
        AtWA = A.T @ (A * weights[:, None])
        H, g = AtWA[:6, :6], AtWA[:6, 6]
        if "e" in state:
            Jn = options.normal_weight * normal_rows(state["normals"], state["n"])
            Jn[:, :3] /= L
            H += Jn.T @ Jn
            g += Jn.T @ state["e"]
        if "obstacle" in state and len(state["obstacle"][2]):
            c, mc, depth = state["obstacle"]
            # depth = radius - m . (c - s) falls as c moves along m.
            Jo = -options.obstacle_weight * contact_rows(c, mc)
            Jo[:, :3] /= L
            H += Jo.T @ Jo
            g += Jo.T @ depth
        return H, g, cost + state["extra_cost"]

    def distances(self, states: list) -> np.ndarray:
        """(len(states), M) contact distances, in one vectorised pass."""
        stacked = [np.vstack([state[key] for state in states]) for key in "psm"]
        return plane_distances(*stacked, self.index.spacing).reshape(len(states), -1)


def _robust_scale(r: np.ndarray, options: RectifierOptions) -> float:
    # The median of a handful of residuals, without np.median's overhead.
    a = np.sort(np.abs(r))
    return max(options.robust_scale, 1.5 * float(a[len(a) // 2]))


def _exp(w: np.ndarray) -> np.ndarray:
    angle = math.sqrt(w @ w)
    if angle < 1e-15:
        return np.eye(3)
    return RotationMatrix(AngleAxis(angle, w / angle)).matrix()


def _iterate(problem: _Problem, state: dict, options: RectifierOptions):
    """Levenberg-Marquardt from ``state``: (visited states, iterations,
    settled, status, eigenvalues, eigenvectors at the last state)."""
    L, prior = problem.index.radius, options.prior_weight

    def prepare(state, scale):
        H, g, cost = problem.linearise(state, scale)
        if "prior" in state:
            g = g + prior * state["prior"]
        # The prior's H is prior * I: same eigenvectors, eigenvalues + prior.
        eigenvalues, vectors = eigh(H)
        free = eigenvalues <= options.unobservable_threshold * max(eigenvalues[-1], 0.0)
        # Minus the Gauss-Newton step's coefficients in the eigenbasis, zero
        # along the free directions; damping divides them by (1 + damping).
        newton = (vectors.T @ g) / (eigenvalues + (prior + 1e-300))
        newton[free] = 0.0
        return cost, eigenvalues, vectors, newton

    # Graduated robustness: the loss starts as wide as the largest residual
    # (nearly least squares, so every far contact pulls) and shrinks at each
    # accepted step down to max(robust_scale, 1.5 median |r|), where an
    # outlier no longer pulls.
    scale = max(_robust_scale(state["r"], options), float(abs(state["r"]).max()))
    cost, eigenvalues, vectors, newton = prepare(state, scale)
    # Marquardt's damping in the eigenbasis (lambda_i (1 + damping)): weakly
    # observable directions are not starved as a damping relative to the
    # largest eigenvalue would starve them.
    damping = options.initial_lambda
    visited, iterations = [state], 0
    while iterations < options.max_iterations:
        step = vectors @ (newton * (-1.0 / (1.0 + damping)))
        if math.sqrt(step @ step) < options.step_tolerance:
            target = _robust_scale(state["r"], options)
            if scale <= target:
                return visited, iterations, True, "step below step_tolerance", eigenvalues, vectors
            scale = max(target, _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton = prepare(state, scale)
            continue
        w, v = step[:3] / L, step[3:]
        angle = math.sqrt(w @ w)
        if angle > _MAX_ROTATION_STEP:
            w, v = w * (_MAX_ROTATION_STEP / angle), v * (_MAX_ROTATION_STEP / angle)
        dR = _exp(w)
        candidate = problem.evaluate(dR @ state["R"], dR @ state["t"] + v)
        iterations += 1
        if problem.cost(candidate, scale) < cost:
            state = candidate
            target = _robust_scale(state["r"], options)
            scale = max(target, _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton = prepare(state, scale)
            damping = max(damping / 3.0, 1e-9)
            # Contacts alone (no normal or active penetration term) fitted
            # closer than the sensor can tell: done, whatever the loss's scale
            # (every weight is about 1 at such residuals).
            contacts_only = "e" not in state and not len(state.get("obstacle", ((), (), ()))[2])
            if contacts_only and float(abs(state["r"]).max()) < options.residual_tolerance:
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
    X_OP = X_PO_init.inverse()
    R_init, t_init = X_OP.rotation().matrix(), X_OP.translation()
    M = len(p_PC)

    def score(distances):
        return (int(np.sum(distances <= options.robust_scale)), -float(np.max(distances)))

    def attempt(R, t, loss, note):
        problem = _Problem(index, p_PC, n_PC, obstacles_P, options, R_init, t_init, loss)
        visited, iterations, settled, status, eigenvalues, vectors = _iterate(
            problem, problem.evaluate(R, t), options)
        return {"visited": visited, "history": problem.distances(visited),
                "iterations": iterations, "settled": settled, "status": status + note,
                "eigen": (eigenvalues, vectors)}

    best = attempt(R_init, t_init, options.robust_loss, "")
    total_iterations = best["iterations"]
    if options.robust_loss != "none" and score(best["history"][-1])[0] < M:
        last = best["visited"][-1]
        retry = attempt(last["R"], last["t"], "none", " (after a least-squares retry)")
        total_iterations += retry["iterations"]
        if score(retry["history"][-1]) > score(best["history"][-1]):
            best = retry
    if score(best["history"][-1])[0] < M:
        centroid = np.mean(p_PC @ R_init.T + t_init, axis=0)
        retry = attempt(R_init, t_init + index.centre - centroid, options.robust_loss,
                        " (after restarting from the model's centroid)")
        total_iterations += retry["iterations"]
        if score(retry["history"][-1]) > score(best["history"][-1]):
            best = retry

    visited, history, settled, status = (best["visited"], best["history"],
                                         best["settled"], best["status"])
    eigenvalues, vectors = best["eigen"]
    iterations = best["iterations"]  # those of the attempt kept, as history
    if total_iterations > iterations:
        status += f"; {total_iterations} iterations over all attempts"
    distances = history[-1]
    converged = settled and float(np.max(distances)) <= options.tolerance
    if settled and not converged:
        far = np.flatnonzero(distances > options.tolerance)
        status += (f"; contacts {far.tolist()} end farther than tolerance "
                   f"({options.tolerance * 1e3:.3g} mm): outliers or a wrong minimum")
    state = visited[-1]
    # A product of a few rotation matrices: orthonormal to rounding.
    X_PO = RigidTransform(RotationMatrix(state["R"]), state["t"]).inverse()
    return PoseFit(X_PO=X_PO, converged=bool(converged), status=status,
                   iterations=iterations, distances=distances, history=history,
                   unobservable=free_from_eigen(eigenvalues, vectors, index.radius,
                                                options.unobservable_threshold),
                   time_regions_s=time_lookup_s,
                   time_iterations_s=time.perf_counter() - start)
