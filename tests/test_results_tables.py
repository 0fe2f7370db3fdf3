"""benchmarks/results_tables.py prints README's tracking table from the
tracking scenarios' summaries, with the contact-only-fit runs beside them."""

import json

from conftest import load_module
from fusion_systems.paths import PROJECT_ROOT


def _tracking(median_mm, recovery_s):
    return {"median_translation_mm": median_mm, "max_translation_mm": 10.0,
            "median_rotation_deg": 4.0, "max_rotation_deg": 9.0,
            "recovery_s": recovery_s}


def _summary(fused_mm):
    return {"placement_error_mm": 4.2,
            "in_hand_motion": {"translation_mm": 2.4, "rotation_deg": 1.2},
            "tracking": {"fused": _tracking(fused_mm, 0.5),
                         "vision_only": _tracking(12.0, None),
                         "touch_only": _tracking(5.6, None)}}


def _write_run(results, name, summary):
    (results / name).mkdir()
    (results / name / "summary.json").write_text(json.dumps(summary))


def _printed_rows(capsys, prefix):
    return [line for line in capsys.readouterr().out.splitlines()
            if line.startswith(prefix)]


def test_tracking_table_puts_each_estimate_of_a_scenario_together(
        tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, fused in (("push", 4.6), ("push_contact_only_fits", 6.7)):
        _write_run(tmp_path, name, _summary(fused))
    tables.tracking_table(tmp_path)
    rows = _printed_rows(capsys, ("| push", "| |"))
    assert rows == [
        "| push (placed 4.2 mm) | 2.4 mm, 1.2° | fused (filter) | "
        "4.60 / 10.00 mm | 4.0 / 9.0° | 0.50 s |",
        "| | | fused, contact-only fits | 6.70 / 10.00 mm | 4.0 / 9.0° | 0.50 s |",
        "| | | vision only | 12.00 / 10.00 mm | 4.0 / 9.0° | never |",
        "| | | touch only (the rectifier) | 5.60 / 10.00 mm | 4.0 / 9.0° | never |"]


def test_seeds_table_puts_each_run_s_variants_on_one_row(tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, fused in (("push_seed1", 4.5), ("push_seed1_contact_only_fits",
                                              8.9),
                        ("push_seed1_re_anchor", 5.8),
                        ("push_seed1_palm_state", 3.3),
                        ("push_seed1_filter_drives", 6.1)):
        summary = _summary(fused)
        summary["success"] = name.endswith("drives")
        summary["re_anchors"] = {"fused": 2, "vision_only": 1}
        _write_run(tmp_path, name, summary)
    tables.seeds_table(tmp_path)
    rows = _printed_rows(capsys, "| push")
    assert rows == [
        "| push_seed1 | 2.4 mm, 1.2° | 4.50 / 10.0 mm, 4.0° | "
        "8.90 / 10.0 mm, 4.0° | 5.80 / 10.0 mm, 4.0° (2 re-anchors) | – | – | "
        "3.30 / 10.0 mm, 4.0° | "
        "12.00 / 10.0 mm, 4.0° | 12.00 / 10.0 mm, 4.0° (1 re-anchors) | – | – | "
        "12.00 / 10.0 mm, 4.0° | "
        "5.60 / 10.0 mm, 4.0° | 4.2 mm, miss / 4.2 mm, success |"]


def test_initiation_table_puts_a_run_s_four_variants_on_one_row(
        tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, fused in (("slip_arm_calibrated", 4.4),
                        ("slip_arm_calibrated_initiation", 2.2),
                        ("slip_arm_calibrated_initiation_full_window", 1.9)):
        _write_run(tmp_path, name, _summary(fused))
    tables.initiation_table(tmp_path)
    assert _printed_rows(capsys, "| slip") == [
        "| slip_arm_calibrated | 4.40 / 10.0 mm, 4.0° | 2.20 / 10.0 mm, 4.0° "
        "| – | 1.90 / 10.0 mm, 4.0° | " + " | ".join(
            ["12.00 / 10.0 mm, 4.0°"] * 2 + ["–", "12.00 / 10.0 mm, 4.0°"])
        + " |"]


def test_placement_table_puts_each_run_s_four_placements_on_one_row(
        tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, error in (("shove_seed1", 11.75),
                        ("shove_seed1_place_from_latest", 4.1),
                        ("shove_seed1_filter_drives", 68.3)):
        summary = _summary(4.0)
        summary.update(placement_error_mm=error, success=error <= 5.0,
                       final_phase="failed" if error > 50 else "done",
                       controller_status="transport: lost the object")
        _write_run(tmp_path, name, summary)
    tables.placement_table(tmp_path)
    rows = _printed_rows(capsys, "| shove")
    assert rows == [
        "| shove_seed1 | 2.4 mm, 1.2° | 11.75 mm, miss / 4.1 mm, success | "
        "failed (transport: lost the object) / – |"]


def _sweep_run(seed, fused, translation_mm, placed_mm):
    hold = {"fused": {"median_translation_mm": translation_mm},
            "vision": {"median_translation_mm": 20.0}}
    return {"seed": seed, "rectifier": {"enabled": fused}, "success": placed_mm <= 5,
            "placement_error_mm": placed_mm, "hold": hold, "hold_in_palm": hold}


def test_a_sweep_is_compared_on_the_seeds_another_completed(tmp_path, capsys):
    # The 50-trial sweep beside a shorter one with a setting changed: the
    # longer one's row is over the seeds both ran, each seed's two runs.
    from fusion_systems.sweep import TRIALS_FILE, append_trial

    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, seeds, translation in (("sweep", range(5), 5.0),
                                     ("sweep_arm_calibrated", range(2), 2.0)):
        (tmp_path / name).mkdir()
        for seed in seeds:
            for fused in (True, False):
                append_trial(tmp_path / name / TRIALS_FILE, _sweep_run(
                    seed, fused, translation + seed, 4.0 + 2 * seed))
    # Seed 2 of the short one ran fused only: not a completed seed.
    append_trial(tmp_path / "sweep_arm_calibrated" / TRIALS_FILE,
                 _sweep_run(2, True, 1.0, 1.0))
    for name in ("sweep", "sweep_arm_calibrated"):
        tables.sweep_table(tmp_path, name, name, seeds_of="sweep_arm_calibrated")
    out = capsys.readouterr().out
    assert "sweep (seeds 0-1, 2 trials):" in out
    assert "sweep_arm_calibrated (seeds 0-1, 2 trials):" in out
    rows = [line for line in out.splitlines() if line.startswith("| 2 |")]
    # Success: seed 0 placed 4 mm, seed 1 6 mm; medians 5.5 and 2.5 mm.
    assert rows[0].startswith("| 2 | 50 % | 50 % | 5.50 / 20.00 |")
    assert rows[1].startswith("| 2 | 50 % | 50 % | 2.50 / 20.00 |")


def test_arm_calibration_table_gives_each_seed_s_session_once(tmp_path, capsys):
    # A seed's fused and vision-only runs share one calibration session.
    from fusion_systems.sweep import TRIALS_FILE, append_trial

    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    (tmp_path / "sweep_arm_calibrated").mkdir()
    for seed, after in ((0, 0.5), (1, 1.5), (2, 0.7)):
        for fused in (True, False):
            run = _sweep_run(seed, fused, 2.0, 4.0)
            run["arm_calibration"] = {
                "status": "calibrated", "palm_error_before_mm": 4.0,
                "palm_error_after_mm": after, "palm_rotation_before_deg": 0.5,
                "palm_rotation_after_deg": 0.1}
            append_trial(tmp_path / "sweep_arm_calibrated" / TRIALS_FILE, run)
    tables.arm_calibration_table(tmp_path)
    rows = _printed_rows(capsys, "| ")
    assert len(rows) == 1 + 3 + 1  # header, one row per seed, the median
    assert rows[-1] == "| median | | 4.00 | 0.70 | 0.50 | 0.10 |"


def test_turn_table_gives_each_variant_a_row_with_its_placement(
        tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, fused, error in (
            ("push_arm_calibrated_initiation_full_window", 2.4, 4.2),
            ("push_arm_calibrated_initiation_full_window_revolution_features",
             1.9, 3.1)):
        summary = _summary(fused)
        summary.update(placement_error_mm=error, success=error <= 5.0,
                       final_phase="done")
        _write_run(tmp_path, name, summary)
    # A run made without any switch says nothing about them.
    _write_run(tmp_path, "slip_arm_calibrated_initiation_full_window",
               _summary(2.2))
    tables.turn_table(tmp_path)
    out = capsys.readouterr().out
    assert "| slip" not in out
    assert [line for line in out.splitlines() if line.startswith("| push")] == [
        "| push_arm_calibrated | both | 2.40 / 10.0 mm, 4.0° | "
        "12.00 / 10.0 mm, 4.0° | 5.60 / 10.0 mm, 4.0° | 9.0° | 0.50 s | "
        "4.2 mm, success |",
        "| push_arm_calibrated | + recognitions' depth blind to it | "
        "1.90 / 10.0 mm, 4.0° | 12.00 / 10.0 mm, 4.0° | 5.60 / 10.0 mm, 4.0° | "
        "9.0° | 0.50 s | 3.1 mm, success |"]


def test_palm_table_rows_follow_the_every_switch_run(tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    every = ("regrip_arm_calibrated_initiation_full_window_revolution"
             "_features_icp_tracks")
    for suffix, fused in (("", 1.8), ("_latest_palm_arm_encoders", 1.2)):
        summary = _summary(fused)
        summary.update(success=True, final_phase="done")
        _write_run(tmp_path, every + suffix, summary)
    # One variant alone has nothing to stand beside.
    _write_run(tmp_path, every.replace("regrip", "push") + "_latest_palm",
               _summary(1.6))
    tables.palm_table(tmp_path)
    out = capsys.readouterr().out
    assert "| push" not in out
    assert [line.split(" | ")[:3] for line in out.splitlines()
            if line.startswith("| regrip")] == [
        ["| regrip_arm_calibrated", "every turn switch", "1.80 / 10.0 mm, 4.0°"],
        ["| regrip_arm_calibrated", "+ both", "1.20 / 10.0 mm, 4.0°"]]


def test_held_error_table_has_a_row_per_run(tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    share = {"median": 1.5, "p90": 2.25}
    (tmp_path / "held_error_push.json").write_text(json.dumps({
        "world_mm": share, "palm_mm": share, "palm_step_mm": None,
        "in_palm_mm": share, "late_mm": share,
        "speed_mm_s": {"median": 41.2, "p90": 130.0}}))
    tables.held_error_table(tmp_path)
    assert _printed_rows(capsys, "| push") == [
        "| push | 1.50 / 2.25 | 1.50 / 2.25 | - | 1.50 / 2.25 | "
        "1.50 / 2.25 | 41 |"]


def test_vision_variants_table_puts_each_setting_of_a_condition_on_one_row(
        tmp_path, capsys):
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")

    def method(rate, t_mm, r_deg):
        return {"recognition_rate": rate, "median_translation_error_mm": t_mm,
                "median_rotation_error_deg": r_deg}

    for name, sift in (("vision.json", 0.0), ("vision_equalised.json", 0.4375)):
        (tmp_path / name).write_text(json.dumps({"conditions": {"lit": {
            "trials": 16, "methods": {"sift": method(sift, None, None),
                                      "combined": method(0.5, 2.06, 23.46)}}}}))
    tables.vision_variants_table(tmp_path)
    assert _printed_rows(capsys, "| lit") == [
        "| lit | 0% | 50% (2.1 mm, 23.5°) | 44% | 50% (2.1 mm, 23.5°) |"]
    # One run alone is no comparison.
    (tmp_path / "vision_equalised.json").unlink()
    tables.vision_variants_table(tmp_path)
    assert capsys.readouterr().out == ""


def test_vision_target_only_table_shows_every_runs_conditions(tmp_path, capsys):
    """A condition only a later run holds gets its row, "–" for the runs
    without it; each method's rate and errors and combined's wrong share."""
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")

    def methods(rate):
        M = {"recognition_rate": rate, "wrong_object_rate": 0.0625,
             "median_translation_error_mm": 1.63, "median_rotation_error_deg": 0.64}
        return {"trials": 16, "methods": {m: M for m in ("sift", "fpfh", "combined")}}

    (tmp_path / "vision_target_only.json").write_text(json.dumps(
        {"conditions": {"upright": methods(0.5)}}))
    (tmp_path / "vision_texture_check.json").write_text(json.dumps(
        {"conditions": {"upright": methods(0.5), "lying": methods(1.0)}}))
    tables.vision_target_only_table(tmp_path)
    cell = "100% (1.6 mm, 0.6°)"
    assert _printed_rows(capsys, "| lying") == [
        f"| lying | – | – | – | – | {cell} | {cell} | {cell} | 6% |"]
