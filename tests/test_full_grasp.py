"""The paper's experiment end to end (slow tier; CI runs it): the hand grasps
the can that a miscalibrated camera sees, touch corrects the estimate, and
the can is placed upright at the target, judged on its true pose."""

import pytest

from fusion_systems.scenario import load_scenario
from fusion_systems.trial import run_trial


@pytest.mark.slow
def test_default_grasp_places_the_can_upright_at_the_target():
    scenario = load_scenario(scenario_name="Default")
    summary = run_trial(scenario, scenario_name="Default").summary
    assert summary["final_phase"] == "done", summary["controller_status"]
    assert summary["final_tilt_deg"] <= 10.0, summary
    assert summary["placement_error_mm"] <= 10.0, summary
    assert summary["success"], summary
    # Touch corrected the 3 cm / 2 degree calibration error.
    assert summary["rectifier"]["solves"] >= 1
    vision, fused = summary["vision_error"], summary["fused_error"]
    # Vision alone is off by a centimetre or more (the table prior already
    # fixes its height); the fused estimate meets the 2 mm ADD-S.
    assert vision["translation_mm"] >= 10.0, summary
    assert fused["add_s_mm"] <= 2.0, summary
    assert fused["add_s_mm"] < vision["add_s_mm"], summary
    assert fused["translation_mm"] < vision["translation_mm"], summary
