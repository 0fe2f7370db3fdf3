"""Intrinsic contact sensing on spheres and ellipsoids, and its noise model."""

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce

from fusion_systems.contact_sensing import (Ellipsoid, FingertipSensorConfig, Sphere,
                                            localise_contact, localise_contacts)
from fusion_systems.contact_sensing import localisation as loc
from fusion_systems.contact_sensing.noise import measure

SURFACES = [Sphere(0.0095, (0.005, -0.002, 0.001)),
            Ellipsoid((0.008, 0.011, 0.016), (0.0, 0.002, 0.012))]


def synthetic_contacts(surface, K, *, seed, mu=1.0, max_torsion=1e-3,
                       cone_fraction=0.95):
    """Random points on the surface, forces pressing in inside the cone,
    random torsion; returns (F_S (K, 6), p_SC, n_S, torsion)."""
    rng = np.random.default_rng(seed)
    axes = (np.full(3, surface.radius) if isinstance(surface, Sphere)
            else np.asarray(surface.semi_axes))
    u = rng.normal(size=(K, 3))
    r = axes * u / np.linalg.norm(u, axis=1)[:, None]
    n = r / axes**2
    n /= np.linalg.norm(n, axis=1)[:, None]
    t = rng.normal(size=(K, 3))
    t -= np.einsum("ij,ij->i", t, n)[:, None] * n
    t /= np.linalg.norm(t, axis=1)[:, None]
    f_n = rng.uniform(0.2, 20.0, K)
    f = (-f_n[:, None] * n
         + (f_n * rng.uniform(0, cone_fraction * mu, K))[:, None] * t)
    k = rng.uniform(-max_torsion, max_torsion, K)
    p = np.asarray(surface.center) + r
    return np.hstack([np.cross(p, f) + k[:, None] * n, f]), p, n, k


@pytest.mark.parametrize("surface", SURFACES, ids=["sphere", "ellipsoid"])
@pytest.mark.parametrize("max_torsion", [0.0, 2e-3])
def test_recovers_synthetic_contacts(surface, max_torsion):
    K = 100 if isinstance(surface, Sphere) else 25
    F_S, p, n, k = synthetic_contacts(surface, K, seed=1, max_torsion=max_torsion)
    est = localise_contacts(F_S, surface)
    assert est.valid.all(), set(est.reason)
    np.testing.assert_allclose(est.p_SC, p, atol=1e-9)
    np.testing.assert_allclose(est.n_S, n, atol=1e-7)
    np.testing.assert_allclose(est.torsion, k, atol=1e-9)
    single = localise_contact(SpatialForce(F_S[3]), surface)
    assert single.valid and single.reason == "ok"
    np.testing.assert_allclose(single.p_SC, p[3], atol=1e-9)


def test_single_and_vectorised_agree_and_accept_lists():
    surface = SURFACES[0]
    F_S, *_ = synthetic_contacts(surface, 5, seed=2)
    batch = localise_contacts([SpatialForce(F) for F in F_S], surface)
    for i, F in enumerate(F_S):
        one = localise_contact(list(F), surface)
        np.testing.assert_allclose(one.p_SC, batch.p_SC[i], atol=1e-15)
        assert batch[i].valid == one.valid


def test_recovery_degrades_gracefully_with_nano17_noise():
    """Sensor noise of the Nano17's size moves a 1 N contact by well under
    a millimetre."""
    surface = SURFACES[0]
    F_S, p, _, _ = synthetic_contacts(surface, 200, seed=3, max_torsion=0.0,
                                      cone_fraction=0.5)
    F_S[:, 3:] /= np.linalg.norm(F_S[:, 3:], axis=1)[:, None] / 1.0
    F_S[:, :3] = np.cross(p, F_S[:, 3:])
    noisy = measure(F_S, FingertipSensorConfig(), bias=np.zeros(6), drift=np.zeros(6),
                    rng=np.random.default_rng(0))
    est = localise_contacts(noisy, surface)
    err = np.linalg.norm(est.p_SC - p, axis=1)[est.valid]
    assert est.valid.mean() > 0.95
    assert 1e-6 < np.sqrt(np.mean(err**2)) < 0.5e-3


def test_negated_wrench_is_a_push_elsewhere():
    """A pulling force cannot be told from a push at the far side of a closed
    surface: the entry point of the reversed line of action is returned, and
    there the force presses in."""
    surface = Sphere(0.01)
    f = np.array([0.0, 0.0, -2.0])
    p = np.array([0.0, 0.0, 0.01])  # pushing down on the top
    est = localise_contact(-np.r_[np.cross(p, f), f], surface)
    assert est.valid
    np.testing.assert_allclose(est.p_SC, -p, atol=1e-12)
    assert est.n_S @ -f < 0


