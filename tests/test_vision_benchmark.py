"""The vision benchmark runs end to end in its tiny mode and writes the
issue's JSON schema: per condition its trials and, per method, the five
numbers; the miscalibrated condition is a run of its own."""

import json
import math

import pytest

from conftest import load_module
from fusion_systems.paths import PROJECT_ROOT

METHOD_KEYS = {"recognition_rate", "wrong_object_rate", "median_translation_error_mm",
               "median_rotation_error_deg", "median_time_ms"}


def test_tiny_benchmark_writes_the_schema(tmp_path, capsys):
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / "vision.py", "vision_benchmark")
    out = tmp_path / "vision.json"
    summary = benchmark.main(["--tiny", "--json", str(out)])
    written = json.loads(out.read_text())
    assert set(written) >= {"conditions", "calibration_error_mm",
                            "calibration_error_deg", "acquisition_chamfer_mm"}
    assert set(written["conditions"]) == set(benchmark.CONDITIONS)
    for condition, stats in written["conditions"].items():
        assert set(stats) == {"trials", "methods"}, condition
        assert stats["trials"] == 1
        assert set(stats["methods"]) == {"sift", "fpfh", "combined"}
        for method, m in stats["methods"].items():
            assert set(m) == METHOD_KEYS, (condition, method)
            assert 0.0 <= m["recognition_rate"] <= 1.0
            assert 0.0 <= m["wrong_object_rate"] <= 1.0 - m["recognition_rate"]
            assert m["median_time_ms"] > 0
            if m["recognition_rate"] > 0:
                assert math.isfinite(m["median_translation_error_mm"])
    assert written["calibration_error_mm"] < 5.0
    assert written["calibration_error_deg"] < 0.5
    # The can alone, upright: the combined method finds it and poses it.
    upright = written["conditions"]["upright"]["methods"]["combined"]
    assert upright["recognition_rate"] == 1.0
    assert upright["median_translation_error_mm"] < 10.0
    # Through the believed pose, off by 2 cm / 2 deg, the error shows.
    for m in written["conditions"]["miscalibrated"]["methods"].values():
        if m["recognition_rate"] > 0:
            assert m["median_translation_error_mm"] > 10.0
    assert set(written["acquisition_chamfer_mm"]) == {"can"}
    assert math.isfinite(written["acquisition_chamfer_mm"]["can"])
    assert summary["objects"] == ["can"]
    # README's table is printed from this JSON, a row per condition and method.
    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    capsys.readouterr()
    tables.vision_table(tmp_path)
    rows = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith("| ") and not line.startswith("| condition")]
    assert len(rows) == 3 * len(benchmark.CONDITIONS)
    assert rows[0].startswith("| upright | 1 | sift |")


def test_target_only_never_answers_with_a_distractor():
    """Searching for the target's model alone (the station's case), a
    cluttered frame's result is the target or wrong, never a distractor,
    where the whole database's search answers with distractors."""
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / "vision.py", "vision_benchmark")
    distractor_rates = {}
    for flags in ([], ["--target-only"]):
        summary = benchmark.main(["--conditions", "cluttered", "--trials", "4",
                                  *flags])
        assert summary["target_only"] is bool(flags)
        distractor_rates[bool(flags)] = [
            D["on_distractor_rate"]
            for D in summary["details"]["cluttered"]["methods"].values()]
    assert max(distractor_rates[False]) > 0.0
    assert max(distractor_rates[True]) == 0.0


def test_bad_arguments_are_named_before_any_work(tmp_path, capsys):
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / "vision.py", "vision_benchmark")
    for argv, named in (
            (["--json", str(tmp_path / "missing" / "vision.json")], "--json"),
            (["--recognition", "{equalise_brightnes: true}"], "equalise_brightnes"),
            (["--recognition", "{equalise_brightness: true}"], "equalise_brightness")):
        with pytest.raises(SystemExit):
            benchmark.main(argv)
        assert named in capsys.readouterr().err


def test_self_filter_takes_the_hand_and_leaves_the_object():
    """``--self-filter`` finds the hand-arm's pixels through the robot's own
    (imperfect) kinematic model and believed camera pose, scored on the
    label image: most of the hand's pixels that have a depth (the padding
    is 8 mm, the kinematic model's error at the fingertips about 5 mm) and
    almost none of the object it is about to grasp."""
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / "vision.py", "vision_benchmark")
    summary = benchmark.main(["--conditions", "hand_occluded", "--trials", "2",
                              "--objects", "can", "--target-only", "--self-filter"])
    assert summary["self_filter"] is True
    found = summary["details"]["hand_occluded"]["self_filter"]
    assert found["robot_found"] > 0.9
    assert found["target_taken"] < 0.02
