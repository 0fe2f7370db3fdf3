"""benchmarks/fit_trace.py records every fit of a run and leaves the
rectifier as it found it."""

import pytest

from conftest import assert_one_line_error, load_module
from fusion_systems.paths import PROJECT_ROOT
import fusion_systems.systems.pose_rectifier as pose_rectifier


@pytest.mark.slow
def test_the_trace_holds_each_grasps_first_fit_and_its_refits():
    trace = load_module(PROJECT_ROOT / "benchmarks" / "fit_trace.py", "fit_trace")
    fit_pose = pose_rectifier.rectify_pose
    # Ideal's first close touches the can at about 4.7 s.
    summary, fits = trace.traced_trial(
        trace.run_scenario("Ideal", "", 0, None), "Ideal", duration=5.5)
    assert pose_rectifier.rectify_pose is fit_pose
    assert summary["rectifier"]["solves"] == len(fits) > 1
    assert not fits[0]["refit"] and fits[-1]["refit"]
    for fit in fits:
        assert fit["contacts"] >= 2 and fit["hypotheses"] >= 1
        assert fit["status"]
        # Ideal's vision is centimetres off, not metres.
        assert fit["translation_mm"] < 100.0


@pytest.mark.parametrize("argv, named", [
    (["--object", "nope"], "'nope'"),
    (["--scenario_name", "Nope"], "'Nope'"),
    (["--json", "/no/such/folder/trace.json"], "/no/such/folder"),
])
def test_bad_input_is_one_line_and_status_2_before_the_run(argv, named, capsys):
    trace = load_module(PROJECT_ROOT / "benchmarks" / "fit_trace.py", "fit_trace")
    assert_one_line_error(trace.main, argv, named, capsys)
