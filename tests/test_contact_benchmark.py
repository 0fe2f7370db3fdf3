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
    conditions = summary["conditions"]
    assert set(conditions) == set(benchmark.CONDITIONS) | set(benchmark.COMPLIANT_CONDITIONS)
    for label, stats in conditions.items():
        assert stats["contacts"] >= 3, (label, stats)
        assert stats["missed"] == 0, (label, stats)
    # The ideal chain through the robot's (exact) models: the simulated
    # sensor is far better than the paper's real one (0.266 mm).
    assert conditions["ideal"]["rms_error_mm"] < 0.05
    assert conditions["ideal"]["rms_error_mm"] <= conditions["nano17"]["rms_error_mm"]
    # The tip-surface model's 0.2 mm centre error shows at its size.
    assert 0.1 < conditions["fingertip_geometry"]["rms_error_mm"] < 0.35
    # Everything together is worse than the sensor's noise alone.
    assert conditions["all"]["rms_error_mm"] > 2 * conditions["nano17"]["rms_error_mm"]
    assert summary["paper_rms_error_mm"] == 0.266
    # The normals: exact on the ideal chain, a few degrees off where the
    # calibration matrix is wrong (2.3 deg RMS over the full benchmark).
    assert conditions["ideal"]["rms_normal_error_deg"] < 0.5
    assert (conditions["ft_calibration"]["rms_normal_error_deg"]
            > 3 * conditions["nano17"]["rms_normal_error_deg"])
    assert summary["max_force_error_N"] < 1e-3
    # Compliant tips: the weld reaction is the patch's resultant, and the
    # undeformed-sphere localisation is off by the pad's compression.
    assert summary["compliant_max_force_error_N"] < 1e-2
    assert conditions["compliant_tips"]["rms_error_mm"] > 0.3
    # The localiser's pad model (its believed modulus 20 % off) takes most
    # of the compression back out.
    assert (conditions["compliant_tips_pad_model"]["rms_error_mm"]
            < 0.5 * conditions["compliant_tips"]["rms_error_mm"])
    rigid, compliant = summary["grasps"]
    assert not rigid["compliant_tips"] and compliant["compliant_tips"]
    for grasp in (rigid, compliant):
        assert grasp["object"] == "can" and len(grasp["mean_force_N"]) >= 3
