"""Tests of fusion_systems.pose_fitting (rectify_pose, both methods)."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from conftest import box_model
from fusion_systems.objects import object_surface_points
from fusion_systems.pose_fitting import (PoseFit, RectifierOptions, model_index,
                                         rectify_pose)
from fusion_systems.pose_fitting.observability import normal_rows

CAN_RADIUS, CAN_HEIGHT = 0.033, 0.115
X_PO_TRUE = RigidTransform(RollPitchYaw(0.3, -0.2, 0.5), [0.01, -0.02, 0.10])


def cylinder_model(n=20000, seed=0):
    """A can: points and outward normals on side and caps, frame at the
    bottom centre, +z along the axis."""
    rng = np.random.default_rng(seed)
    areas = np.array([2 * np.pi * CAN_RADIUS * CAN_HEIGHT, np.pi * CAN_RADIUS**2,
                      np.pi * CAN_RADIUS**2])
    part = rng.choice(3, n, p=areas / areas.sum())
    theta = rng.uniform(0, 2 * np.pi, n)
    radial = np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)
    rho = np.where(part == 0, CAN_RADIUS, CAN_RADIUS * np.sqrt(rng.uniform(0, 1, n)))
    points = radial * rho[:, None]
    points[:, 2] = np.select([part == 0, part == 1], [rng.uniform(0, CAN_HEIGHT, n),
                                                       CAN_HEIGHT], 0.0)
    normals = np.where((part == 0)[:, None], radial, 0.0)
    normals[:, 2] = np.select([part == 1, part == 2], [1.0, -1.0], 0.0)
    return points, normals


def ellipsoid_model(n=20000, axes=(0.04, 0.03, 0.06), seed=0):
    """An ellipsoid with three different semi-axes: no symmetry, so enough
    contacts pin all six degrees of freedom."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    a = np.array(axes)
    points = u * a
    normals = points / a**2
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points, normals


def side_point(angle, z):
    return np.array([CAN_RADIUS * np.cos(angle), CAN_RADIUS * np.sin(angle), z])


def to_P(p_O, X_PO=X_PO_TRUE):
    return X_PO.multiply(np.asarray(p_O).T).T


def perturbed(X_PO, rpy=(0.04, -0.03, 0.05), xyz=(0.004, -0.003, 0.002)):
    return X_PO.multiply(RigidTransform(RollPitchYaw(*rpy), list(xyz)))


@pytest.fixture(scope="module")
def can():
    return cylinder_model()


@pytest.fixture(scope="module")
def ellipsoid():
    return ellipsoid_model()


def surface_points_of(model, picks):
    points, normals = model
    return points[picks], normals[picks]


# --- bad input -------------------------------------------------------------

def test_bad_inputs_raise_naming_the_argument(can):
    points, normals = can
    p_PC = to_P([side_point(0, 0.05), side_point(np.pi, 0.05)])
    X = X_PO_TRUE
    bad = [
        (dict(p_PC=p_PC[:1]), "p_PC"),  # fewer than 2 contacts
        (dict(p_PC=np.vstack([p_PC, [np.nan, 0, 0]])), "p_PC"),
        (dict(p_PC=p_PC[:, :2]), "p_PC"),
        (dict(model_points_O=np.vstack([points, [np.inf, 0, 0]])), "model_points_O"),
        (dict(model_points_O=np.zeros((0, 3))), "model_points_O"),
        (dict(model_points_O=points[:5]), "model_points_O"),
        (dict(model_points_O=np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 3.0])),
         "model_points_O"),  # collinear
        (dict(X_PO_init=np.eye(4)), "X_PO_init"),
        (dict(n_PC=np.ones((2, 3))), "n_PC"),  # not unit
        (dict(n_PC=np.array([[1.0, 0, 0]])), "n_PC"),  # one row for two contacts
        (dict(normals_O=normals * 1.01), "normals_O"),
        (dict(normals_O=normals[:-1]), "normals_O"),
        (dict(method="newton"), "method"),
        (dict(options={"tolerance": 1e-3}), "options"),
        (dict(obstacles_P=np.array([[0.0, np.nan, 0.0]])), "obstacles_P"),
    ]
    for change, name in bad:
        kwargs = dict(model_points_O=points, p_PC=p_PC, X_PO_init=X, normals_O=normals)
        kwargs.update(change)
        with pytest.raises(ValueError, match=name):
            rectify_pose(kwargs.pop("model_points_O"), kwargs.pop("p_PC"),
                         kwargs.pop("X_PO_init"), **kwargs)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="tolerance"):
        RectifierOptions(tolerance=-1.0)
    with pytest.raises(ValueError, match="robust_loss"):
        RectifierOptions(robust_loss="tukey")
    with pytest.raises(ValueError, match="max_iterations"):
        RectifierOptions(max_iterations=0)


