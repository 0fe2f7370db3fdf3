"""The vision prior of the fast method: a Gaussian on the pose error.

The error xi = [w; v] (rad, m) is defined by X_PO_true = X_PO_init
RigidTransform(RotationMatrix(w as a rotation vector), v): a perturbation in
the object frame O, rotation first, as Drake orders spatial vectors. The
fast method carries X_OP (its transpose G, see ``fast.py``) and steps the
contacts by a twist (w_c, v_c) in O, X_OP <- (dR, v_c) X_OP. With
R_e = R_OP_init R_OP^T the prior's error is xi = [log(R_e); t_init - R_e t]
and its Jacobian in the contacts' twist is blockdiag(-Jr^-1(w), -R_e), with
Jr the right Jacobian of SO(3).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix


def _skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def right_jacobian_inverse(w: np.ndarray) -> np.ndarray:
    """Jr^-1(w) of SO(3): log(exp(w) exp(d)) = w + Jr^-1(w) d + O(d^2)."""
    W = _skew(w)
    angle = math.sqrt(float(w @ w))
    if angle < 1e-6:
        c = 1.0 / 12.0
    else:
        c = 1.0 / angle**2 - (1.0 + math.cos(angle)) / (2.0 * angle * math.sin(angle))
    return np.eye(3) + 0.5 * W + c * (W @ W)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (log) of an orthonormal 3 x 3 R: on floats from its
    trace and skew part (a pydrake RotationMatrix, which checks R first, costs
    several times more), by pydrake's ToAngleAxis near a half turn, where the
    skew part vanishes."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    cosine = max(-1.0, min(1.0, 0.5 * (a + e + i - 1.0)))
    angle = math.acos(cosine)
    if angle > 3.0:
        aa = RotationMatrix(R).ToAngleAxis()
        return aa.angle() * aa.axis()
    # angle / (2 sin angle), -> 1/2 (+ angle^2 / 12) as the angle vanishes.
    half = 0.5 + angle * angle / 12.0 if angle < 1e-4 else 0.5 * angle / math.sin(angle)
    return np.array([half * (h - f), half * (c - g), half * (d - b)])


def error_transform(xi: np.ndarray) -> RigidTransform:
    """RigidTransform(RotationMatrix(w), v) of xi = [w; v]."""
    w = np.asarray(xi[:3], float)
    angle = float(np.linalg.norm(w))
    R = RotationMatrix(AngleAxis(angle, w / angle)) if angle > 0 else RotationMatrix()
    return RigidTransform(R, np.asarray(xi[3:], float))


def pose_error(X_PO_from: RigidTransform, X_PO_to: RigidTransform) -> np.ndarray:
    """xi with X_PO_to = X_PO_from RigidTransform(RotationMatrix(w), v)."""
    X = X_PO_from.inverse().multiply(X_PO_to)
    aa = X.rotation().ToAngleAxis()
    return np.concatenate([aa.angle() * aa.axis(), X.translation()])


def blind_projection(u: np.ndarray) -> np.ndarray:
    """Pi = I - u u~^T with u~ = [a; 0] / |a|^2, for the twist u = [a; v]
    (in O, [w; v]) of a turn about an axis along a: a measurement Jacobian J
    made blind to that turn is J Pi, for a measurement whose sensitivity to
    it is an artefact (contacts or depth on a model of a body of revolution
    whose normals are off claim its turn, which the true surface hides).
    J Pi u = 0, and J Pi = J on every translation and on every turn about
    an axis across a: a turn about a through O's origin becomes, for the
    blind measurement, the translation it is beside the invisible turn.
    (u~^T xi, the rotation's share along a, is the turn's coordinate.)"""
    u = np.asarray(u, float)
    return np.eye(6) - np.outer(u, turn_coordinate(u))


def turn_coordinate(u: np.ndarray) -> np.ndarray:
    """u~ = [a; 0] / |a|^2 of the turn's twist u = [a; v]: u~^T xi is an
    error xi's turn about the axis (rad)."""
    return np.concatenate([u[:3], np.zeros(3)]) / float(u[:3] @ u[:3])


def without_turn(X_from: RigidTransform, X_to: RigidTransform,
                 u: np.ndarray) -> RigidTransform:
    """The pose ``X_to`` with the turn along the twist ``u`` (in O,
    ``symmetry.revolution_twist``) that it adds to ``X_from`` taken out
    (:func:`blind_projection` of the change, to first order): every other
    part of the change is kept."""
    return X_from @ error_transform(blind_projection(u) @ pose_error(X_from, X_to))