@pytest.mark.parametrize("surface", SURFACES, ids=["sphere", "ellipsoid"])
def test_bad_wrenches_are_invalid_never_nan(surface):
    c = np.asarray(surface.center)
    top = c + [0, 0, (surface.radius if isinstance(surface, Sphere)
                      else surface.semi_axes[2])]
    down = np.array([0.0, 0.0, -1.0])
    tangential = np.array([1.0, 0.0, -0.5])  # |f_t| = 2 f_n at the top
    miss = top + [0.0, 0.1, 0.0]  # a line of action far beside the tip
    cases = {
        loc.REASON_NOT_FINITE: [np.r_[np.nan, 0, 0, 0, 0, -1],
                                np.r_[0, 0, 0, 0, 0, np.inf]],
        loc.REASON_SMALL_FORCE: [np.zeros(6), np.r_[1e-3, 0, 0, 0, 0, 1e-9]],
        loc.REASON_FRICTION: [np.r_[np.cross(top, tangential), tangential]],
        loc.REASON_MISSES: [np.r_[np.cross(miss, down), down]],
    }
    for reason, wrenches in cases.items():
        est = localise_contacts(np.array(wrenches), surface)
        assert not est.valid.any(), reason
        assert est.reason == (reason,) * len(wrenches)
        for array in (est.p_SC, est.n_S, est.torsion):
            assert np.all(np.isfinite(array))
        np.testing.assert_array_equal(est.n_S, 0.0)
    one = localise_contact(np.r_[np.nan, 0, 0, 0, 0, -1], surface)
    assert not one.valid and one.reason == loc.REASON_NOT_FINITE


def test_min_force_and_friction_options():
    surface = Sphere(0.01)
    p = np.array([0.0, 0.0, 0.01])
    f = np.array([0.4, 0.0, -0.5])  # |f_t| / f_n = 0.8
    F = np.r_[np.cross(p, f), f]
    assert localise_contact(F, surface).valid
    assert localise_contact(F, surface, friction_coefficient=0.5).reason == loc.REASON_FRICTION
    assert localise_contact(F, surface, friction_coefficient=np.inf).valid
    assert localise_contact(F, surface, min_force=1.0).reason == loc.REASON_SMALL_FORCE


@pytest.mark.parametrize("call, argument", [
    (lambda: localise_contact(np.zeros(5), Sphere(0.01)), "F_S"),
    (lambda: localise_contact("wrench", Sphere(0.01)), "F_S"),
    (lambda: localise_contacts(np.zeros(6), Sphere(0.01)), "F_S"),
    (lambda: localise_contacts(np.zeros((3, 5)), Sphere(0.01)), "F_S"),
    (lambda: localise_contact(np.ones(6), 0.01), "surface"),
    (lambda: localise_contact(np.ones(6), Sphere(0.01), friction_coefficient=0), "friction_coefficient"),
    (lambda: localise_contact(np.ones(6), Sphere(0.01), friction_coefficient=np.nan), "friction_coefficient"),
    (lambda: localise_contact(np.ones(6), Sphere(0.01), min_force=-1), "min_force"),
])
def test_bad_arguments_raise_naming_them(call, argument):
    with pytest.raises(ValueError, match=argument):
        call()


def test_noise_model_quantises_and_is_seeded():
    config = FingertipSensorConfig()
    F = np.tile([1e-3, -2e-3, 5e-4, 0.3, -1.2, 2.0], (4, 1))
    a = measure(F, config, bias=np.zeros(6), drift=np.zeros(6), rng=np.random.default_rng(5))
    b = measure(F, config, bias=np.zeros(6), drift=np.zeros(6), rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    steps = np.r_[[config.torque_resolution] * 3, [config.force_resolution] * 3]
    np.testing.assert_allclose(a / steps, np.round(a / steps), atol=1e-9)
    assert 0 < np.abs(a - F).max() < 6 * config.force_resolution
    ideal = FingertipSensorConfig.noise_free()
    np.testing.assert_array_equal(
        measure(F, ideal, bias=np.zeros(6), drift=np.zeros(6), rng=np.random.default_rng(0)), F)
    with pytest.raises(ValueError, match="period"):
        FingertipSensorConfig(period=0)
    with pytest.raises(ValueError, match="force_noise_std"):
        FingertipSensorConfig(force_noise_std=-1)