# --- accuracy ----------------------------------------------------------------

@pytest.mark.parametrize("method, tolerance_m", [("fast", 0.5e-3), ("paper", 4e-3)])
def test_recovers_a_known_transform(ellipsoid, method, tolerance_m):
    picks = np.random.default_rng(1).choice(len(ellipsoid[0]), 8, replace=False)
    p_O, _ = surface_points_of(ellipsoid, picks)
    X_init = perturbed(X_PO_TRUE, rpy=(0.1, -0.08, 0.12), xyz=(0.008, -0.006, 0.005))
    fit = rectify_pose(ellipsoid[0], to_P(p_O), X_init, method=method,
                       normals_O=ellipsoid[1])
    assert isinstance(fit, PoseFit)
    assert fit.converged, fit.status
    assert fit.history.shape == (fit.iterations + 1, 8)
    assert np.max(fit.distances) <= RectifierOptions().tolerance
    error = X_PO_TRUE.inverse().multiply(fit.X_PO)
    # Points of the model move by less than tolerance_m.
    moved = error.multiply(ellipsoid[0][::50].T).T - ellipsoid[0][::50]
    assert np.max(np.linalg.norm(moved, axis=1)) < tolerance_m
    # The initial error was much larger.
    start = X_PO_TRUE.inverse().multiply(X_init)
    moved0 = start.multiply(ellipsoid[0][::50].T).T - ellipsoid[0][::50]
    assert np.max(np.linalg.norm(moved0, axis=1)) > 12e-3
    if method == "fast":
        assert len(fit.unobservable) == 0


def test_paper_method_reaches_its_tolerance_on_a_can(can):
    """The paper's simulation: four contacts on a can, a few mm off."""
    p_O = [side_point(np.pi, 0.06), side_point(-0.3, 0.035), side_point(0.0, 0.06),
           side_point(0.3, 0.085)]
    rng = np.random.default_rng(2)
    p_PC = to_P(p_O) + rng.normal(0, 0.27e-3, (4, 3))
    X_init = perturbed(X_PO_TRUE, rpy=(0.1, -0.08, 0.1), xyz=(0.006, -0.005, 0.003))
    fit = rectify_pose(can[0], p_PC, X_init, method="paper", normals_O=can[1])
    assert np.max(fit.history[0]) > 4e-3
    assert fit.converged, fit.status
    assert fit.iterations <= 40
    assert np.max(fit.distances) <= 2.5e-3
    assert fit.time_regions_s > 0 and fit.time_iterations_s > 0


def test_invariant_to_moving_the_whole_problem(can):
    p_O = [side_point(np.pi, 0.06), side_point(-0.3, 0.035), side_point(0.0, 0.06),
           side_point(0.3, 0.085)]
    p_PC = to_P(p_O) + np.random.default_rng(3).normal(0, 0.27e-3, (4, 3))
    X_init = perturbed(X_PO_TRUE)
    Y = RigidTransform(RollPitchYaw(1.0, -0.5, 2.0), [0.3, -0.2, 0.1])
    for method in ("fast", "paper"):
        fit = rectify_pose(can[0], p_PC, X_init, method=method, normals_O=can[1])
        moved = rectify_pose(can[0], Y.multiply(p_PC.T).T, Y.multiply(X_init),
                             method=method, normals_O=can[1])
        expected = Y.multiply(fit.X_PO)
        assert np.allclose(moved.X_PO.GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-7)
        np.testing.assert_allclose(moved.distances, fit.distances, atol=1e-8)


