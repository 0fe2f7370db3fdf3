"""Tests of the rectifier's vision prior, posterior covariance and
hypotheses (rectify_pose(prior_covariance=...), PoseFit.covariance)."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from scipy.stats import chi2

from conftest import box_model
from fusion_systems.objects import object_surface_points
from fusion_systems.pose_fitting import (FREE_VARIANCE_M2, RectifierOptions,
                                         error_transform, model_index, pose_error,
                                         rectify_pose)

X_PO_TRUE = RigidTransform(RollPitchYaw(0.3, -0.2, 0.5), [0.01, -0.02, 0.10])
SIGMA_CONTACT = 0.27e-3  # m per axis, the paper's sensor RMS
AZIMUTHS, HEIGHTS = np.radians([180, -25, 0, 25]), [0.06, 0.03, 0.06, 0.09]


@pytest.fixture(scope="module")
def can():
    return object_surface_points("can")


def can_contacts():
    """Four side contacts on the can (in O): they leave its axial turn and
    slide free."""
    return np.c_[0.033 * np.cos(AZIMUTHS), 0.033 * np.sin(AZIMUTHS), HEIGHTS]


def prior(rotation_rms, translation_rms):
    return np.diag([rotation_rms**2 / 3] * 3 + [translation_rms**2 / 3] * 3)


def test_options_load_from_yaml_and_refuse_typos():
    options = yaml_load_typed(schema=RectifierOptions, data="{tolerance: 0.002}")
    assert options.tolerance == 0.002
    assert options.contact_sigma == pytest.approx(266e-6)
    with pytest.raises(RuntimeError, match="tolerence"):
        yaml_load_typed(schema=RectifierOptions, data="{tolerence: 0.002}")
    with pytest.raises(ValueError, match="contact_sigma"):
        RectifierOptions(contact_sigma=0.0)
    with pytest.raises(ValueError, match="hypotheses"):
        RectifierOptions(hypotheses=0)


def test_bad_prior_covariance_raises_naming_it(can):
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T
    good = prior(np.radians(4), 8e-3)
    asymmetric = good.copy()
    asymmetric[0, 3] = 1e-5
    indefinite = good.copy()
    indefinite[5, 5] = -1e-6
    nan = good.copy()
    nan[2, 2] = np.nan
    for bad in (np.eye(3), asymmetric, indefinite, nan, np.zeros((6, 6)), "big"):
        with pytest.raises(ValueError, match="prior_covariance"):
            rectify_pose(can[0], p_PC, X_PO_TRUE, normals_O=can[1], prior_covariance=bad)


def test_prior_pulls_toward_vision_along_a_free_direction(can):
    """The can's axial slide is free to the contacts: without a prior the fit
    keeps where it starts; with a tight prior on a vision pose slid 3 mm, the
    fit stays ~3 mm away, with a loose one the (uninformed) fit is kept."""
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T
    X_start = X_PO_TRUE.multiply(RigidTransform([0.0, 0.0, 3e-3]))
    for rms, expected in ((1e-4, 3e-3), (5e-2, 3e-3)):
        fit = rectify_pose(can[0], p_PC, X_start, normals_O=can[1],
                           prior_covariance=prior(np.radians(5), rms))
        slide = X_PO_TRUE.inverse().multiply(fit.X_PO).translation()[2]
        assert slide == pytest.approx(expected, abs=0.2e-3)
    # Vision 3 mm up the axis, the start 3 mm down from the truth: the prior
    # pulls the fit up to vision, where the contacts do not care.
    X_vision = X_PO_TRUE.multiply(RigidTransform([0.0, 0.0, 3e-3]))
    fit = rectify_pose(can[0], p_PC, X_vision, normals_O=can[1],
                       prior_covariance=prior(np.radians(5), 5e-3))
    assert X_vision.inverse().multiply(fit.X_PO).translation()[2] == pytest.approx(0, abs=0.2e-3)
    assert np.max(fit.distances) < 0.5e-3


def test_the_prior_mean_can_differ_from_the_start(can):
    """A tracking fit starts from the last one with the prior centred on
    the grasp's first fit (X_PO_prior): along the can's free axial slide it
    returns to that mean, where a prior centred on the start stays put."""
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T
    X_mean = X_PO_TRUE.multiply(RigidTransform([0.0, 0.0, 3e-3]))
    X_start = X_PO_TRUE.multiply(RigidTransform([0.0, 0.0, -4e-3]))
    covariance = prior(np.radians(5), 5e-3)
    centred = rectify_pose(can[0], p_PC, X_start, normals_O=can[1],
                           prior_covariance=covariance, X_PO_prior=X_mean)
    at_start = rectify_pose(can[0], p_PC, X_start, normals_O=can[1],
                            prior_covariance=covariance)

    def slide(fit):
        return X_PO_TRUE.inverse().multiply(fit.X_PO).translation()[2]

    assert slide(centred) == pytest.approx(3e-3, abs=0.2e-3)
    assert slide(at_start) == pytest.approx(-4e-3, abs=0.2e-3)
    assert np.max(centred.distances) < 0.5e-3
    with pytest.raises(ValueError, match="X_PO_prior"):
        rectify_pose(can[0], p_PC, X_start, normals_O=can[1],
                     prior_covariance=covariance, X_PO_prior="vision")


def test_a_tight_prior_keeps_the_initial_pose(can):
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T
    X_init = X_PO_TRUE.multiply(RigidTransform(RollPitchYaw(0.02, -0.01, 0.03),
                                               [2e-3, -1e-3, 1e-3]))
    tight = prior(np.radians(0.01), 1e-6)
    fit = rectify_pose(can[0], p_PC, X_init, normals_O=can[1], prior_covariance=tight)
    xi = pose_error(X_init, fit.X_PO)
    assert np.linalg.norm(xi[:3]) < 1e-4 and np.linalg.norm(xi[3:]) < 1e-5
    free = rectify_pose(can[0], p_PC, X_init, normals_O=can[1])
    assert np.max(free.distances) < 0.1e-3 < np.max(fit.distances)


def test_covariance_is_symmetric_psd_and_large_along_a_cans_axis(can):
    rng = np.random.default_rng(0)
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T + rng.normal(0, SIGMA_CONTACT, (4, 3))
    X_init = X_PO_TRUE.multiply(RigidTransform(RollPitchYaw(0.02, -0.01, 0.03),
                                               [2e-3, -1e-3, 1e-3]))
    Sigma = prior(np.radians(5), 8e-3)
    radius = model_index(*can).radius
    for prior_covariance in (None, Sigma):
        fit = rectify_pose(can[0], p_PC, X_init, normals_O=can[1],
                           prior_covariance=prior_covariance)
        C = fit.covariance
        assert C.shape == (6, 6)
        np.testing.assert_allclose(C, C.T, atol=1e-15)
        assert np.linalg.eigvalsh(C)[0] > 0
        axial_turn, axial_slide = C[2, 2], C[5, 5]
        # The two directions four side contacts see best (in (L w, v))
        # are known to < 0.5 mm.
        scale = np.array([radius] * 3 + [1.0] * 3)
        variances = np.linalg.eigvalsh(C * np.outer(scale, scale))
        assert np.all(variances[:2] < (0.5e-3) ** 2)
        # unobservable agrees: its directions carry the largest variances.
        assert len(fit.unobservable) >= 2
        for u in fit.unobservable * scale:
            u = u / np.linalg.norm(u)
            variance = u @ (C * np.outer(scale, scale)) @ u
            if prior_covariance is None:
                assert variance > 100 * variances[1]
            else:
                # What the contacts leave (nearly) free, the prior keeps:
                # about its own variance there (the threshold of
                # unobservable lets the contacts add up to ~20 % of the
                # prior's information along a weakly seen direction).
                assert variance > 0.5 * u @ (Sigma * np.outer(scale, scale)) @ u
        if prior_covariance is None:
            # The documented free variance, 1 m^2 in (L w, v).
            assert axial_turn == pytest.approx(FREE_VARIANCE_M2 / radius**2, rel=0.05)
            assert axial_slide == pytest.approx(FREE_VARIANCE_M2, rel=0.05)
        else:
            # Along the free directions the posterior is the prior.
            assert axial_turn == pytest.approx(Sigma[2, 2], rel=0.1)
            assert axial_slide == pytest.approx(Sigma[5, 5], rel=0.1)


def test_covariance_covers_the_true_error_on_a_seeded_batch(can):
    """20 seeded trials on the can with the truth drawn from the prior: the
    true error lies inside the 95 % ellipsoid in most of them. Binomial(20,
    0.95) falls below 15 with probability ~0.3 %; a covariance a few times
    too small (the contacts' information counted 3x) would cover ~60 %."""
    Sigma = prior(np.radians(4), 8e-3)
    rng = np.random.default_rng(1)
    inside = 0
    for _ in range(20):
        p_PC = X_PO_TRUE.multiply(can_contacts().T).T + rng.normal(0, 0.266e-3, (4, 3))
        xi = np.linalg.cholesky(Sigma) @ rng.standard_normal(6)
        X_init = X_PO_TRUE.multiply(error_transform(xi).inverse())
        fit = rectify_pose(can[0], p_PC, X_init, normals_O=can[1], prior_covariance=Sigma)
        e = pose_error(fit.X_PO, X_PO_TRUE)
        inside += e @ np.linalg.solve(fit.covariance, e) <= chi2.ppf(0.95, 6)
    assert inside >= 15


def test_hypotheses_recover_a_large_initial_error_on_a_box():
    """A 5 cm / 20 degree start: the fit (with hypotheses drawn from the
    prior when needed) succeeds as the benchmark's large_error case counts
    success (contacts on the surface, ADD below the initial), reproducibly."""
    points, normals = box_model()
    # Five contacts spread over the box (farthest-point picks).
    picks = [0]
    for _ in range(4):
        picks.append(int(np.argmax(np.min(np.linalg.norm(
            points[:, None] - points[picks][None], axis=2), axis=1))))
    p_OC = points[picks]
    p_PC = X_PO_TRUE.multiply(p_OC.T).T
    n_PC = -X_PO_TRUE.rotation().multiply(normals[picks].T).T
    Sigma = prior(np.radians(20), 50e-3)
    X_init = X_PO_TRUE.multiply(RigidTransform(RollPitchYaw(0.2, -0.15, 0.2),
                                               [0.03, -0.03, 0.02]).inverse())
    fits = [rectify_pose(points, p_PC, X_init, normals_O=normals, n_PC=n_PC,
                         prior_covariance=Sigma) for _ in range(2)]
    fit = fits[0]
    assert np.max(fit.distances) < 1e-3, fit.status
    def add(X_PO):
        X = X_PO.inverse().multiply(X_PO_TRUE)
        return np.mean(np.linalg.norm(X.multiply(points[::20].T).T - points[::20], axis=1))

    assert add(fit.X_PO) < 0.5 * add(X_init)
    e0, e = pose_error(X_init, X_PO_TRUE), pose_error(fit.X_PO, X_PO_TRUE)
    assert np.linalg.norm(e[:3]) < 0.25 * np.linalg.norm(e0[:3])
    assert fit.hypotheses >= 1
    np.testing.assert_array_equal(fits[1].X_PO.GetAsMatrix4(), fit.X_PO.GetAsMatrix4())


def test_standing_on_the_support_fixes_height_and_tilt_only():
    """Conditioned on the support (height 0.5 mm, tilt 0.5 deg), a wide
    vision covariance shrinks along z of W and the tilts, and keeps the
    heading and the horizontal position it had."""
    from fusion_systems.pose_fitting import support_conditioned
    wide = prior(np.radians(10), 0.05)
    R_WO = RollPitchYaw(0.0, 0.0, 0.7).ToRotationMatrix().matrix()
    conditioned = support_conditioned(wide, R_WO, 5e-4, np.radians(0.5))
    assert np.all(np.linalg.eigvalsh(conditioned) > 0)
    # An upright object: O's z is W's, so the tilts are w_x, w_y of O.
    for i, sigma in ((0, np.radians(0.5)), (1, np.radians(0.5)), (5, 5e-4)):
        assert np.sqrt(conditioned[i, i]) < 1.01 * sigma
    for i in (2, 3, 4):
        assert conditioned[i, i] == pytest.approx(wide[i, i])


def test_a_contact_where_the_model_was_never_seen_misleads_the_fit_less(can):
    """The model's far side (x < -1 cm) is a guess (sigmas 5 mm there, 0.5 mm
    where it was seen) and the true object is 3 mm wider there: with the
    samples' own errors the fit stays on the three seen contacts; taken as
    exact, the guessed side pulls it 1.2 mm and 1.0 deg off."""
    contacts = can_contacts()
    contacts[0, :2] *= 0.036 / 0.033  # azimuth 180 deg: the far side
    p_PC = X_PO_TRUE.multiply(contacts.T).T
    sigmas = np.where(can[0][:, 0] < -0.01, 5e-3, 5e-4)
    covariance = prior(np.radians(5), 5e-3)
    errors = {}
    for name, model_sigmas in (("exact", None), ("own errors", sigmas)):
        fit = rectify_pose(can[0], p_PC, X_PO_TRUE, normals_O=can[1],
                           prior_covariance=covariance, model_sigmas_O=model_sigmas)
        error = X_PO_TRUE.inverse().multiply(fit.X_PO)
        errors[name] = (np.linalg.norm(error.translation()),
                        error.rotation().ToAngleAxis().angle())
    assert errors["own errors"][0] < 0.1e-3 and errors["own errors"][1] < np.radians(0.1)
    assert errors["exact"][0] > 0.5e-3
    with pytest.raises(ValueError, match="sigmas_O"):
        model_index(can[0], can[1], sigmas[:-1])
    with pytest.raises(ValueError, match="sigmas_O"):
        model_index(can[0], can[1], -sigmas)


@pytest.mark.parametrize("with_prior", [True, False])
def test_model_normal_error_keeps_wrong_normals_from_turning_the_fit(can, with_prior):
    """A camera-built model's normals are off by some 20 degrees (here: the
    can's side normals snapped to a 12-sided prism's faces). Taken as the
    surface's, the measured contact normals turn the can about its axis,
    which its side contacts cannot see, away from a correct start (and
    prior); with the model's normal error in the normal term's variance
    the fit stays near it (measured: 0.4 deg with the prior, 1.0 without,
    against 5.0 and 10.0)."""
    points, normals = can
    facet = np.radians(30.0)
    azimuth = np.arctan2(points[:, 1], points[:, 0]) - np.radians(10.0)
    snapped = np.round(azimuth / facet) * facet + np.radians(10.0)
    faceted = normals.copy()
    side = np.abs(normals[:, 2]) < 0.5
    faceted[side] = np.c_[np.cos(snapped), np.sin(snapped), np.zeros(len(points))][side]
    p_PC = X_PO_TRUE.multiply(can_contacts().T).T
    # Into the can, as the sensor measures them (here exactly).
    n_PC = -(X_PO_TRUE.rotation().matrix()
             @ np.c_[np.cos(AZIMUTHS), np.sin(AZIMUTHS), np.zeros(4)].T).T
    vision = np.diag([np.radians(2.0)**2] * 3 + [0.01**2] * 3)

    def axial_turn_deg(model_normal_sigma):
        fit = rectify_pose(points, p_PC, X_PO_TRUE, normals_O=faceted, n_PC=n_PC,
                           prior_covariance=vision if with_prior else None,
                           options=RectifierOptions(model_normal_sigma=model_normal_sigma))
        return abs(np.degrees(pose_error(X_PO_TRUE, fit.X_PO)[2]))

    assert axial_turn_deg(0.0) > 3.0
    assert axial_turn_deg(np.radians(21.3)) < (1.0 if with_prior else 1.5)
    with pytest.raises(ValueError, match="model_normal_sigma"):
        RectifierOptions(model_normal_sigma=-0.1)


def test_the_side_check_keeps_the_object_on_the_tips_side_of_its_contacts(can):
    """Three fingers in a line along one side of the can and no thumb (a
    close that missed with the thumb, as in `Sweep` seed 40). The normal
    term |m x n| is blind to its sign, so the can mirrored through the
    contacts (its axis two radii away, the contacts on its far side, the
    tips inside it) fits them exactly; a vision prior centred there keeps
    it. With contact_side_check the fit counts those contacts as on the
    wrong side, tries other starts (here the restart from the model's
    centroid) and ends with the can on the tips' side."""
    points, normals = can
    p_OC = np.c_[[0.033] * 3, [0.0] * 3, [0.03, 0.06, 0.09]]
    p_PC = X_PO_TRUE.multiply(p_OC.T).T
    # Into the can, out of the tips, as the sensor measures them.
    n_PC = -X_PO_TRUE.rotation().multiply(np.tile([[1.0], [0.0], [0.0]], 3)).T
    X_PO_mirror = X_PO_TRUE.multiply(RigidTransform([0.066, 0.0, 0.0]))
    vision = prior(np.radians(5.0), 0.05)

    def fit(check):
        return rectify_pose(points, p_PC, X_PO_mirror, normals_O=normals, n_PC=n_PC,
                            prior_covariance=vision,
                            options=RectifierOptions(contact_side_check=check))

    def axis_offset_mm(X_PO):  # the can's axis, in the true O's xy plane
        return 1e3 * np.linalg.norm(
            (X_PO_TRUE.inverse().multiply(X_PO.translation()))[:2])

    blind = fit(False)
    assert blind.converged and axis_offset_mm(blind.X_PO) > 60.0
    checked = fit(True)
    assert axis_offset_mm(checked.X_PO) < 3.0, checked.status
    assert checked.converged
    assert np.max(checked.distances) < 1e-3


def test_a_fit_left_with_tips_inside_the_object_is_not_converged(can):
    """With no hypothesis to try (one start, no prior) the side check cannot
    move the mirrored fit; it says so instead of reporting convergence."""
    points, normals = can
    p_OC = np.array([[0.033, 0.0, 0.03], [0.033, 0.0, 0.09], [-0.033, 0.0, 0.06]])
    n_O = -np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    X_PO = RigidTransform()
    fit = rectify_pose(points, p_OC, X_PO, normals_O=normals, n_PC=-n_O,
                       options=RectifierOptions(contact_side_check=True))
    assert not fit.converged
    assert "turned away from their tips" in fit.status
    assert not rectify_pose(points, p_OC, X_PO, normals_O=normals, n_PC=n_O,
                            options=RectifierOptions(contact_side_check=True)
                            ).status.count("turned away")
