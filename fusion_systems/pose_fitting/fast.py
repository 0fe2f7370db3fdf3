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
  measured contact normal in O and m the surface normal where the contact
  meets the surface (the match's normal carried to first order along the
  surface's curvature, ``model_index.normal_maps``), zero when they are
  parallel (or antiparallel); its Jacobian includes the turn of m as the
  contact slides (so a can's rotation about its axis stays free);
- a one-sided penetration term for spheres (fingertips not in contact) that
  the object must not swallow (the paper's second future work);
- the vision prior (``prior.py``): with ``prior_covariance`` the cost is the
  robust contact cost, each contact in units of its standard deviation (the
  sensor's ``contact_sigma`` and the model's own error at its sample), plus
  the Mahalanobis distance to the initial pose, a MAP estimate; its
  Gauss-Newton Hessian at the fit, scaled by the residuals' chi-square when
  they exceed their variances, gives ``PoseFit.covariance``, and the fit
  stops once its step is a fraction of a posterior standard deviation. Without it an optional isotropic
  prior (``prior_weight``), and the step is taken only in the observable
  subspace: along directions the residuals leave free (eigenvalues of the
  scaled J^T W J below ``unobservable_threshold``) the initial estimate is
  kept;
- failing fits (contacts left off the surface) are retried by least squares
  and from the model's centroid, and with a prior from the vision pose
  turned by the model's near-symmetries and from draws of the prior (see
  :func:`fit_fast`); the best is kept.

A grasp has a handful of contacts, so numpy's cost per call (about a
microsecond), not arithmetic, sets the time of an iteration. The loop keeps
the pose as one 4 x 4 matrix (see ``_pose_matrix``), gets every contact's
Jacobian row and residual from one batched product with per-sample maps
cached with the model (``model_index.plane_maps``), and does the per-contact
and per-eigenvalue scalars (robust weights and cost, the step) on Python
floats.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from scipy.stats import chi2

from fusion_systems.pose_fitting.model_index import ModelIndex
from fusion_systems.pose_fitting.observability import (
    contact_rows, cross, eigh, free_from_eigen, normal_rows, pose_covariance)
from fusion_systems.pose_fitting.prior import (PosePrior, error_transform, pose_error,
                                              without_direction)
from fusion_systems.pose_fitting.result import PoseFit, RectifierOptions
from fusion_systems.pose_fitting.symmetry import (model_revolution_twist,
                                                 model_symmetries)

_MAX_ROTATION_STEP = 0.5  # rad: beyond this the linearisation means little
_MAX_DAMPING = 1e8  # the step has vanished
_FAR_SPACINGS = 3.0  # tangential offset (in sample spacings) beyond which a contact is far
_SCALE_SHRINK = 0.25  # per accepted step, of the robust loss's scale
# With a prior the Hessian is positive definite: only rounding-level
# eigenvalues (relative to the largest) are left out of the step.
_PRIOR_FLOOR = 1e-12


# --- the pose ------------------------------------------------------------------
#
# X_OP = (R, t) is carried as G = X_OP^T, its homogeneous matrix transposed,
# [[R^T, 0], [t^T, 1]]: then [p_P, 1] G = [p_O, 1] for all contacts in one
# product, and a step exp([w, v]) X_OP is G [[dR^T, 0], [v^T, 1]].

def _pose_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """G of X_OP = (R, t)."""
    G = np.eye(4)
    G[:3, :3] = R.T
    G[3, :3] = t
    return G


def _homogeneous(points: np.ndarray) -> np.ndarray:
    """[points, 1]."""
    out = np.ones((len(points), 4))
    out[:, :3] = points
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
    # dR = c I + s [k]x + C k k^T; the rows of dR^T are the columns of dR.
    vx, vy, vz = v
    return np.dot(G, np.array([
        c + C * x * x, C * x * y + s * z, C * x * z - s * y, 0.0,
        C * x * y - s * z, c + C * y * y, C * y * z + s * x, 0.0,
        C * x * z + s * y, C * y * z - s * x, c + C * z * z, 0.0,
        vx, vy, vz, 1.0]).reshape(4, 4))


# --- the robust loss -------------------------------------------------------
#
# On the residuals' magnitudes as Python floats: per contact they are a
# handful of scalars, where a numpy call (~1 us) costs more than the arithmetic.

def _robust_cost(abs_r: list, scale: float, loss: str, factor: list | None = None) -> float:
    """The cost of residuals of magnitudes ``abs_r`` under ``loss`` with
    ``scale``, each weighed by ``factor`` when given."""
    if loss == "cauchy":
        terms = [0.5 * scale**2 * math.log1p((a / scale) ** 2) for a in abs_r]
    elif loss == "huber":
        terms = [0.5 * a * a if a <= scale else scale * (a - 0.5 * scale) for a in abs_r]
    else:
        terms = [0.5 * a * a for a in abs_r]
    if factor is not None:
        return sum([f * t for f, t in zip(factor, terms)])
    return sum(terms)


def _robust_weights(abs_r: list, scale: float, loss: str) -> np.ndarray:
    """The IRLS weights rho'(r) / r of :func:`_robust_cost`'s rho."""
    if loss == "cauchy":
        return np.array([1.0 / (1.0 + (a / scale) ** 2) for a in abs_r])
    if loss == "huber":
        return np.array([min(1.0, scale / max(a, 1e-300)) for a in abs_r])
    return np.ones(len(abs_r))


def _robust_scale(abs_r: list, options: RectifierOptions) -> float:
    """max(robust_scale, 1.5 median |r|)."""
    a = sorted(abs_r)
    return max(options.robust_scale, 1.5 * a[len(a) // 2])


# --- residuals and their Jacobian ----------------------------------------------

class _State:
    """The residuals at one candidate pose (see :meth:`_Problem.evaluate`).

    Attributes: G (the pose), A (M, 7) = [p x m / L, m, r] per contact (its
    Jacobian row in the scaled twist (L w, v) and its residual
    r = m . (p - s) along the direction m), squared (|p - s|^2), abs_r (|r|
    as floats), extra_cost (the normal, obstacle and prior terms); with the
    pose prior, factor (each contact's weight contact_sigma^2 / its variance,
    the model's error included, see :meth:`_Problem.evaluate`) and
    normal_factor (the square roots of the same for the normal term); those
    terms' data when they are on (for the normal term: the contacts p and
    normals n in O, the surface normals at the contacts and the shape
    operators S there).
    """

    __slots__ = ("G", "A", "squared", "abs_r", "extra_cost", "factor", "normal_factor",
                 "prior", "xi", "p", "n", "normals", "S", "e", "obstacle")

    def __init__(self, G, A, squared, abs_r):
        self.G, self.A, self.squared, self.abs_r = G, A, squared, abs_r
        self.extra_cost = 0.0
        self.factor = self.normal_factor = None
        self.prior = self.xi = self.p = self.n = self.normals = self.S = self.e = None
        self.obstacle = None

    @property
    def contacts_only(self) -> bool:
        """No normal term and no active penetration term."""
        return self.e is None and (self.obstacle is None or not len(self.obstacle[2]))


class _Problem:
    """Residuals and their Jacobian at candidates X_OP (as G)."""

    def __init__(self, index: ModelIndex, ph_PC, n_PC, oh_P,
                 options: RectifierOptions, R_init: np.ndarray, t_init: np.ndarray,
                 loss: str, prior: PosePrior | None = None):
        self.index = index
        self.pose_prior = prior
        self.loss = loss
        self.R_init, self.t_init = R_init, t_init
        self.ph_PC = ph_PC  # [p_PC, 1]
        self.n_PC = n_PC if options.normal_weight > 0 else None
        self.oh_P = oh_P if options.obstacle_radius > 0 and len(oh_P) else None
        self.options = options
        self.far_squared = (_FAR_SPACINGS * index.spacing) ** 2

    def evaluate(self, G: np.ndarray) -> _State:
        """The residuals at X_OP = G, with one KD-tree query for all contacts
        (and one for all obstacles)."""
        index, options = self.index, self.options
        ph = np.dot(self.ph_PC, G)  # [p, 1] in O
        p = ph[:, :3]
        rows = index.nearest_rows(p)
        # Each sample's plane map takes [p, 1] to [p x m / L, m, r]: the
        # whole Jacobian and the residuals in one batched product.
        A = np.matmul(rows[:, 6:34].reshape(-1, 7, 4), ph[:, :, None])[:, :, 0]
        d = p - rows[:, :3]
        squared = np.add.reduce(d * d, 1)
        r_list = A[:, 6].tolist()
        # Far from the surface (beyond a few sample spacings along the
        # tangent plane) the sample's plane misleads: use the direction to the
        # sample instead, a point-to-point residual.
        far_squared = self.far_squared
        far = [i for i, (x, q) in enumerate(zip(r_list, squared.tolist()))
               if q - x * x > far_squared]
        if far:
            length = np.sqrt(squared[far])
            m = d[far] / length[:, None]
            A[far, :3] = cross(p[far], m) * (1.0 / index.radius)
            A[far, 3:6] = m
            A[far, 6] = length
            r_list = A[:, 6].tolist()
        state = _State(G, A, squared, [abs(x) for x in r_list])
        if self.pose_prior is not None:
            state.xi = self.pose_prior.error(G)
            state.extra_cost += self.pose_prior.cost(state.xi[0])
            # The MAP weighs each contact by its variance: the sensor's plus
            # the model's own error at its sample (model_sigma and the
            # sample's local variance), so a contact near a crease, where
            # the model does not know which face it meets, pulls less.
            sigma2 = options.contact_sigma**2
            state.factor = (sigma2 / (sigma2 + options.model_sigma**2 + rows[:, 46])).tolist()
        elif options.prior_weight > 0:
            # The contacts' motion since the start, [L w, v] (w the rotation
            # vector of R R_init^T, v = t - R R_init^T t_init).
            R, t = G[:3, :3].T, G[3, :3]
            dR = R @ self.R_init.T
            aa = RotationMatrix(dR).ToAngleAxis()
            state.prior = np.concatenate([(index.radius * aa.angle()) * aa.axis(),
                                          t - dR @ self.t_init])
            state.extra_cost += 0.5 * options.prior_weight * float(state.prior @ state.prior)
        if self.n_PC is not None and (self.pose_prior is not None
                                      or options.model_normal_sigma):
            # The normal term weighs by its variance: the sensor's, the
            # model's own normal error and, with a prior, the sample's local
            # variance (without one, the model's error alone still weighs it
            # down against the contacts' distances).
            normal_sigma2 = options.contact_sigma**2 / options.normal_weight**2
            local = rows[:, 47] if self.pose_prior is not None else 0.0
            state.normal_factor = np.broadcast_to(np.sqrt(normal_sigma2 / (
                normal_sigma2 + options.model_normal_sigma**2 + local)), (len(p),))
        if self.n_PC is not None:
            # Each sample's normal map takes [p, 1] to the surface normal at
            # p, m + S (p - s); a far contact keeps its sample's normal (the
            # first-order carry means nothing that far along the surface).
            maps = rows[:, 34:46].reshape(-1, 3, 4)
            if far:
                maps = maps.copy()
                maps[far, :, :3] = 0.0
                maps[far, :, 3] = rows[far, 3:6]
            state.p, state.S = p, maps[:, :, :3]
            state.n = self.n_PC @ G[:3, :3]
            state.normals = np.matmul(maps, ph[:, :, None])[:, :, 0]
            e = options.normal_weight * cross(state.normals, state.n)
            if state.normal_factor is not None:
                e *= state.normal_factor[:, None]
            state.e = e.reshape(-1)
            state.extra_cost += 0.5 * float(state.e @ state.e)
        if self.oh_P is not None:
            c = np.dot(self.oh_P, G)[:, :3]
            rows = index.nearest_rows(c)
            sc, mc = rows[:, :3], rows[:, 3:6]
            depth = options.obstacle_radius - ((c - sc) * mc).sum(1)
            active = depth > 0
            state.obstacle = (c[active], mc[active], options.obstacle_weight * depth[active])
            state.extra_cost += 0.5 * float(np.sum(state.obstacle[2] ** 2))
        return state

    def cost(self, state: _State, scale: float) -> float:
        if state.factor is not None:
            return _robust_cost(state.abs_r, scale, self.loss, state.factor) + state.extra_cost
        return _robust_cost(state.abs_r, scale, self.loss) + state.extra_cost

    def linearise(self, state: _State, scale: float):
        """(H, g, cost) of the IRLS Gauss-Newton model of the data terms in
        the scaled twist (L w, v): H = Js^T W Js, g = Js^T W residuals (the
        priors are added by the caller)."""
        options, L = self.options, self.index.radius
        weights = _robust_weights(state.abs_r, scale, self.loss)
        if state.factor is not None:
            weights = weights * state.factor
        # A = [Js | r]: one product gives both H and g.
        AtWA = np.dot(state.A.T * weights, state.A)
        H, g = AtWA[:6, :6], AtWA[:6, 6]
        if state.e is not None:
            Jn = options.normal_weight * normal_rows(state.normals, state.n,
                                                     state.p, state.S)
            Jn[:, :3] /= L
            if state.normal_factor is not None:
                Jn *= np.repeat(state.normal_factor, 3)[:, None]
            H += Jn.T @ Jn
            g += Jn.T @ state.e
        if state.obstacle is not None and len(state.obstacle[2]):
            c, mc, depth = state.obstacle
            # depth = radius - m . (c - s) falls as c moves along m.
            Jo = -options.obstacle_weight * contact_rows(c, mc)
            Jo[:, :3] /= L
            H += Jo.T @ Jo
            g += Jo.T @ depth
        return H, g, self.cost(state, scale)

    def distances(self, states: list) -> np.ndarray:
        """(len(states), M) contact distances (those of
        :func:`~fusion_systems.pose_fitting.model_index.plane_distances`), in
        one vectorised pass over the residuals already computed: the
        tangential offset is sqrt(|p - s|^2 - r^2), zero for far contacts."""
        r = np.array([state.A[:, 6] for state in states])
        squared = np.array([state.squared for state in states])
        tangential = np.sqrt(np.maximum(squared - r * r, 0.0))
        return np.hypot(r, np.maximum(tangential - _FAR_SPACINGS * self.index.spacing, 0.0))


def _prepare(problem: _Problem, state: _State, scale: float, options: RectifierOptions):
    """The Levenberg-Marquardt model at ``state``: (cost, eigenvalues and
    eigenvectors of the step's matrix, the Gauss-Newton step's negative
    newton (list) and its norm, its Mahalanobis length with the pose prior
    (inf without), H of the data terms)."""
    H, g, cost = problem.linearise(state, scale)
    pose_prior = problem.pose_prior
    if pose_prior is not None:
        # The Mahalanobis term makes H positive definite: no free
        # direction is left out of the step.
        H_prior, g_prior = pose_prior.linearised(*state.xi)
        eigenvalues, vectors = eigh(H + H_prior)
        g = g + g_prior
        values, offset = eigenvalues.tolist(), 0.0
        floor = _PRIOR_FLOOR * max(values[-1], 0.0)
    else:
        prior = options.prior_weight
        if state.prior is not None:
            g = g + prior * state.prior
        # The prior's H is prior * I: same eigenvectors, eigenvalues + prior.
        eigenvalues, vectors = eigh(H)
        values, offset = eigenvalues.tolist(), prior + 1e-300
        floor = options.unobservable_threshold * max(values[-1], 0.0)
    # Minus the Gauss-Newton step, (H + prior)^-1 g, with its
    # coefficients along the free directions zeroed; damping divides it
    # by (1 + damping).
    inverse = np.array([0.0 if e <= floor else 1.0 / (e + offset) for e in values])
    newton = np.dot(vectors, np.dot(g, vectors) * inverse).tolist()
    # With the prior: the step's length in posterior standard deviations,
    # sqrt(newton^T H newton) / sigma = sqrt(g . newton) / sigma.
    decrement = (math.inf if pose_prior is None else
                 math.sqrt(max(float(np.dot(g, newton)), 0.0)) / options.contact_sigma)
    return (cost, eigenvalues, vectors, newton, math.sqrt(sum([x * x for x in newton])),
            decrement, H)


def _iterate(problem: _Problem, state: _State, options: RectifierOptions):
    """Levenberg-Marquardt from ``state``: (visited states, iterations,
    settled, status, (eigenvalues, eigenvectors, H of the data terms) at the
    last state; the eigendecomposition is of the step's matrix, with the
    pose prior when there is one)."""
    L, pose_prior = problem.index.radius, problem.pose_prior
    # Graduated robustness: the loss starts as wide as the largest residual
    # (nearly least squares, so every far contact pulls) and shrinks at each
    # accepted step down to max(robust_scale, 1.5 median |r|), where an
    # outlier no longer pulls.
    scale = max(_robust_scale(state.abs_r, options), max(state.abs_r))
    cost, eigenvalues, vectors, newton, newton_norm, decrement, H = _prepare(
        problem, state, scale, options)
    # Marquardt's damping in the eigenbasis (lambda_i (1 + damping)): weakly
    # observable directions are not starved as a damping relative to the
    # largest eigenvalue would starve them.
    damping = options.initial_lambda
    visited, iterations = [state], 0
    while iterations < options.max_iterations:
        small = newton_norm / (1.0 + damping) < options.step_tolerance
        # With the prior: the damped step is below posterior_step_tolerance
        # and the undamped one puts the minimum within one posterior standard
        # deviation (a damped step alone is short wherever the model is poor,
        # far from the minimum too).
        if small or (decrement < 1.0
                     and decrement / (1.0 + damping) < options.posterior_step_tolerance):
            target = _robust_scale(state.abs_r, options)
            if scale <= target:
                return (visited, iterations, True, "step below step_tolerance" if small
                        else "step below posterior_step_tolerance",
                        (eigenvalues, vectors, H))
            scale = max(target, _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton, newton_norm, decrement, H = _prepare(
                problem, state, scale, options)
            continue
        # The step [L w, v] = -newton / (1 + damping), on floats.
        factor = -1.0 / (1.0 + damping)
        w = [x * (factor / L) for x in newton[:3]]
        v = [x * factor for x in newton[3:]]
        angle = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        if angle > _MAX_ROTATION_STEP:
            shrink = _MAX_ROTATION_STEP / angle
            w, v = [x * shrink for x in w], [x * shrink for x in v]
        candidate = problem.evaluate(_stepped(state.G, w, v))
        iterations += 1
        if problem.cost(candidate, scale) < cost:
            state = candidate
            scale = max(_robust_scale(state.abs_r, options), _SCALE_SHRINK * scale)
            cost, eigenvalues, vectors, newton, newton_norm, decrement, H = _prepare(
                problem, state, scale, options)
            damping = max(damping / 3.0, 1e-9)
            # Contacts alone (no normal or active penetration term) fitted
            # closer than the sensor can tell: done, whatever the loss's scale
            # (every weight is about 1 at such residuals).
            if (pose_prior is None and state.contacts_only
                    and max(state.abs_r) < options.residual_tolerance):
                visited.append(state)
                return (visited, iterations, True, "residuals below residual_tolerance",
                        (eigenvalues, vectors, H))
        else:
            # Halve the step at least: a Marquardt factor (1 + damping) with
            # a tiny damping would barely shorten it.
            damping = max(4.0 * damping, 1.0)
        visited.append(state)
        if damping > _MAX_DAMPING:
            return (visited, iterations, True, "no step lowers the cost (a local minimum)",
                    (eigenvalues, vectors, H))
    return (visited, iterations, False, f"reached max_iterations ({options.max_iterations})",
            (eigenvalues, vectors, H))


def fit_fast(index: ModelIndex, p_PC: np.ndarray, X_PO_init: RigidTransform, *,
             n_PC: np.ndarray | None, obstacles_P: np.ndarray,
             options: RectifierOptions, time_lookup_s: float,
             prior_covariance: np.ndarray | None = None,
             X_PO_prior: RigidTransform | None = None) -> PoseFit:
    """Runs the method on validated inputs (see :func:`rectify_pose`).

    When the robust fit settles with contacts farther than ``robust_scale``
    from the surface, it may be a local minimum in which the robust loss gave
    up on a contact that is not an outlier: a least-squares fit is then run
    from there; if contacts are still off, the fit starts again with the
    contacts' centroid moved onto the model's (the usual ICP start). The
    result with the most contacts within ``robust_scale`` (then the smallest
    largest distance) is kept. Only failing fits pay for these retries.

    With ``prior_covariance``, a fit that is still poor (a contact beyond
    ``robust_scale``, or a cost improbable under chi-square, see
    ``hypothesis_chi2_quantile``) is followed by starts from the prior's
    mean (``X_PO_prior``, else ``X_PO_init``: the vision pose) turned by each near-symmetry of the model and up to ``hypotheses - 1``
    drawn from the prior (seeded by ``hypothesis_seed``), and the one with
    the lowest negative log-posterior is kept.
    """
    start = time.perf_counter()
    G_init = X_PO_init.inverse().GetAsMatrix4().T
    R_init, t_init = G_init[:3, :3].T, G_init[3, :3]
    M = len(p_PC)
    ph_PC, oh_P = _homogeneous(p_PC), _homogeneous(obstacles_P)
    X_PO_prior = X_PO_init if X_PO_prior is None else X_PO_prior
    prior = (None if prior_covariance is None else
             PosePrior(prior_covariance, X_PO_prior, options.contact_sigma, index.radius))

    attempts = []

    def attempt(G, loss, note):
        problem = _Problem(index, ph_PC, n_PC, oh_P, options, R_init, t_init, loss, prior)
        visited, iterations, settled, status, eigen = _iterate(
            problem, problem.evaluate(G), options)
        history = problem.distances(visited)
        d = history[-1].tolist()
        attempts.append({"problem": problem, "visited": visited, "history": history,
                         "iterations": iterations,
                         "wrong_side": _wrong_side(problem, visited[-1], n_PC, options),
                         "score": (sum(x <= options.robust_scale for x in d), -max(d)),
                         "settled": settled, "status": status + note, "eigen": eigen,
                         # The negative log-posterior (contacts in units of
                         # contact_sigma), at one loss scale for every start.
                         "posterior": problem.cost(visited[-1], options.robust_scale)
                         / options.contact_sigma**2})
        return attempts[-1]

    best, total_iterations = _retried(attempt, G_init, p_PC, R_init, t_init, index, options)
    hypotheses = 1
    if prior is not None:
        best, hypotheses, extra = _hypotheses(attempt, best, prior, X_PO_prior,
                                              M + (2 * M if n_PC is not None else 0),
                                              options)
        total_iterations += extra
    fit = _result(best, attempts, total_iterations, hypotheses, prior, index, options,
                  time_lookup_s, time.perf_counter() - start)
    if prior is None or not options.revolution_turn_from_prior:
        return fit
    return _revolution_turn_from_prior(fit, best["problem"], prior_covariance,
                                       X_PO_prior, options)


def _revolution_turn_from_prior(fit: PoseFit, problem, prior_covariance,
                                X_PO_prior: RigidTransform,
                                options: RectifierOptions) -> PoseFit:
    """``fit`` with its contacts made blind to the turn about the model's
    axis of revolution (``revolution_turn_from_prior``); its distances and
    convergence at the pose that leaves."""
    u = model_revolution_twist(problem.index)
    if u is None:
        return fit
    shift = pose_error(X_PO_prior, fit.X_PO)
    delta, covariance = without_direction(prior_covariance, shift,
                                          fit.covariance, u)
    X_PO = X_PO_prior @ error_transform(delta)
    distances = problem.distances([problem.evaluate(
        X_PO.inverse().GetAsMatrix4().T)])[0]
    dropped = np.degrees(abs(float((shift - delta)[:3] @ u[:3])))
    return dataclasses.replace(
        fit, X_PO=X_PO, covariance=covariance, distances=distances,
        converged=fit.converged and float(distances.max()) <= options.tolerance,
        status=fit.status + f"; {dropped:.1f} deg of turn about the model's "
        "axis left to the prior")


def _retried(attempt, G_init, p_PC, R_init, t_init, index, options):
    """The fit from the initial pose, retried as :func:`fit_fast` says:
    (the best attempt, iterations over all attempts)."""
    M = len(p_PC)

    def failing(candidate):
        return candidate["score"][0] < M or candidate["wrong_side"]

    def rank(candidate):  # larger is better
        return (-len(candidate["wrong_side"]), candidate["score"])

    best = attempt(G_init, options.robust_loss, "")
    total_iterations = best["iterations"]
    if options.robust_loss != "none" and failing(best):
        retry = attempt(best["visited"][-1].G, "none", " (after a least-squares retry)")
        total_iterations += retry["iterations"]
        if rank(retry) > rank(best):
            best = retry
    if failing(best):
        centroid = np.mean(p_PC @ R_init.T + t_init, axis=0)
        retry = attempt(_pose_matrix(R_init, t_init + index.centre - centroid),
                        options.robust_loss, " (after restarting from the model's centroid)")
        total_iterations += retry["iterations"]
        if rank(retry) > rank(best):
            best = retry
    return best, total_iterations


def _wrong_side(problem: _Problem, state: _State, n_PC, options: RectifierOptions
                ) -> list[int]:
    """The contacts (``contact_side_check``) whose normal into the object
    is within 90 degrees of the model's outward normal at their nearest
    sample at ``state``: tips the object would swallow."""
    if not options.contact_side_check or n_PC is None:
        return []
    G = state.G
    m_O = problem.index.nearest_rows(np.dot(problem.ph_PC, G)[:, :3])[:, 3:6]
    return np.flatnonzero(np.sum(m_O * (n_PC @ G[:3, :3]), axis=1) > 0.0).tolist()


@functools.lru_cache(maxsize=64)
def _chi2_bound(quantile: float, dof: int) -> float:
    """Half the chi-square quantile (scipy's ppf costs ~0.1 ms: cached)."""
    return 0.5 * float(chi2.ppf(quantile, dof))


def _hypotheses(attempt, best, prior: PosePrior, X_PO_prior: RigidTransform,
                dof: int, options: RectifierOptions):
    """Starts while the fit is poor, the prior's mean turned by each of the
    model's near-symmetries (``symmetry.py``) first, then up to
    ``hypotheses - 1`` draws from the prior: (the best attempt by posterior,
    starts tried, their iterations)."""
    M = len(best["history"][-1])
    index = best["problem"].index

    def poor(candidate):
        return (candidate["score"][0] < M or bool(candidate["wrong_side"])
                or candidate["posterior"] > _chi2_bound(options.hypothesis_chi2_quantile, dof))

    def rank(candidate):  # smaller is better
        # Fewer tips inside the object first: requiring every contact on the
        # surface as well would overrule the posterior wherever one contact
        # ends a little beyond robust_scale (17 of 64 recorded grasp fits
        # changed, their median error up from 2.7 to 3.0 mm, against 4).
        return (len(candidate["wrong_side"]), candidate["posterior"])

    rng = np.random.default_rng(options.hypothesis_seed)
    tried, iterations = 1, 0
    symmetries = []
    while poor(best) and tried < options.hypotheses + len(symmetries):
        if tried == 1:
            symmetries = model_symmetries(index)
        if tried <= len(symmetries):
            X_PO_start = X_PO_prior.multiply(symmetries[tried - 1])
            note = f" (from hypothesis {tried + 1}, the vision pose turned by a symmetry)"
        else:
            X_PO_start = X_PO_prior.multiply(error_transform(prior.draw(rng)))
            note = f" (from hypothesis {tried + 1} drawn from the prior)"
        candidate = attempt(X_PO_start.inverse().GetAsMatrix4().T, options.robust_loss, note)
        tried += 1
        iterations += candidate["iterations"]
        if rank(candidate) < rank(best):
            best = candidate
    return best, tried, iterations


def _chi_square(problem: _Problem, state: _State, options: RectifierOptions):
    """(chi-square, dof) of the residuals at ``state`` (with the pose prior):
    each contact over its variance (the sensor's plus the model's, see
    :meth:`_Problem.evaluate`), IRLS-weighted at the robust loss's smallest
    scale (an outlier the loss gave up on does not count), the normal and
    penetration terms, and the prior's Mahalanobis term. At the MAP they
    have as many degrees of freedom as the data terms (the prior's 6 are
    used up by the fit)."""
    weights = _robust_weights(state.abs_r, _robust_scale(state.abs_r, options), problem.loss)
    r = state.A[:, 6]
    chi_square = float(np.dot(weights * state.factor, r * r)) + 2.0 * state.extra_cost
    dof = len(r)
    if state.e is not None:
        dof += 2 * len(r)  # m x n has two degrees of freedom per contact
    return chi_square / options.contact_sigma**2, dof


def _attempt_covariance(attempt, index: ModelIndex, options: RectifierOptions) -> np.ndarray:
    """The posterior covariance of one attempt (see :class:`PoseFit`): the
    inverse of its last Gauss-Newton matrix (the contacts weighed by their
    variances, the model's error included, and the prior), scaled by the
    Birge ratio chi-square / dof when the residuals are larger than their
    variances say (the Particle Data Group's scale factor, Review of Particle
    Physics, Introduction, sec. 5.2: the contacts disagree with the model by
    more than the noise and model error assumed)."""
    eigenvalues, vectors, _ = attempt["eigen"]
    covariance = pose_covariance(eigenvalues, vectors, index.radius,
                                 options.contact_sigma, 0.0)
    chi_square, dof = _chi_square(attempt["problem"], attempt["visited"][-1], options)
    if chi_square > dof:
        covariance *= chi_square / dof
    return covariance


def _mixture_covariance(best, attempts, index: ModelIndex,
                        options: RectifierOptions) -> np.ndarray:
    """The covariance of the error about ``best``'s pose when the starts
    found several minima: the mixture of the attempts' Laplace
    approximations, each weighted by its evidence exp(-nlp) sqrt(det C),
    sum_k w_k (C_k + d_k d_k^T) with d_k the attempt's pose error from
    ``best``'s. With one attempt it is that attempt's covariance. Minima
    with tips inside the object (``contact_side_check``) are no alternative
    to a best without."""
    if not best["wrong_side"]:
        attempts = [a for a in attempts if not a["wrong_side"]]
    if len(attempts) == 1:
        return _attempt_covariance(best, index, options)
    covariances = [_attempt_covariance(a, index, options) for a in attempts]
    log_weights = np.array([-a["posterior"] + 0.5 * np.linalg.slogdet(C)[1]
                            for a, C in zip(attempts, covariances)])
    weights = np.exp(log_weights - log_weights.max())
    weights /= weights.sum()
    G_best = best["visited"][-1].G
    covariance = np.zeros((6, 6))
    for weight, a, C in zip(weights.tolist(), attempts, covariances):
        d = np.zeros(6) if a is best else _twist_between(G_best, a["visited"][-1].G)
        covariance += weight * (C + np.outer(d, d))
    return 0.5 * (covariance + covariance.T)


def _twist_between(G_from: np.ndarray, G_to: np.ndarray) -> np.ndarray:
    """xi = [w; v] with X_PO_to = X_PO_from RigidTransform(RotationMatrix(w), v)."""
    X_from = RigidTransform(RotationMatrix(G_from[:3, :3].T), G_from[3, :3]).inverse()
    X_to = RigidTransform(RotationMatrix(G_to[:3, :3].T), G_to[3, :3]).inverse()
    return pose_error(X_from, X_to)


def _result(best, attempts, total_iterations, hypotheses, prior, index, options,
            time_lookup_s, time_iterations_s) -> PoseFit:
    """The :class:`PoseFit` of the attempt kept."""
    visited, history, settled, status = (best["visited"], best["history"],
                                         best["settled"], best["status"])
    eigenvalues, vectors, H_data = best["eigen"]
    iterations = best["iterations"]  # those of the attempt kept, as history
    if total_iterations > iterations:
        status += f"; {total_iterations} iterations over all attempts"
    if hypotheses > 1:
        status += f"; {hypotheses} hypotheses tried"
    distances = history[-1]
    converged = settled and -best["score"][1] <= options.tolerance
    if settled and not converged:
        far = np.flatnonzero(distances > options.tolerance)
        status += (f"; contacts {far.tolist()} end farther than tolerance "
                   f"({options.tolerance * 1e3:.3g} mm): outliers or a wrong minimum")
    if best["wrong_side"]:
        converged = False
        status += (f"; contacts {best['wrong_side']} end on faces turned away from "
                   "their tips: a wrong minimum")
    threshold = options.unobservable_threshold
    if prior is None:
        # The isotropic prior_weight, if any, adds to every eigenvalue.
        floor = threshold * max(eigenvalues[-1], 0.0)
        covariance = pose_covariance(eigenvalues + options.prior_weight, vectors,
                                     index.radius, options.contact_sigma, floor)
        free = free_from_eigen(eigenvalues, vectors, index.radius, threshold=threshold)
    else:
        covariance = _mixture_covariance(best, attempts, index, options)
        free = free_from_eigen(*eigh(H_data), index.radius, threshold=threshold)
    # A product of a few rotation matrices: orthonormal to rounding.
    G = visited[-1].G
    X_PO = RigidTransform(RotationMatrix(G[:3, :3].T), G[3, :3]).inverse()
    return PoseFit(X_PO=X_PO, converged=bool(converged), status=status,
                   iterations=iterations, distances=distances, history=history,
                   unobservable=free, time_regions_s=time_lookup_s,
                   time_iterations_s=time_iterations_s, covariance=covariance,
                   hypotheses=hypotheses)