def _in_span(twist, directions, radius):
    """Whether a unit twist [w, v] lies in the span of ``directions``."""
    scale = np.array([radius] * 3 + [1.0] * 3)
    basis = np.linalg.qr((directions * scale).T)[0]
    t = twist * scale
    t = t / np.linalg.norm(t)
    # The nearest samples' normals are not exactly radial, so the free
    # subspace is tilted a little from the ideal one.
    return np.linalg.norm(t - basis @ (basis.T @ t)) < 0.05


def test_two_contacts_converge_and_report_what_they_leave_free(can):
    p_O = [side_point(0.0, 0.06), side_point(np.pi, 0.06)]
    X_init = perturbed(X_PO_TRUE, rpy=(0, 0, 0), xyz=(0.003, 0, 0))
    for method in ("fast", "paper"):
        fit = rectify_pose(can[0], to_P(p_O), X_init, method=method, normals_O=can[1])
        assert fit.converged, fit.status
        assert fit.unobservable.shape[1] == 6 and len(fit.unobservable) >= 1
        radius = model_index(can[0], can[1]).radius
        # Rotation about the can's axis and sliding along it are free.
        assert _in_span(np.array([0, 0, 1.0, 0, 0, 0]), fit.unobservable, radius)
        assert _in_span(np.array([0, 0, 0, 0, 0, 1.0]), fit.unobservable, radius)
    # "fast" keeps the initial estimate along the free directions: the can
    # is not slid along its axis (beyond the drift of re-linearising).
    fit = rectify_pose(can[0], to_P(p_O), X_init, normals_O=can[1])
    slide = (X_init.inverse().multiply(fit.X_PO)).translation()[2]
    assert abs(slide) < 0.1e-3


def _axis_error(X_PO_fit):
    axis_fit = X_PO_fit.rotation().matrix()[:, 2]
    axis_true = X_PO_TRUE.rotation().matrix()[:, 2]
    return np.arccos(np.clip(axis_fit @ axis_true, -1, 1))


def test_contact_normals_reduce_the_error(can):
    """Two opposite contacts cannot see the can tilting about the line
    perpendicular to both them and the axis; the contact normals can."""
    p_O = np.array([side_point(0.0, 0.06), side_point(np.pi, 0.06)])
    outward_O = p_O.copy()
    outward_O[:, 2] = 0
    outward_O /= np.linalg.norm(outward_O, axis=1, keepdims=True)
    n_PC = -X_PO_TRUE.rotation().multiply(outward_O.T).T  # into the object
    # Tilt by 0.05 rad about O's y axis through the contacts' centre (the
    # distances change only to second order: 0.04 mm).
    tilt = 0.05
    c = np.array([0, 0, 0.06])
    R = RotationMatrix.MakeYRotation(tilt)
    X_init = X_PO_TRUE.multiply(RigidTransform(R, c - R.multiply(c)))
    without = rectify_pose(can[0], to_P(p_O), X_init, normals_O=can[1])
    with_normals = rectify_pose(can[0], to_P(p_O), X_init, normals_O=can[1], n_PC=n_PC)
    assert _axis_error(without.X_PO) > 0.5 * tilt
    assert _axis_error(with_normals.X_PO) < 0.1 * tilt
    assert with_normals.converged


def test_an_outlier_contact_does_not_wreck_fast(can):
    p_O = np.array([side_point(np.pi, 0.06), side_point(-0.4, 0.035),
                    side_point(0.1, 0.06), side_point(0.4, 0.085),
                    [0.01, 0.012, CAN_HEIGHT], [-0.012, -0.008, CAN_HEIGHT]])
    rng = np.random.default_rng(4)
    p_PC = to_P(p_O) + rng.normal(0, 0.27e-3, p_O.shape)
    # Contact 2 reads 8 mm off the surface, outwards.
    p_PC[2] += X_PO_TRUE.rotation().multiply(np.array([8e-3 * np.cos(0.1),
                                                       8e-3 * np.sin(0.1), 0.0]))
    X_init = perturbed(X_PO_TRUE)
    robust = rectify_pose(can[0], p_PC, X_init, normals_O=can[1])
    plain = rectify_pose(can[0], p_PC, X_init, normals_O=can[1],
                         options=RectifierOptions(robust_loss="none"))
    inliers = [0, 1, 3, 4, 5]
    assert np.max(robust.distances[inliers]) < 1e-3
    assert robust.distances[2] > 6e-3  # the outlier is left where it is
    assert not robust.converged and "2" in robust.status
    assert np.max(plain.distances[inliers]) > 2 * np.max(robust.distances[inliers])


