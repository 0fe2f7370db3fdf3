"""The vision benchmark runs end to end in its tiny mode and writes the
issue's JSON schema."""

import importlib.util
import json
import math
import sys

from fusion_systems.paths import PROJECT_ROOT

CONDITION_KEYS = {"trials", "recognition_rate", "median_translation_error_mm",
                  "median_rotation_error_deg", "failure_rate", "median_time_ms"}


def test_tiny_benchmark_writes_the_schema(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location(
        "vision_benchmark", PROJECT_ROOT / "benchmarks" / "vision.py")
    benchmark = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, benchmark)
    spec.loader.exec_module(benchmark)
    out = tmp_path / "vision.json"
    summary = benchmark.main(["--tiny", "--json", str(out)])
    written = json.loads(out.read_text())
    assert set(written["conditions"]) == set(benchmark.CONDITIONS)
    for condition, stats in written["conditions"].items():
        assert CONDITION_KEYS <= set(stats), condition
        assert stats["trials"] == 2
        assert 0.0 <= stats["recognition_rate"] <= 1.0
        assert 0.0 <= stats["failure_rate"] <= 1.0
        assert stats["median_time_ms"] > 0
    assert written["calibration_error_mm"] < 5.0
    assert written["calibration_error_deg"] < 0.5
    calibrated = written["conditions"]["unoccluded_calibrated"]
    assert calibrated["recognition_rate"] == 1.0
    assert calibrated["median_translation_error_mm"] < 5.0
    # The injected 2 cm / 2 deg error shows in the pose.
    miscalibrated = written["conditions"]["unoccluded_miscalibrated"]
    assert miscalibrated["median_translation_error_mm"] > 10.0
    if "acquisition_chamfer_mm" in written:
        assert set(written["acquisition_chamfer_mm"]) == {"can"}
        assert math.isfinite(written["acquisition_chamfer_mm"]["can"])
    assert summary["objects"] == ["can"]
