"""How sure the vision pose is: the covariance of its error.

Convention (as the rectifier's prior): the error xi = [w; v] (rad, m) of an
estimate X_AO is defined by X_AO_true = X_AO * RigidTransform(
RotationMatrix(w as a rotation vector), v), a perturbation in the object
frame O, rotation first as Drake orders spatial vectors.

Two parts add up:

- the registration's: the Gauss-Newton information of the fit at the final
  pose, from the feature matches (each lifted keypoint's noise: the depth
  noise sigma(z) = k z^2 along its ray, Khoshelham & Oude Elberink 2012,
  and the keypoint's pixel noise across it) and the object's depth points
  (their point-to-plane distances to the model, the depth noise along the
  normal); each part is scaled by its a-posteriori variance factor
  (chi^2 / dof when above 1), which takes in what the noise model leaves
  out (the model's own error), and a weak prior (pi rad, 1 m) keeps the
  directions nothing fixes finite.  The depth points are treated as
  independent, which makes this part optimistic;
- the camera calibration's: X_WC_true = X_WC * exp(delta), delta in C with
  the given per-axis sigmas, moves O by Ad(X_OC) delta.
"""

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial import cKDTree

from fusion_systems.pose_fitting.prior import blind_projection
from fusion_systems.vision.camera import CameraIntrinsics
from fusion_systems.vision.geometry import point_to_plane_jacobian

# The weak prior's information: errors beyond pi rad or 1 m are not poses.
_PRIOR_INFORMATION = np.diag([1.0 / np.pi ** 2] * 3 + [1.0] * 3)


