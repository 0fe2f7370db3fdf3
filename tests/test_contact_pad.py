"""The compliant-pad model of the contact localiser (contact_sensing/pad.py)."""

import numpy as np
import pytest

from fusion_systems.contact_sensing.localisation import localise_contacts
from fusion_systems.contact_sensing.pad import localise_contacts_on_pad, pad_depth
from fusion_systems.contact_sensing.surfaces import Ellipsoid, Sphere

R = 0.0095  # the hand's tip radius, m
E = 5.93e5  # Dragon Skin 30, Pa


def _pad_force(d):
    """The normal force of the hydroelastic sphere pressed d deep by a flat
    surface: the pressure E (1 - r / R) integrated over the patch (a disc),
    numerically, as a check of the closed form pad_depth inverts."""
    rho = np.linspace(0.0, np.sqrt(2 * R * d - d * d), 20001)
    pressure = E * (1.0 - np.sqrt(rho ** 2 + (R - d) ** 2) / R)
    integrand = pressure * 2 * np.pi * rho
    return float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(rho)))


def test_depth_inverts_the_pad_force_and_grows_with_it():
    forces = np.array([0.5, 2.0, 5.0, 10.0, 20.0])
    depths = pad_depth(forces, R, E)
    assert np.all(np.diff(depths) > 0)
    for f, d in zip(forces, depths):
        assert _pad_force(d) == pytest.approx(f, rel=1e-3)
    # Small depths: Drake's hydroelastic estimate f = (E / R) V, with the
    # sphere-half-space overlap V = pi R d^2 (hydroelastic parameters guide).
    assert pad_depth(0.05, R, E) == pytest.approx(np.sqrt(0.05 / (np.pi * E)), rel=0.01)
    assert pad_depth(0.0, R, E) == 0.0 and pad_depth(-1.0, R, E) == 0.0
    assert pad_depth(1e6, R, E) == pytest.approx(R)


def test_a_pressed_pad_puts_the_contact_inside_the_undeformed_tip():
    """A 5 N push along -x at the tip's +x pole, with a 1 N tangential
    force: the rigid model puts the contact on the undeformed sphere, the pad
    model the pad's depth deeper, on the same line of action."""
    sphere = Sphere(R, (0.005, 0.0, 0.0))
    p_SC_true = np.array([0.005 + R - pad_depth(5.0, R, E), 0.0, 0.0])
    f = np.array([-5.0, 1.0, 0.0])
    wrench = np.concatenate([np.cross(p_SC_true, f), f])[None]
    rigid = localise_contacts(wrench, sphere)
    pad = localise_contacts_on_pad(wrench, sphere, E)
    assert pad.valid[0] and rigid.valid[0]
    assert np.linalg.norm(rigid.p_SC[0] - p_SC_true) > 1.5e-3
    np.testing.assert_allclose(pad.p_SC[0], p_SC_true, atol=2e-5)


def test_a_force_beyond_what_the_pad_holds_is_refused_not_raised():
    """Past pi E R^2 / 3 (56 N here) the pad model would press through the
    whole pad: that contact is not valid and says why, the others stand."""
    sphere = Sphere(R)
    push = np.array([-200.0, 0.0, 0.0]), np.array([-5.0, 1.0, 0.0])
    p_SC = np.array([R, 0.0, 0.0])
    wrenches = np.array([np.concatenate([np.cross(p_SC, f), f]) for f in push])
    estimates = localise_contacts_on_pad(wrenches, sphere, E)
    assert list(estimates.valid) == [False, True]
    assert "through the whole pad" in estimates.reason[0]
    assert np.all(np.isfinite(estimates.p_SC)) and not estimates.n_S[0].any()


def test_invalid_wrenches_stay_invalid_and_bad_input_is_named():
    sphere = Sphere(R)
    wrenches = np.array([[0, 0, 0, np.nan, 0, 0], [0, 0, 0, 0, 0, 0]], float)
    estimates = localise_contacts_on_pad(wrenches, sphere, E, min_force=0.2)
    assert not estimates.valid.any() and np.all(np.isfinite(estimates.p_SC))
    with pytest.raises(ValueError, match="modulus"):
        localise_contacts_on_pad(wrenches, sphere, 0.0)
    with pytest.raises(ValueError, match="Sphere"):
        localise_contacts_on_pad(wrenches, Ellipsoid((R, R, R)), E)
    with pytest.raises(ValueError, match="radius"):
        pad_depth(1.0, -R, E)


def test_the_localisers_pad_modulus_must_be_positive():
    from fusion_systems.contact_sensing.configs import ContactLocaliserConfig
    assert ContactLocaliserConfig(pad_modulus=E).pad_modulus == E
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="pad_modulus"):
            ContactLocaliserConfig(pad_modulus=bad)
