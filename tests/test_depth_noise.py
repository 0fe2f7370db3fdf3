import numpy as np
import pytest

from fusion_systems.vision.depth_noise import (DepthNoiseConfig, add_depth_noise,
                                               axial_sigma, silhouette_edges)

FOCAL = 589.0


@pytest.mark.parametrize("z, sigma", [(1.0, 1.6e-3), (5.0, 0.04)])
def test_axial_sigma_matches_khoshelham(z, sigma):
    config = DepthNoiseConfig(disparity_step=0.0, edge_dropout_probability=0.0)
    noisy = add_depth_noise(np.full((300, 300), z), focal_length=FOCAL,
                            config=config, rng=0)
    assert axial_sigma(z, config) == pytest.approx(sigma, rel=1e-9)
    assert np.std(noisy) == pytest.approx(sigma, rel=0.1)
    assert abs(np.mean(noisy) - z) < 0.1 * sigma


def test_depth_is_quantised_on_the_disparity_lattice():
    config = DepthNoiseConfig(edge_dropout_probability=0.0)
    noisy = add_depth_noise(np.full((100, 100), 1.0), focal_length=FOCAL,
                            config=config, rng=1)
    fb = FOCAL * config.baseline
    steps = fb / noisy.astype(float) / config.disparity_step
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    values = np.unique(noisy)
    assert 3 <= len(values) < 20
    # At 1 m a disparity step of 1/8 px is about 2.9 mm of depth.
    assert np.median(np.diff(values)) == pytest.approx(
        config.disparity_step / fb, rel=0.05)


def test_depth_is_dropped_at_silhouette_edges_only():
    depth = np.full((120, 160), 1.0)
    depth[40:80, 60:100] = 0.7  # an object in front of a wall
    config = DepthNoiseConfig(edge_dropout_probability=1.0, edge_width=2)
    noisy = add_depth_noise(depth, focal_length=FOCAL, config=config, rng=2)
    edges = silhouette_edges(depth, jump=config.edge_jump, width=2)
    assert np.all(noisy[edges] == 0.0)
    assert np.all(noisy[~edges] > 0.0)
    # The band lies on both sides of the 40 x 40 outline, 2 px each.
    assert 4 * 40 * 3 < edges.sum() < 4 * 44 * 4.5
    assert not edges[60, 80] and not edges[10, 10]
    half = add_depth_noise(depth, focal_length=FOCAL, rng=3,
                           config=DepthNoiseConfig(edge_dropout_probability=0.5))
    assert np.mean(half[edges] == 0.0) == pytest.approx(0.5, abs=0.1)


def test_seeded_and_missing_depth_kept():
    depth = np.full((50, 50), 0.8)
    depth[:5] = np.inf
    depth[-5:] = 0.0
    a = add_depth_noise(depth, focal_length=FOCAL, rng=7)
    b = add_depth_noise(depth, focal_length=FOCAL, rng=7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, add_depth_noise(depth, focal_length=FOCAL, rng=8))
    assert np.all(np.isinf(a[:5])) and np.all(a[-5:] == 0.0)
    assert a.dtype == np.float32


def test_bad_arguments():
    with pytest.raises(ValueError, match="edge_dropout_probability"):
        DepthNoiseConfig(edge_dropout_probability=1.5)
    with pytest.raises(ValueError, match="focal_length"):
        add_depth_noise(np.ones((4, 4)), focal_length=0.0)
    with pytest.raises(ValueError, match="depth"):
        add_depth_noise(np.ones(4), focal_length=FOCAL)
