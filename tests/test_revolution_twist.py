"""The continuous symmetry of a model (pose_fitting.symmetry.revolution_twist):
a body of revolution's turn about its axis, which depth and contacts cannot
see; and the filter's removal of a measurement's claim on it
(pose_fitting.prior.without_direction), and of a pose change's turn
(pose_fitting.prior.without_turn)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from fusion_systems.pose_fitting.symmetry import revolution_twist
from fusion_systems.pose_fitting.prior import (blind_covariance, blind_projection,
                                              without_direction, without_turn)


def _can(centre, n=4000, noise=0.0):
    """Samples of a 66 mm x 115 mm can's side and caps, its axis along y
    through ``centre``, with depth-like noise along each sample's normal."""
    rng = np.random.default_rng(2)
    theta = rng.uniform(0, 2 * np.pi, n)
    side = np.c_[0.033 * np.cos(theta), rng.uniform(0, 0.115, n),
                 0.033 * np.sin(theta)]
    side += noise * rng.standard_normal((n, 1)) * np.c_[
        np.cos(theta), np.zeros(n), np.sin(theta)]
    r = 0.033 * np.sqrt(rng.uniform(0, 1, n // 3))
    phi = rng.uniform(0, 2 * np.pi, n // 3)
    caps = np.c_[r * np.cos(phi), np.where(np.arange(n // 3) % 2, 0.115, 0.0),
                 r * np.sin(phi)]
    return np.r_[side, caps] + centre


@pytest.mark.parametrize("noise", [0.0, 0.0015])
def test_a_can_turns_about_its_own_axis(noise):
    """The axis is found along y through the can's axis (not its centroid
    alone), with 1.5 mm of noise on the side (a Kinect's at 0.7 m) too."""
    centre = np.array([0.01, -0.02, 0.03])
    u = revolution_twist(_can(centre, noise=noise))
    assert u is not None
    a = u[:3]
    assert abs(a[1]) == pytest.approx(1.0, abs=1e-3)
    # v = c x a for every point c on the axis.
    np.testing.assert_allclose(u[3:], np.cross(centre, a), atol=5e-4)


def test_a_box_has_no_turn_it_hides():
    rng = np.random.default_rng(3)
    size = np.array([0.16, 0.06, 0.21])
    faces = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            p = (rng.uniform(-0.5, 0.5, (1500, 3))) * size
            p[:, axis] = side * size[axis]
            faces.append(p)
    assert revolution_twist(np.concatenate(faces)) is None


def test_bad_points_are_refused():
    with pytest.raises(ValueError, match="points_O must be N x 3"):
        revolution_twist(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="points_O must be N x 3"):
        revolution_twist(np.full((100, 3), np.nan))


def test_a_measurement_made_blind_to_a_direction():
    """A posterior whose measurement saw every motion: made blind to the
    turn about an axis along z (1 mm beside O's origin), its information
    loses the turn's column and keeps what it says of every translation and
    of turns across the axis, and along the turn the posterior is the
    prior (no shift, the prior's variance)."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((6, 6)) * 0.3 + np.eye(6)
    P = A @ np.diag([np.radians(10.0) ** 2] * 3 + [0.01 ** 2] * 3) @ A.T
    J = rng.standard_normal((12, 6)) * 100.0
    r = rng.standard_normal(12)
    H, b = J.T @ J, J.T @ r
    Sigma = np.linalg.inv(np.linalg.inv(P) + H)
    u = np.array([0.0, 0.0, 1.0, 0.001, 0.0, 0.0])
    kept_delta, kept_Sigma = without_direction(P, Sigma @ b, Sigma, u)
    kept_H = np.linalg.inv(kept_Sigma) - np.linalg.inv(P)
    np.testing.assert_allclose(kept_H @ u, 0.0, atol=1e-9 * np.trace(H))
    # Translations and turns about x and y: the measurement's own.
    others = np.eye(6)[[0, 1, 3, 4, 5]]
    np.testing.assert_allclose(others @ kept_H @ others.T,
                               others @ H @ others.T, rtol=1e-6,
                               atol=1e-9 * np.trace(H))
    # Along u: neither shifted nor narrowed.
    along = np.linalg.solve(P, u)
    assert along @ kept_delta == pytest.approx(0.0, abs=1e-12)
    assert u @ np.linalg.solve(kept_Sigma, u) == pytest.approx(
        u @ along, rel=1e-6)
    # A measurement blind to u already is left as it is.
    blind = J @ blind_projection(u)
    Sigma_blind = np.linalg.inv(np.linalg.inv(P) + blind.T @ blind)
    delta_blind = Sigma_blind @ blind.T @ r
    d, S = without_direction(P, delta_blind, Sigma_blind, u)
    np.testing.assert_allclose(S, Sigma_blind, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(d, delta_blind, rtol=1e-6, atol=1e-12)


def test_a_fit_leaves_the_cans_turn_to_vision():
    """With ``revolution_turn_from_prior``, a MAP fit on a can's model whose
    normals are 20 deg off (as an acquired model's) keeps vision's turn
    about the axis and its variance, and still puts the contacts on the
    surface: its other directions are the fit's without the option."""
    from fusion_systems.objects import object_surface_points
    from fusion_systems.pose_fitting import (RectifierOptions, error_transform,
                                             pose_error, rectify_pose)

    points, normals = object_surface_points("can")
    rng = np.random.default_rng(5)
    off = normals + np.tan(np.radians(20.0)) * rng.standard_normal(
        normals.shape) / np.sqrt(2)
    off /= np.linalg.norm(off, axis=1)[:, None]
    X_PO = error_transform([0.1, 0.2, 0.3, 0.01, 0.0, 0.1])
    azimuths = np.radians([180, -25, 0, 25])
    contacts = np.c_[0.033 * np.cos(azimuths), 0.033 * np.sin(azimuths),
                     [0.06, 0.03, 0.06, 0.09]]
    p_PC = X_PO.multiply(contacts.T).T
    # Vision: 6 deg turned about the axis (O's z), 1 deg tilted, 4 mm off.
    X_vision = X_PO @ error_transform([np.radians(1.0), 0, np.radians(6.0),
                                       0.004, -0.002, 0.0])
    P = np.diag([np.radians(4.0) ** 2] * 3 + [0.008 ** 2] * 3)
    fit = rectify_pose(points, p_PC, X_vision, normals_O=off,
                       prior_covariance=P,
                       options=RectifierOptions(
                           revolution_turn_from_prior=True))
    assert "left to the prior" in fit.status
    assert fit.converged, fit.status
    kept = pose_error(X_vision, fit.X_PO)
    assert abs(np.degrees(kept[2])) < 0.05
    assert fit.covariance[2, 2] == pytest.approx(P[2, 2], rel=0.02)
    # The rest is the fit's without the option.
    plain = rectify_pose(points, p_PC, X_vision, normals_O=off,
                         prior_covariance=P)
    difference = pose_error(plain.X_PO, fit.X_PO)
    assert np.degrees(np.abs(difference[:2])).max() < 0.05
    assert np.abs(difference[3:]).max() < 5e-4
    assert np.linalg.norm(pose_error(X_PO, fit.X_PO)[3:]) < 0.002


def test_a_pose_measurement_made_blind_to_a_direction():
    """A measurement covariance made blind along u has no information on
    u (beyond the free variance on the turn) and keeps its information on
    the rest (Pi^T R^-1 Pi)."""
    rng = np.random.default_rng(6)
    A = rng.standard_normal((6, 6))
    R = A @ A.T * 1e-6 + np.eye(6) * 1e-8
    u = np.array([0.0, 0.0, 1.0, 0.001, 0.0, 0.0])
    blind = blind_covariance(R, u, 1e2)
    Pi = blind_projection(u)
    H = np.linalg.inv(blind)
    turn = np.eye(6)[2]
    np.testing.assert_allclose(H - np.outer(turn, turn) / 1e2,
                               Pi.T @ np.linalg.inv(R) @ Pi, rtol=1e-6,
                               atol=1e-6 * np.trace(np.linalg.inv(R)))
    assert u @ H @ u == pytest.approx(1e-2, rel=1e-3)


def test_without_turn_takes_out_the_turn_about_an_off_centre_axis():
    # The axis along z through c, 5 cm from O's origin.
    c = np.array([0.05, 0.0, 0.0])
    u = np.r_[0.0, 0.0, 1.0, np.cross(c, [0.0, 0.0, 1.0])]
    X_from = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.1, 0.2, 0.7])
    turn = (RigidTransform(c)
            @ RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(4.0)), np.zeros(3))
            @ RigidTransform(-c))
    # A turn alone is taken out, to first order (4 deg at 5 cm: 0.12 mm).
    kept = without_turn(X_from, X_from @ turn, u)
    assert np.linalg.norm(kept.translation() - X_from.translation()) < 2e-4
    assert np.degrees((X_from.rotation().inverse() @ kept.rotation())
                      .ToAngleAxis().angle()) < 1e-6
    # A tilt and a shift with no part along the turn are kept exactly.
    tilt = RigidTransform(RollPitchYaw(np.radians(2.0), 0.0, 0.0), [0.003, 0.0, 0.001])
    np.testing.assert_allclose(without_turn(X_from, X_from @ tilt, u).GetAsMatrix4(),
                               (X_from @ tilt).GetAsMatrix4(), atol=1e-12)
