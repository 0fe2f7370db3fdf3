"""benchmarks/filter_trace.py records what the tracking filter did with
each measurement, and refuses bad input before the run."""

import pytest

from conftest import assert_one_line_error, load_module
from fusion_systems.paths import PROJECT_ROOT
from fusion_systems.scenario import load_scenario


def _module():
    return load_module(PROJECT_ROOT / "benchmarks" / "filter_trace.py",
                       "filter_trace")


def test_the_trace_holds_the_camera_frames_the_filter_took_in():
    trace = _module()
    # The oracle world with the camera on: frames at 10 Hz from 0 s.
    records = trace.trace(load_scenario(
        scenario_name="Ideal", scenario_text="{tracking: {enabled: true}}"),
        until=0.55)
    summary = trace.summarise(records)
    assert summary["vision_fused"] >= 3, records
    assert summary["re_anchors"] == 0
    for record in records:
        assert record["status"] != "predicting"
        assert record["frame_source"] in ("recognition",
                                          "track from the estimate")
        assert record["turn_sigma_deg"] > 0
        # Ideal's vision is millimetres off, not centimetres.
        assert record["translation_error_mm"] < 20.0, record


@pytest.mark.parametrize("argv, named", [
    (["--scenario_name", "Nope"], "'Nope'"),
    (["--scenario_name", "Ideal"], "tracking enabled"),
    (["--until", "0"], "--until"),
    (["--json", "/no/such/folder/trace.json"], "/no/such/folder"),
])
def test_bad_input_is_one_line_and_status_2_before_the_run(argv, named, capsys):
    assert_one_line_error(_module().main, argv, named, capsys)
