"""`fusion-sim run` and `fusion-sim sweep` end to end, at short durations."""

import json

import pytest

from fusion_systems.cli.sim import main, sweep_summary

SUMMARY_KEYS = {"scenario", "seed", "success", "placement_error_mm",
                "vision_error", "fused_error", "mean_contact_distance_mm",
                "rectifier", "sim_seconds", "wall_seconds"}
ERROR_KEYS = {"translation_mm", "rotation_deg", "add_s_mm"}


def test_run_writes_results(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--duration", "0.3",
                 "--scenario_text", "{random_seed: 2}"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "Default" and summary["seed"] == 2
    assert summary["sim_seconds"] == pytest.approx(0.3)
    # Not grasped yet: the fused estimate is the vision estimate, which the
    # 3 cm calibration error spoils.
    assert set(summary["vision_error"]) == ERROR_KEYS
    assert summary["fused_error"] == summary["vision_error"]
    assert summary["vision_error"]["translation_mm"] > 10
    assert summary["success"] is False
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert rows[0].startswith("time,true_x")
    assert len(rows) == 1 + 31
    for name in ("pose_errors.png", "diagram.dot", "diagram.png",
                 "recording.html", "scenario.yaml"):
        assert (out / name).stat().st_size > 0, name
    assert "rectifier" in (out / "diagram.dot").read_text()
    assert '"success": false' in capsys.readouterr().out


def test_run_rejects_a_bad_scenario(tmp_path):
    with pytest.raises(ValueError, match="colour"):
        main(["run", "--out", str(tmp_path),
              "--scenario_text", "{object: {colour: red}}"])


def test_sweep_summary_rates_and_medians():
    def trial(seed, fused, success, vision_mm, fused_mm):
        return {"seed": seed, "success": success,
                "rectifier": {"enabled": fused},
                "vision_error": {"add_s_mm": vision_mm},
                "fused_error": {"add_s_mm": fused_mm}}

    record = sweep_summary([
        trial(0, True, True, 12.0, 1.0), trial(0, False, False, 12.0, 12.0),
        trial(1, True, True, 20.0, 2.0), trial(1, False, True, 20.0, 20.0),
        trial(2, True, False, 15.0, 3.0), trial(2, False, False, 15.0, 15.0)])
    assert record["success_rate_fused"] == pytest.approx(2 / 3, abs=1e-3)
    assert record["success_rate_vision_only"] == pytest.approx(1 / 3, abs=1e-3)
    assert record["median_fused_add_s_mm"] == 2.0
    assert record["median_vision_add_s_mm"] == 15.0
    assert len(record["trials"]) == 6


def test_sweep_runs_trials_through_dask(tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "--trials", "1", "--out", str(out),
                 "--scenario_text", "{simulation_duration: 0.2}"]) == 0
    record = json.loads((out / "sweep.json").read_text())
    assert {"trials", "success_rate_fused", "success_rate_vision_only",
            "median_fused_add_s_mm", "median_vision_add_s_mm"} <= set(record)
    trials = record["trials"]
    assert [t["rectifier"]["enabled"] for t in trials] == [True, False]
    assert all("error" not in t for t in trials), trials
    assert all(t["seed"] == 0 and t["sim_seconds"] == pytest.approx(0.2)
               for t in trials)
    assert record["success_rate_fused"] == 0.0
    assert len((out / "trials.jsonl").read_text().splitlines()) == 2