def without_direction(P: np.ndarray, delta: np.ndarray, Sigma: np.ndarray,
                      u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A MAP fit's posterior (shift ``delta`` from the prior's mean,
    covariance ``Sigma``; the prior's covariance ``P``) with its
    measurement made blind along the twist ``u`` (:func:`blind_projection`):
    its information dH = Sigma^-1 - P^-1 and information vector b = Sigma^-1
    delta (dH = J^T J, b = J^T r for a linear one) become Pi^T dH Pi and
    Pi^T b. Along u the posterior is then the prior: the coordinate
    u^T P^-1 xi is neither shifted nor narrowed. Returns (delta, Sigma)."""
    Pi = blind_projection(u)
    H_prior, H_post = np.linalg.inv(P), np.linalg.inv(Sigma)
    Sigma_blind = np.linalg.inv(H_prior + Pi.T @ (H_post - H_prior) @ Pi)
    Sigma_blind = 0.5 * (Sigma_blind + Sigma_blind.T)
    return Sigma_blind @ (Pi.T @ (H_post @ delta)), Sigma_blind


def blind_covariance(R: np.ndarray, u: np.ndarray,
                     free_variance: float) -> np.ndarray:
    """A pose measurement's covariance ``R`` (on its error) made blind along
    the twist ``u`` (:func:`blind_projection`): its information Pi^T R^-1
    Pi, with ``free_variance`` (rad^2, large and finite, for a Kalman
    update) on the turn's coordinate."""
    Pi = blind_projection(u)
    turn = turn_coordinate(np.asarray(u, float))
    R_blind = np.linalg.inv(Pi.T @ np.linalg.inv(R) @ Pi
                            + np.outer(turn, turn) / free_variance)
    return 0.5 * (R_blind + R_blind.T)


class PosePrior:
    """The Mahalanobis term 1/2 sigma^2 xi^T Sigma^-1 xi of the fast method's
    cost (its data terms are in metres^2: the contacts' noise sigma turns the
    negative log-likelihood into the same units)."""

    def __init__(self, covariance: np.ndarray, X_PO_init: RigidTransform,
                 contact_sigma: float, radius: float):
        self.covariance = covariance
        self.cholesky = np.linalg.cholesky(covariance)
        identity = np.eye(6)
        self.information = np.linalg.solve(covariance, identity)
        self.information = 0.5 * (self.information + self.information.T)
        self.weight = contact_sigma**2
        self.radius = radius
        X_OP = X_PO_init.inverse()
        self.R_init = X_OP.rotation().matrix()
        self.t_init = X_OP.translation()

    def error(self, G: np.ndarray):
        """(xi, R_e) at the candidate X_OP = G (see ``fast._pose_matrix``)."""
        R_e = self.R_init @ G[:3, :3]  # R_init R^T
        xi = np.empty(6)
        xi[:3] = rotation_vector(R_e)
        xi[3:] = self.t_init - R_e @ G[3, :3]
        return xi, R_e

    def cost(self, xi: np.ndarray) -> float:
        return 0.5 * self.weight * float(xi @ self.information @ xi)

    def linearised(self, xi: np.ndarray, R_e: np.ndarray):
        """(H, g) of the term in the scaled twist (L w_c, v_c) of the contacts."""
        J = np.zeros((6, 6))
        J[:3, :3] = right_jacobian_inverse(xi[:3]) * (-1.0 / self.radius)
        J[3:, 3:] = -R_e
        JtI = J.T @ self.information
        return self.weight * (JtI @ J), self.weight * (JtI @ xi)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One xi drawn from N(0, Sigma)."""
        return self.cholesky @ rng.standard_normal(6)


def support_conditioned(covariance: np.ndarray, R_WO: np.ndarray,
                        sigma_height: float, sigma_tilt: float) -> np.ndarray:
    """The covariance of a pose error xi = [w; v] (in O) once the object is
    known to stand on a horizontal support: its height along +z of W and its
    tilt about x and y of W are measured with standard deviations
    ``sigma_height`` (m) and ``sigma_tilt`` (rad). A Kalman update of
    ``covariance`` with those three measurements (``R_WO``: the object's
    orientation in W, 3 x 3)."""
    R_OW = np.asarray(R_WO, float).T
    H = np.zeros((3, 6))
    H[0, :3], H[1, :3] = R_OW[:, 0], R_OW[:, 1]  # tilt about x_W, y_W
    H[2, 3:] = R_OW[:, 2]                        # height along z_W
    S = H @ covariance @ H.T + np.diag([sigma_tilt**2, sigma_tilt**2, sigma_height**2])
    K = np.linalg.solve(S, H @ covariance).T
    conditioned = covariance - K @ H @ covariance
    return 0.5 * (conditioned + conditioned.T)
