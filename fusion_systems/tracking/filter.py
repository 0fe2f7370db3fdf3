"""An error-state Kalman filter on SE(3) for a held object's pose.

The state is the object's pose X_FO in a frame F (W while the object stands
on the table, the palm frame P once it is grasped: a stable grasp keeps the
object still in P, Bimbo et al. Section IV) and the camera calibration's
error delta (a constant the camera's poses share, so that it is not averaged
away as if each frame's error were new), and, with ``palm_sigma``, the
error epsilon of the palm pose the robot's kinematic model gives while it
holds the object (a bias the frames share in the same way). Its 12 x 12
(18 x 18 with the palm) covariance is on the error [xi; delta (; epsilon)]:

* xi = [w; v] (rad, m) in O, X_FO_true = X_FO RigidTransform(RotationMatrix(w),
  v): the convention of ``PoseFit.covariance`` and of the vision covariance;
* delta = [w; v] in the camera frame C, X_WC_true = X_WC delta (the
  convention of ``vision.uncertainty.calibration_covariance``);
* epsilon = [w; v] in the palm frame P, X_WP_true = X_WP exp(epsilon).

The motion model is a random walk of X_FO (``motion_sigma`` per square root
of a second, widened while the grasp slips). Every measurement is a pose
Z_FO with a covariance R on its own error in O (Z_FO_true = Z_FO exp(n)); a
vision pose also carries the calibration error, Z = X exp(-Ad(X_OC) delta),
so that touch, which sees the object in P without the camera, calibrates the
camera while it holds the object (delta's estimate is carried in the state,
the pose's error is reset to zero after each update). A vision pose carried
into P through the believed palm pose is Z_PO = X_PO exp(Ad(X_OP) epsilon)
exp(-Ad(X_OC) delta); without the palm state the caller adds the palm's
covariance to each such measurement instead, as if its error were new in
every frame. The update is the usual one on the
manifold: the innovation is log(X^-1 Z), the correction is applied on the
right, and the covariance is updated in Joseph form. A fit that already
weighed its measurement against the belief (a MAP contact fit with the
belief as its prior) is taken in by ``condition`` instead: the pose becomes
the fit's posterior and the calibration error follows through its
correlation with the pose. Pure numpy and pydrake math.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform

from fusion_systems.pose_fitting.prior import error_transform, pose_error

__all__ = ["FilterState", "PoseFilter", "Update", "adjoint"]

_POSE = slice(0, 6)
_CAMERA = slice(6, 12)
_PALM = slice(12, 18)


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]],
                     [-p[1], p[0], 0.0]])


def _checked_6x6(value, name: str, *, semidefinite: bool) -> np.ndarray:
    """``value`` as a finite symmetric 6 x 6 (positive semi-definite too if
    asked), or a ValueError naming it."""
    M = np.asarray(value, float)
    ok = (M.shape == (6, 6) and bool(np.all(np.isfinite(M)))
          and np.allclose(M, M.T, atol=1e-12))
    if ok and semidefinite:
        ok = np.linalg.eigvalsh(M)[0] >= -1e-12
    if not ok:
        kind = "positive semi-definite " if semidefinite else ""
        raise ValueError(f"{name} must be a finite symmetric {kind}6 x 6, "
                         f"got {M}")
    return M


def adjoint(X: RigidTransform) -> np.ndarray:
    """Ad(X_AB): maps a twist [w; v] in B to the same motion in A."""
    R, p = X.rotation().matrix(), X.translation()
    return np.block([[R, np.zeros((3, 3))], [_skew(p) @ R, R]])


@dataclasses.dataclass(frozen=True)
class FilterState:
    """The filter's belief (replaced, never mutated).

    Attributes:
        X_FO: the object's pose in F (None before the first measurement).
        frame: "W" or "P", the frame F.
        covariance: (12, 12) on [xi; delta], (18, 18) on [xi; delta;
            epsilon] with the palm state (see the module's doc).
        time: the time of the last prediction (s).
        camera_error: (6,) the estimate of delta (the pose's error is reset
            to zero after each update; delta's is carried).
        palm_error: (6,) the estimate of epsilon (zero without the palm
            state, and in W).
    """

    X_FO: RigidTransform | None
    frame: str
    covariance: np.ndarray
    time: float = 0.0
    camera_error: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(6))
    palm_error: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(6))

    @property
    def pose_covariance(self) -> np.ndarray:
        """(6, 6) the covariance of xi, in PoseFit.covariance's convention."""
        return self.covariance[_POSE, _POSE]


@dataclasses.dataclass(frozen=True)
class Update:
    """How one measurement went.

    Attributes:
        state: the belief after it (the one before if it was rejected).
        innovation: (6,) log(X^-1 Z) in O before the update (from
            ``condition``: the posterior's shift from the belief).
        nis: its normalised squared size (innovation^T S^-1 innovation),
            chi-square with 6 degrees of freedom for a consistent filter.
        accepted: False when ``nis`` exceeded the gate.
    """

    state: FilterState
    innovation: np.ndarray
    nis: float
    accepted: bool


class PoseFilter:
    """The filter's algorithms; its belief is a :class:`FilterState`.

    Args:
        motion_sigma: (2,) the random walk's standard deviation per square
            root of a second, [rad, m]: how far a stably held object creeps
            in the palm (and a standing one on the table).
        calibration_sigma: (2,) the camera calibration's prior standard
            deviation per axis, [rad, m].
        gate: measurements with a larger NIS are rejected as outliers
            (None: never).
        palm_sigma: (2,) the palm pose's prior standard deviation per axis,
            [rad, m], to carry its error as a state while the object is held
            (a constant over each hold, drawn anew at each grasp); None: no
            palm state.
    """

    def __init__(self, *, motion_sigma, calibration_sigma, gate: float | None,
                 palm_sigma=None):
        sigmas = [("motion_sigma", motion_sigma),
                  ("calibration_sigma", calibration_sigma)]
        if palm_sigma is not None:
            sigmas.append(("palm_sigma", palm_sigma))
        checked = {}
        for name, value in sigmas:
            value = np.asarray(value, float)
            if value.shape != (2,) or not np.all(np.isfinite(value) & (value >= 0)):
                raise ValueError(f"{name} must be 2 non-negative numbers "
                                 f"[rad, m], got {value}")
            checked[name] = np.diag(np.repeat(value ** 2, 3))
        if gate is not None and not gate > 0:
            raise ValueError(f"gate must be positive or None, got {gate}")
        self._Q = checked["motion_sigma"]
        self._calibration = checked["calibration_sigma"]
        self._palm = checked.get("palm_sigma")
        self._n = 12 if self._palm is None else 18
        self.gate = gate

    @property
    def has_palm_state(self) -> bool:
        return self._palm is not None

    def initial(self, frame: str = "W") -> FilterState:
        """The belief before any measurement: no pose, the calibration's
        prior (and in P the palm's)."""
        covariance = np.zeros((self._n, self._n))
        covariance[_CAMERA, _CAMERA] = self._calibration
        if self._palm is not None and frame == "P":
            covariance[_PALM, _PALM] = self._palm
        return FilterState(X_FO=None, frame=frame, covariance=covariance)

    def predict(self, state: FilterState, time: float, *,
                noise_scale: float = 1.0) -> FilterState:
        """The belief at ``time``: the pose's covariance grows by the random
        walk's (its variance times ``noise_scale``, > 1 while slipping)."""
        dt = time - state.time
        if dt < 0:
            raise ValueError(f"time {time} is before the belief's {state.time}")
        covariance = state.covariance.copy()
        covariance[_POSE, _POSE] += noise_scale * dt * self._Q
        return dataclasses.replace(state, covariance=covariance, time=time)

    def update(self, state: FilterState, Z_FO: RigidTransform, R: np.ndarray,
               *, X_OC: RigidTransform | None = None,
               through_palm: bool = False, force: bool = False) -> Update:
        """Fuses the pose measurement ``Z_FO`` (in the belief's frame) with
        covariance ``R`` (6 x 6, on its error in O).

        Args:
            X_OC: for a vision measurement, the camera's pose in O (its
                error then includes the calibration's); None for touch.
            through_palm: the measurement was carried into P through the
                believed palm pose (its error then includes the palm's;
                with the palm state, in P).
            force: accept whatever the NIS (the first measurement after a
                slip was detected, when the object has moved).

        Raises:
            ValueError: R not a symmetric positive semi-definite 6 x 6.
        """
        R = _checked_6x6(R, "R", semidefinite=True)
        palm = (through_palm and self._palm is not None
                and state.frame == "P")
        if state.X_FO is None:
            covariance = state.covariance.copy()
            covariance[_POSE, _POSE] = R
            covariance[_POSE, _CAMERA] = covariance[_CAMERA, _POSE] = 0.0
            if X_OC is not None:
                # The pose's error holds the calibration's, correlated.
                A = adjoint(X_OC)
                covariance[_POSE, _POSE] += A @ self._calibration @ A.T
                covariance[_POSE, _CAMERA] = A @ self._calibration
                covariance[_CAMERA, _POSE] = covariance[_POSE, _CAMERA].T
            if palm:
                # ... and the palm's: xi = Ad(X_OC) delta - Ad(X_OP) eps.
                A = adjoint(Z_FO.inverse())
                covariance[_POSE, _POSE] += A @ self._palm @ A.T
                covariance[_POSE, _PALM] = -A @ self._palm
                covariance[_PALM, _POSE] = covariance[_POSE, _PALM].T
            first = dataclasses.replace(state, X_FO=Z_FO, covariance=covariance)
            return Update(first, np.zeros(6), 0.0, True)
        H = np.zeros((6, self._n))
        H[:, _POSE] = np.eye(6)
        innovation = pose_error(state.X_FO, Z_FO)
        if X_OC is not None:
            # The pose vision should see: X exp(-Ad(X_OC) delta).
            H[:, _CAMERA] = -adjoint(X_OC)
            innovation = innovation - H[:, _CAMERA] @ state.camera_error
        if palm:
            # ... carried into P: X exp(Ad(X_OP) eps) exp(-Ad(X_OC) delta).
            H[:, _PALM] = adjoint(state.X_FO.inverse())
            innovation = innovation - H[:, _PALM] @ state.palm_error
        P = state.covariance
        S = H @ P @ H.T + R
        S = 0.5 * (S + S.T)
        nis = float(innovation @ np.linalg.solve(S, innovation))
        if self.gate is not None and nis > self.gate and not force:
            return Update(state, innovation, nis, False)
        K = np.linalg.solve(S, H @ P).T
        dx = K @ innovation
        IKH = np.eye(self._n) - K @ H
        covariance = IKH @ P @ IKH.T + K @ R @ K.T
        covariance = 0.5 * (covariance + covariance.T)
        X_FO = state.X_FO @ error_transform(dx[_POSE])
        return Update(dataclasses.replace(
            state, X_FO=X_FO, covariance=covariance,
            camera_error=state.camera_error + dx[_CAMERA],
            palm_error=state.palm_error + (
                dx[_PALM] if self._palm is not None else 0.0)),
            innovation, nis, True)

    def condition(self, state: FilterState, X_FO: RigidTransform,
                  covariance: np.ndarray) -> Update:
        """The belief given a pose posterior (``X_FO``, ``covariance`` on its
        error in O) from a fit that already took this belief's pose and
        pose covariance as its prior: a MAP contact fit, the iterated EKF's
        update for a measurement as nonlinear as the contacts on a model.
        The calibration error is conditioned through its correlation with
        the pose. The returned NIS is the one the equivalent linear update
        would have (the posterior's shift against the covariance it
        removed), for the caller's gate; ``accepted`` is always True.

        Raises:
            ValueError: ``covariance`` not a finite symmetric 6 x 6, or no
                pose in the belief.
        """
        Sigma = _checked_6x6(covariance, "covariance", semidefinite=False)
        if state.X_FO is None:
            raise ValueError("condition needs a belief with a pose; fuse a "
                             "measurement first")
        P = state.covariance
        P_pp = P[_POSE, _POSE]
        delta = pose_error(state.X_FO, X_FO)
        # The biases' (calibration's, palm's) regression on the pose: the
        # measurement sees only the pose, so they are unchanged given it.
        rest = slice(6, self._n)
        G = np.linalg.solve(P_pp, P[_POSE, rest]).T
        posterior = np.empty_like(P)
        posterior[_POSE, _POSE] = Sigma
        posterior[rest, _POSE] = G @ Sigma
        posterior[_POSE, rest] = posterior[rest, _POSE].T
        posterior[rest, rest] = P[rest, rest] - G @ P[_POSE, rest] + G @ Sigma @ G.T
        posterior = 0.5 * (posterior + posterior.T)
        shift = G @ delta
        # The shift's covariance in a linear update is P_pp - Sigma; scaled
        # to P_pp's own deviations, directions it hardly shrank (what the
        # contacts leave free) carry no test.
        T = 1.0 / np.sqrt(np.diag(P_pp))
        D = T[:, None] * (P_pp - Sigma) * T[None, :]
        values, vectors = np.linalg.eigh(0.5 * (D + D.T))
        keep = values > 1e-6
        y = vectors[:, keep].T @ (T * delta)
        nis = float(np.sum(y ** 2 / values[keep]))
        return Update(dataclasses.replace(
            state, X_FO=X_FO, covariance=posterior,
            camera_error=state.camera_error + shift[:6],
            palm_error=state.palm_error + (
                shift[6:] if self._palm is not None else 0.0)),
            delta, nis, True)

    @staticmethod
    def widened(state: FilterState, innovation: np.ndarray) -> FilterState:
        """The belief with its pose covariance grown by the outer product of
        a pose ``innovation`` (6, in O) that measurements it rejected agree
        on: the evidence says the belief is wrong by about that much (the
        innovation-based covariance adaptation of adaptive Kalman filters,
        Mohamed and Schwarz 1999), so that an update with it then moves the
        pose most of the way along it and leaves the other directions be.

        Raises:
            ValueError: ``innovation`` not 6 finite numbers.
        """
        d = np.asarray(innovation, float)
        if d.shape != (6,) or not np.all(np.isfinite(d)):
            raise ValueError(f"innovation must be 6 finite numbers, got {d}")
        covariance = state.covariance.copy()
        covariance[_POSE, _POSE] += np.outer(d, d)
        return dataclasses.replace(state, covariance=covariance)

    def change_frame(self, state: FilterState, X_NF: RigidTransform,
                     frame: str) -> FilterState:
        """The same belief in frame N, X_NO = X_NF X_FO. The error is in O,
        so without the palm state the covariance is unchanged (X_NF taken
        as known). With it, X_NF is the believed palm pose or its inverse:
        into P (X_NF = X_PW) the pose's error becomes xi - Ad(X_OP) eps,
        with eps drawn anew from the palm's prior (a new grasp); back into W
        the palm's estimate is applied, X_WO = X_WP exp(eps) X_PO, and the
        error becomes xi + Ad(X_OP) eps, with the palm state then unused."""
        if self._palm is not None and frame == "P":
            state = self._fresh_palm(state)
        if self._palm is None or state.X_FO is None:
            X_FO = None if state.X_FO is None else X_NF @ state.X_FO
            return dataclasses.replace(state, X_FO=X_FO, frame=frame)
        T = np.eye(self._n)
        if frame == "P":
            X_FO = X_NF @ state.X_FO
            T[_POSE, _PALM] = -adjoint(X_FO.inverse())
        else:
            X_FO = X_NF @ error_transform(state.palm_error) @ state.X_FO
            T[_POSE, _PALM] = adjoint(state.X_FO.inverse())
        covariance = T @ state.covariance @ T.T
        if frame == "W":
            covariance[_PALM, :] = covariance[:, _PALM] = 0.0
        return dataclasses.replace(
            state, X_FO=X_FO, frame=frame,
            covariance=0.5 * (covariance + covariance.T),
            palm_error=np.zeros(6))

    def _fresh_palm(self, state: FilterState) -> FilterState:
        """The belief with the palm's error independent of the rest and at
        its prior (a new grasp: the arm's error at another pose)."""
        covariance = state.covariance.copy()
        covariance[_PALM, :] = covariance[:, _PALM] = 0.0
        covariance[_PALM, _PALM] = self._palm
        return dataclasses.replace(state, covariance=covariance,
                                   palm_error=np.zeros(6))