def test_non_contact_fingertips_are_not_penetrated(can):
    """Contacts on the side leave sliding along the axis free; a fingertip
    sphere not in contact, just above the can's top, bounds it."""
    p_O = [side_point(np.pi, 0.06), side_point(-0.3, 0.035), side_point(0.0, 0.06),
           side_point(0.3, 0.085)]
    radius = 0.01
    centre_O = np.array([0.005, 0.0, CAN_HEIGHT + radius + 0.001])  # 1 mm clear
    obstacles_P = to_P([centre_O])
    X_init = perturbed(X_PO_TRUE, rpy=(0, 0, 0), xyz=(0.0, 0.0, 0.004))
    options = RectifierOptions(obstacle_radius=radius)

    def penetration(fit):
        c_O = fit.X_PO.inverse().multiply(obstacles_P.T).T[0]
        return radius - (c_O[2] - CAN_HEIGHT)

    free = rectify_pose(can[0], to_P(p_O), X_init, normals_O=can[1])
    bounded = rectify_pose(can[0], to_P(p_O), X_init, normals_O=can[1],
                           options=options, obstacles_P=obstacles_P)
    assert penetration(free) > 2.5e-3
    assert penetration(bounded) < 0.3e-3
    assert np.max(bounded.distances) < 0.5e-3
    assert bounded.converged, bounded.status


def test_model_index_is_cached_and_normals_are_estimated(can):
    points = can[0].copy()
    first = model_index(points)
    assert model_index(points) is first
    # Estimated normals agree with the true ones away from the rims.
    side = (points[:, 2] > 0.01) & (points[:, 2] < CAN_HEIGHT - 0.01)
    agreement = np.einsum("ij,ij->i", first.normals_O[side], can[1][side])
    assert np.mean(agreement > 0.95) > 0.97
    fit = rectify_pose(points, to_P([side_point(0, 0.05), side_point(np.pi, 0.05)]),
                       X_PO_TRUE)
    assert fit.converged


def _voxel_can(voxel: float = 1.25e-3):
    """A can's side sampled as an acquisition's voxel surface: the true
    surface's points snapped to voxel centres (steps of a voxel), with the
    true outward normals."""
    angle = np.linspace(0.0, 2.0 * np.pi, 900, endpoint=False)
    z = np.arange(0.02, 0.09, voxel / 2)
    a, h = np.meshgrid(angle, z)
    radial = np.stack([np.cos(a.ravel()), np.sin(a.ravel()), np.zeros(a.size)], 1)
    points = np.unique(np.round((0.033 * radial + np.c_[0 * h.ravel(), 0 * h.ravel(),
                                                        h.ravel()]) / voxel), axis=0) * voxel
    normals = points * [1.0, 1.0, 0.0]
    return points, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def test_normals_over_more_neighbours_average_out_voxel_steps():
    """estimate_normals over 80 neighbours (rectifier.normal_neighbours)
    turns a voxel surface's normals less than over 20 (the acquisition's),
    oriented like the normals it is given."""
    from fusion_systems.pose_fitting.model_index import estimate_normals

    points, truth = _voxel_can()
    errors = {k: np.degrees(np.arccos(np.clip(np.einsum(
        "ij,ij->i", estimate_normals(points, k, like=-truth), -truth), -1, 1)))
        for k in (20, 80)}
    # Every normal oriented like `like` (here inwards), none flipped.
    assert max(np.max(e) for e in errors.values()) < 90.0
    # Measured: median 1.4 deg against 4.4 deg.
    assert np.median(errors[80]) < 0.5 * np.median(errors[20]), {
        k: np.median(e) for k, e in errors.items()}


@pytest.mark.parametrize("kwargs, match", [
    ({"neighbours": 2}, "neighbours must be an int >= 3"),
    ({"neighbours": 20.0}, "neighbours must be an int >= 3"),
    ({"like": np.ones((3, 3))}, "like")])
