"""metrics.covariance_consistency tells a consistent covariance from an
overconfident one, and benchmarks/consistency.py scores a station's
streams with it."""

import numpy as np
import pytest
from scipy.stats import chi2

from conftest import assert_one_line_error, load_module
from fusion_systems.metrics import covariance_consistency
from fusion_systems.paths import PROJECT_ROOT
from fusion_systems.scenario import load_scenario


def _correlated_covariances(rng, n):
    """n random 6 x 6 covariances (rad and m scales, correlated)."""
    A = rng.normal(size=(n, 6, 6)) * np.array([0.02] * 3 + [0.003] * 3)
    return np.einsum("tij,tkj->tik", A, A) + 1e-8 * np.eye(6)


def _errors_drawn_from(rng, covariances):
    L = np.linalg.cholesky(covariances)
    return np.einsum("tij,tj->ti", L, rng.normal(size=covariances.shape[:2]))


def test_errors_drawn_from_their_covariances_are_consistent():
    rng = np.random.default_rng(0)
    C = _correlated_covariances(rng, 4000)
    scores = covariance_consistency(_errors_drawn_from(rng, C), C)
    assert scores["samples"] == 4000
    # 4000 draws: the median of chi^2(6) within 5 %, the 99 % share
    # within 0.5 % (its binomial sd is 0.16 %).
    assert scores["median_nees"] == pytest.approx(chi2.median(6), rel=0.05)
    assert scores["within_99_percent"] == pytest.approx(0.99, abs=0.005)
    for part in ("rotation", "translation"):
        assert scores[part]["median_nees"] == pytest.approx(chi2.median(3),
                                                            rel=0.07)
        assert scores[part]["within_99_percent"] == pytest.approx(0.99,
                                                                  abs=0.005)


def test_a_covariance_claiming_a_tenth_of_the_error_is_caught():
    rng = np.random.default_rng(1)
    C = _correlated_covariances(rng, 500)
    e = _errors_drawn_from(rng, C)
    # Rotation claimed 10x surer than it is: NEES 100x on that part.
    overconfident = C.copy()
    overconfident[:, :3, :] /= 10.0
    overconfident[:, :, :3] /= 10.0
    scores = covariance_consistency(e, overconfident)
    assert scores["rotation"]["median_nees"] > 50 * chi2.median(3)
    assert scores["rotation"]["within_99_percent"] < 0.5
    assert scores["translation"]["within_99_percent"] == pytest.approx(
        0.99, abs=0.02)


def test_non_finite_samples_are_left_out_and_shapes_checked():
    C = np.tile(np.eye(6), (3, 1, 1))
    e = np.zeros((3, 6))
    C[1, 0, 0] = np.nan
    e[2, 4] = np.inf
    assert covariance_consistency(e, C)["samples"] == 1
    assert covariance_consistency(e[1:], C[1:]) is None
    with pytest.raises(ValueError, match=r"errors must be \(T, 6\)"):
        covariance_consistency(np.zeros((3, 3)), C)
    with pytest.raises(ValueError, match=r"covariances \(T, 6, 6\)"):
        covariance_consistency(e, C[:2])


def _module():
    return load_module(PROJECT_ROOT / "benchmarks" / "consistency.py",
                       "consistency")


def test_the_benchmark_scores_each_stream_of_a_tracking_station():
    benchmark = _module()
    # The oracle world with the camera on, for half a second.
    samples, twist = benchmark.record(load_scenario(
        scenario_name="Ideal", scenario_text="{tracking: {enabled: true}}"),
        until=0.55)
    summary = benchmark.summarise(samples, twist)
    assert {"vision", "recognised_frames", "fused_filter",
            "vision_only_filter"} <= set(summary)
    assert summary["vision"]["samples"] >= 3
    # The exact can has an axis of revolution, so the turn is scored.
    turn = summary["fused_filter"]["turn_about_axis"]
    assert turn["median_sigma_deg"] > 0
    for scores in summary.values():
        assert 0.0 <= scores["within_99_percent"] <= 1.0
        # How long the errors last: a lag of the samples, or longer than
        # the half second.
        assert scores["correlation_s"] is None or scores["correlation_s"] > 0


@pytest.mark.parametrize("argv, named", [
    (["--scenario_name", "Nope"], "'Nope'"),
    (["--until", "0"], "--until"),
    (["--scenario_text", "{random_seed: 0}}"],
     "YAML syntax error in --scenario_text, line 1, column 17"),
    (["--json", "/no/such/folder/c.json"], "/no/such/folder"),
])
def test_bad_input_is_one_line_and_status_2_before_the_run(argv, named, capsys):
    assert_one_line_error(_module().main, argv, named, capsys)
