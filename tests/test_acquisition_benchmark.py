"""benchmarks/acquisition_error.py: where a one-view model is wrong; and
both model-error benchmarks' argument checks."""

import pytest

from conftest import load_module, needs_shared_data
from fusion_systems.paths import PROJECT_ROOT
from fusion_systems.vision.config import AcquisitionConfig

HELD_OUT = ("002_master_chef_can", "007_tuna_fish_can", "035_power_drill")

acquisition_error = load_module(PROJECT_ROOT / "benchmarks" / "acquisition_error.py",
                                "acquisition_error")


def test_the_can_model_is_wrong_where_the_camera_did_not_look():
    result = acquisition_error.run(["can"])
    row = result["objects"]["can"]
    assert not row["held_out"] and result["held_out_unseen_rms_median_mm"] is None
    # Measured: seen 0.59 mm RMS, unseen 0.94 mm; the seen samples' sigmas
    # (the depth noise at their range) tell their error: RMS / sigma 0.99.
    assert row["seen_rms_mm"] < 0.8 * row["unseen_rms_mm"]
    assert 0.7 < row["seen_rms_z"] < 1.5
    assert 0.2 < row["seen_fraction"] < 0.45
    # Its normals are far from the true surface's (10.9 deg RMS measured),
    # seen or not: what rectifier.model_normal_errors weighs the contact
    # normals by (AcquisitionConfig.normal_sigma_deg, 21.3 deg on the
    # objects the sweeps do not simulate), not the sensor's 2.4 deg.
    assert 5.0 < row["seen_normal_rms_deg"] and 5.0 < row["unseen_normal_rms_deg"]
    assert "| can | no |" in acquisition_error.table(result)


@needs_shared_data
def test_the_normal_error_in_use_is_the_held_out_objects_measured_one():
    result = acquisition_error.run(list(HELD_OUT))
    assert result["held_out_normal_rms_median_deg"] == pytest.approx(
        AcquisitionConfig().normal_sigma_deg, abs=0.1)
    assert result["held_out_unseen_rms_median_mm"] == pytest.approx(
        1e3 * AcquisitionConfig().unseen_sigma_m, abs=0.1)


@needs_shared_data
def test_the_fits_normal_neighbours_are_the_held_out_objects_best():
    """rectifier.normal_neighbours' 80 is the K whose re-estimated normals
    lie nearest the true surface's on the objects the sweeps do not
    simulate (the held-out objects' median of their median angle error:
    measured 8.39 deg at 80, 10.56 deg for the models' own, 8.5-8.6 deg at
    60 and 120)."""
    medians = {k: acquisition_error.run(list(HELD_OUT), normal_neighbours=k)[
        "held_out_normal_median_median_deg"] for k in (0, 60, 80, 120)}
    assert medians[80] == min(medians.values()), medians
    assert medians[80] < medians[0] - 1.5, medians


@pytest.mark.parametrize("name, argv", [
    ("acquisition_error", ["--objects", "mug"]),
    ("acquisition_error", ["--views", "0"]),
    ("acquisition_error", ["--normal-neighbours", "2"]),
    ("acquisition_error", ["--json", "/no/such/folder/x.json"]),
    ("acquired_model_fit", ["--objects", "mug"]),
    ("acquired_model_fit", ["--trials", "0"]),
    ("acquired_model_fit", ["--json", "/no/such/folder/x.json"])])
def test_bad_arguments_are_one_line_and_status_2(name, argv, capsys):
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / f"{name}.py", name)
    with pytest.raises(SystemExit) as exit_info:
        benchmark.main(argv)
    assert exit_info.value.code == 2
    assert argv[0] in capsys.readouterr().err