def test_estimate_normals_refuses_bad_arguments(can, kwargs, match):
    from fusion_systems.pose_fitting.model_index import estimate_normals

    with pytest.raises(ValueError, match=match):
        estimate_normals(can[0], **kwargs)


# --- curvature of the contact-normal term ------------------------------------

def test_shape_operators_are_zero_on_a_box_and_one_over_r_around_a_can(can):
    box = box_model()
    S_box = model_index(*box).shape_operators_O
    # Every sample, edges included: a crease is not read as curvature.
    assert np.max(np.abs(S_box)) < 1e-6
    index = model_index(*can)
    side = (can[0][:, 2] > 0.005) & (can[0][:, 2] < CAN_HEIGHT - 0.005)
    S = index.shape_operators_O[side]
    radial = can[1][side]
    around = np.cross([0.0, 0.0, 1.0], radial)
    curvature = np.einsum("ni,nij,nj->n", around, S, around)
    np.testing.assert_allclose(np.median(curvature), 1 / CAN_RADIUS, rtol=0.01)
    assert np.percentile(np.abs(curvature * CAN_RADIUS - 1), 95) < 0.05
    # No curvature along the axis, and S m = 0.
    assert np.percentile(np.linalg.norm(S[:, :, 2], axis=1), 95) < 0.5
    assert np.max(np.abs(np.einsum("nij,nj->ni", S, radial))) < 1e-9


def test_normal_rows_match_finite_differences_on_a_can(can):
    """The contact-normal rows are the derivative of m x n as the contacts
    slide over the (exact) cylinder and their normals turn."""
    index = model_index(*can)
    p = np.array([side_point(0.4, 0.05), side_point(2.0, 0.07)])
    n = -np.array([[np.cos(0.5), np.sin(0.5), 0.1], [np.cos(2.2), np.sin(2.2), -0.2]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)

    def residual(twist):
        angle = np.linalg.norm(twist[:3])
        R = (RotationMatrix(AngleAxis(angle, twist[:3] / angle)) if angle > 0
             else RotationMatrix())
        p_moved = R.multiply(p.T).T + twist[3:]
        m = p_moved * [1, 1, 0]
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        return np.cross(m, R.multiply(n.T).T).reshape(-1)

    i, s, m = index.nearest(p)
    J = normal_rows(m, n, s, index.shape_operators_O[i])
    h = 1e-6
    J_numeric = np.stack([(residual(h * e) - residual(-h * e)) / (2 * h)
                          for e in np.eye(6)], axis=1)
    # Rotation columns per radian, translation columns per metre (~1 / r).
    assert np.max(np.abs(J - J_numeric)[:, :3]) < 0.02
    assert np.max(np.abs(J - J_numeric)[:, 3:]) < 0.02 / CAN_RADIUS
    # Without the curvature (m held fixed) they would be far off.
    assert np.max(np.abs(J_numeric[:, 3:])) > 0.5 / CAN_RADIUS


def test_contact_normals_leave_a_cans_axial_rotation_free():
    """With contact normals, rotating a can about its own axis is still a
    symmetry: it is reported free and the fit does not turn the can."""
    points_O, normals_O = object_surface_points("can")
    az, h = np.radians([180, -25, 0, 25]), [0.06, 0.03, 0.06, 0.09]
    p_OC = np.c_[0.033 * np.cos(az), 0.033 * np.sin(az), h]
    n_OC = -np.c_[np.cos(az), np.sin(az), 0 * az]  # into the object
    X = RigidTransform(RollPitchYaw(0, 0, 0.3), [0, 0, 0])
    fit = rectify_pose(points_O, X.multiply(p_OC.T).T, X, normals_O=normals_O,
                       n_PC=X.rotation().multiply(n_OC.T).T)
    assert fit.converged, fit.status
    assert len(fit.unobservable) == 2
    radius = model_index(points_O, normals_O).radius
    assert _in_span(np.array([0, 0, 1.0, 0, 0, 0]), fit.unobservable, radius)
    assert _in_span(np.array([0, 0, 0, 0, 0, 1.0]), fit.unobservable, radius)
    # The data cannot see the turn: the initial estimate is kept.
    turn = X.inverse().multiply(fit.X_PO).rotation().ToAngleAxis().angle()
    assert turn < 1e-3
