"""The contact-localisation benchmark runs end to end in its tiny mode."""

import importlib.util
import json
import sys

import pytest

from fusion_systems.paths import PROJECT_ROOT


@pytest.mark.slow
def test_tiny_benchmark_localises_the_can_grasp(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location(
        "contact_localisation_benchmark", PROJECT_ROOT / "benchmarks" / "contact_localisation.py")
    benchmark = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, benchmark)  # for its dataclasses
    spec.loader.exec_module(benchmark)
    out = tmp_path / "contacts.json"
    summary = benchmark.main(["--tiny", "--json", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(summary))
    for label in ("noise_free", "nano17"):
        stats = summary[label]
        assert stats["contacts"] >= 3, stats
        assert stats["missed"] == 0, stats
        # The paper's sensor: 0.266 mm; ours is simulated, so far better.
        assert stats["rms_error_mm"] < 0.3, stats
    assert summary["noise_free"]["rms_error_mm"] <= summary["nano17"]["rms_error_mm"]
    assert summary["max_force_error_N"] < 1e-3
    (grasp,) = summary["grasps"]
    assert grasp["object"] == "can" and len(grasp["mean_force_N"]) >= 3