def _skew(p: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices of (N, 3) vectors."""
    S = np.zeros(p.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -p[..., 2], p[..., 1]
    S[..., 1, 0], S[..., 1, 2] = p[..., 2], -p[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -p[..., 1], p[..., 0]
    return S


def feature_information(T_CO: np.ndarray, p_O: np.ndarray, p_C: np.ndarray,
                        intrinsics: CameraIntrinsics, *,
                        keypoint_sigma_px: float,
                        depth_sigma_coefficient: float):
    """(6x6 information, chi^2, dof) of the matches ``p_O <-> p_C`` (3D
    keypoints lifted with depth) at the pose ``T_CO``."""
    R, t = T_CO[:3, :3], T_CO[:3, 3]
    z = p_C[:, 2]
    ray = p_C / z[:, None]
    lateral = (keypoint_sigma_px * z / intrinsics.fx) ** 2
    axial = (depth_sigma_coefficient * z ** 2) ** 2
    off_axis = np.eye(3) - np.array([0.0, 0.0, 1.0])[:, None] * [0.0, 0.0, 1.0]
    Sigma = (axial[:, None, None] * ray[:, :, None] * ray[:, None, :]
             + lateral[:, None, None] * off_axis + 1e-12 * np.eye(3))
    W = np.linalg.inv(Sigma)
    J = np.concatenate([-np.einsum("ij,njk->nik", R, _skew(p_O)),
                        np.broadcast_to(R, (len(p_O), 3, 3))], axis=2)
    r = np.einsum("ij,nj->ni", R, p_O) + t - p_C
    H = np.einsum("nji,njk,nkl->il", J, W, J)
    chi2 = float(np.einsum("ni,nij,nj->", r, W, r))
    return H, chi2, 3 * len(p_O)


def surface_information(T_CO: np.ndarray, scene_C: np.ndarray,
                        points_O: np.ndarray, normals_O: np.ndarray,
                        tree: cKDTree, *, threshold: float,
                        depth_sigma_coefficient: float,
                        free_twist: np.ndarray | None = None):
    """(6x6 information, chi^2, dof) of the point-to-plane distances of the
    depth points ``scene_C`` paired within ``threshold`` with the model
    surface at the pose ``T_CO``. With ``free_twist`` (the twist [w; v] in
    O of a turn of revolution, ``symmetry.revolution_twist``) the
    information is blind to that turn (``prior.blind_projection``, as the
    contact fits' ``revolution_turn_from_prior``): a model a millimetre out of
    round, its points taken as independent, would otherwise claim a turn
    that the true surface cannot show."""
    R, t = T_CO[:3, :3], T_CO[:3, 3]
    q_O = np.einsum("ji,nj->ni", R, scene_C - t)
    distance, index = tree.query(q_O, distance_upper_bound=threshold)
    paired = np.isfinite(distance)
    if not paired.any():
        return np.zeros((6, 6)), 0.0, 0
    q, s = q_O[paired], scene_C[paired]
    m, n = points_O[index[paired]], normals_O[index[paired]]
    r = np.einsum("ni,ni->n", n, q - m)
    # A depth error moves the point along its ray: its share along the
    # normal, floored at 0.3 for grazing views.
    ray = s / np.linalg.norm(s, axis=1)[:, None]
    along = np.maximum(np.abs(np.einsum("ni,ni->n", np.einsum(
        "ij,nj->ni", R, n), ray)), 0.3)
    variance = (depth_sigma_coefficient * s[:, 2] ** 2 * along) ** 2
    J = point_to_plane_jacobian(q, n)
    H = np.einsum("ni,n,nj->ij", J, 1.0 / variance, J)
    if free_twist is not None:
        Pi = blind_projection(free_twist)
        H = Pi.T @ H @ Pi
    return H, float(np.sum(r ** 2 / variance)), len(r)


def registration_covariance(*parts) -> np.ndarray:
    """The 6x6 covariance from ``(information, chi^2, dof)`` parts, each
    scaled by its a-posteriori variance factor, plus the weak prior."""
    H = _PRIOR_INFORMATION.copy()
    for information, chi2, dof in parts:
        if dof > 6:
            H = H + information / max(1.0, chi2 / (dof - 6))
    covariance = np.linalg.inv(H)
    return 0.5 * (covariance + covariance.T)


def calibration_covariance(X_CO: RigidTransform, sigma_m: float,
                           sigma_rad: float) -> np.ndarray:
    """The 6x6 covariance in O of a pose seen through a camera whose pose
    error has per-axis standard deviations ``sigma_rad`` and ``sigma_m`` in
    the camera frame C."""
    if not (sigma_m >= 0 and sigma_rad >= 0):
        raise ValueError("sigma_m and sigma_rad must be >= 0, got "
                         f"{sigma_m}, {sigma_rad}")
    X_OC = X_CO.inverse()
    R, p = X_OC.rotation().matrix(), X_OC.translation()
    adjoint = np.block([[R, np.zeros((3, 3))], [_skew(p) @ R, R]])
    Sigma_C = np.diag([sigma_rad ** 2] * 3 + [sigma_m ** 2] * 3)
    covariance = adjoint @ Sigma_C @ adjoint.T
    return 0.5 * (covariance + covariance.T)


def fuse_poses(poses: list[RigidTransform], covariances: list[np.ndarray],
               *, iterations: int = 5) -> tuple[RigidTransform, np.ndarray]:
    """The information-weighted mean of independent estimates of one pose,
    position and orientation apart.

    Each estimate X_i has the error xi_i = [w; v] of the module's
    convention with covariance ``Sigma_i``. The positions are averaged in W
    with the inverse of their marginal covariances (R_WO_i Sigma_vv
    R_WO_i^T); the orientations by Gauss-Newton on SO(3) with the inverse
    of the rotation blocks Sigma_ww. The rotation-translation cross terms
    are dropped: the registration's rotation covariance is optimistic (a
    few degrees against the errors seen), and through the cross terms a
    disagreement in orientation would move the fused position outside
    every estimate.

    Returns:
        (X, the 6x6 covariance in the fused O: the fused rotation and
        position blocks, no cross terms).

    Raises:
        ValueError: no estimates, or not one covariance per pose.
    """
    if not poses or len(poses) != len(covariances):
        raise ValueError("fuse_poses: give one 6x6 covariance per pose, at "
                         f"least one; got {len(poses)} poses and "
                         f"{len(covariances)} covariances")
    covariances = [np.asarray(c, float) for c in covariances]
    W_p = [np.linalg.inv(X.rotation().matrix() @ C[3:, 3:] @ X.rotation().matrix().T)
           for X, C in zip(poses, covariances)]
    Sigma_p = np.linalg.inv(sum(W_p))
    p = Sigma_p @ sum(W @ X.translation() for W, X in zip(W_p, poses))
    # Rotation blocks, in W (w_W = R_WO w_O) so that they add.
    W_r = [np.linalg.inv(X.rotation().matrix() @ C[:3, :3] @ X.rotation().matrix().T)
           for X, C in zip(poses, covariances)]
    Sigma_r = np.linalg.inv(sum(W_r))
    R = poses[int(np.argmax([np.trace(W) for W in W_r]))].rotation()
    for _ in range(iterations):
        step = np.zeros(3)
        for X, W in zip(poses, W_r):
            relative = (X.rotation() @ R.inverse()).ToAngleAxis()
            step += W @ (relative.angle() * relative.axis())
        step = Sigma_r @ step
        angle = float(np.linalg.norm(step))
        if angle < 1e-12:
            break
        R = RotationMatrix(AngleAxis(angle, step / angle)) @ R
    R_OW = R.inverse().matrix()
    covariance = np.zeros((6, 6))
    covariance[:3, :3] = R_OW @ Sigma_r @ R_OW.T
    covariance[3:, 3:] = R_OW @ Sigma_p @ R_OW.T
    return RigidTransform(R, p), 0.5 * (covariance + covariance.T)
