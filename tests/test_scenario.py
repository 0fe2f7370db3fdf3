"""Loading scenarios: the named scenarios, overrides, seeded sampling and
clear errors for bad files."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from fusion_systems.objects import OBJECT_NAMES
from fusion_systems.pose_fitting import RectifierOptions
from fusion_systems.scenario import (DEFAULT_SCENARIO_FILE, Scenario,
                                     load_scenario, scenario_names)

YCB_SCENARIOS = ("YcbSoupCan", "YcbPottedMeatCan")


def test_file_holds_the_named_scenarios():
    names = scenario_names(DEFAULT_SCENARIO_FILE)
    for name in ("Defaults", "Default", "VisionOnly", "OneOfEverything",
                 "Sweep") + YCB_SCENARIOS:
        assert name in names
    assert not any(name.startswith(".") for name in names)


@pytest.mark.parametrize("name", ["Defaults", "Default", "VisionOnly",
                                  "OneOfEverything", "Sweep"])
def test_scenarios_load(name):
    scenario = load_scenario(scenario_name=name)
    assert scenario.object.name == "can"


def test_tracking_scenarios_turn_tracking_on():
    push, slip = (load_scenario(scenario_name=n) for n in ("Push", "Slip"))
    assert push.tracking.enabled and slip.tracking.enabled
    assert push.disturbance.enabled and push.disturbance.phase == "transport"
    assert not slip.disturbance.enabled
    assert any("can_slippery.sdf" in d.add_model.file for d in slip.directives
               if d.add_model is not None)
    # Everything else is Default's.
    default = load_scenario(scenario_name="Default")
    assert push.sensor_noise == default.sensor_noise
    assert push.kinematic_error == default.kinematic_error
    assert not default.tracking.enabled and not default.disturbance.enabled


@pytest.mark.parametrize("name", YCB_SCENARIOS)
def test_ycb_scenarios_load(name):
    # Their scans ship in models/ycb: no outside data needed.
    scenario = load_scenario(scenario_name=name)
    assert scenario.object.name in OBJECT_NAMES


def test_default_is_the_papers_experiment():
    scenario = load_scenario()
    assert scenario.object.name == "can"
    assert scenario.calibration_error.translation_m == pytest.approx(0.03)
    assert scenario.calibration_error.rotation_deg == pytest.approx(2.0)
    assert scenario.rectifier.enabled
    assert scenario.plant_config.time_step == pytest.approx(1e-3)
    assert scenario.rates.tactile_hz == 100 and scenario.rates.camera_hz == 10
    assert not load_scenario(scenario_name="VisionOnly").rectifier.enabled


def test_one_of_everything_sets_its_options():
    scenario = load_scenario(scenario_name="OneOfEverything")
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.rectifier.method == "paper"
    options = scenario.rectifier.options
    assert isinstance(options, RectifierOptions)
    assert options.tolerance == pytest.approx(0.002)
    # Unset options keep their defaults (here the fingertip radius).
    assert options.obstacle_radius > 0
    assert scenario.sensor_noise.depth.axial_sigma_coefficient == 0.002
    assert scenario.contact_localiser.min_force == 0.3
    assert scenario.vision.recognition.ransac_iterations == 800
    assert scenario.vision.recognition.method == "combined"
    assert scenario.vision.recognition.fpfh.ransac_iterations == 1500
    assert scenario.sensor_noise.colour.snr_max_db == 37.0
    assert scenario.vision.open_phases == ["observe"]
    assert scenario.controller.grip_force == 5.0
    assert not scenario.tracking.enabled
    assert scenario.tracking.tracker.min_points == 30
    assert scenario.disturbance.phase == "lift"
    np.testing.assert_allclose(scenario.cameras["camera0"].background.rgba,
                               [0.5, 0.6, 0.7, 1.0])


def test_scene_is_model_directives_and_cameras_a_map():
    scenario = load_scenario()
    models = [d.add_model.name for d in scenario.directives if d.add_model]
    assert models == ["table", "checkerboard", "hand_arm", "can"]
    welds = [d.add_weld.child for d in scenario.directives if d.add_weld]
    assert welds == ["table::table", "checkerboard::checkerboard",
                     "hand_arm::arm_base"]
    # A second camera is a scenario edit; each takes its key as its name.
    two = load_scenario(scenario_text="{cameras: {camera1: {fps: 5.0}}}")
    assert sorted(two.cameras) == ["camera0", "camera1"]
    assert two.cameras["camera1"].name == "camera1"


def test_text_overrides_merge_onto_the_scenario():
    scenario = load_scenario(
        scenario_text="{random_seed: 3, calibration_error: {translation_m: 0.05}}")
    assert scenario.random_seed == 3
    assert scenario.calibration_error.translation_m == 0.05
    assert scenario.calibration_error.rotation_deg == 2.0  # kept


def test_calibration_error_is_seeded():
    a = load_scenario(scenario_name="Sweep", scenario_text="{random_seed: 4}")
    b = load_scenario(scenario_name="Sweep", scenario_text="{random_seed: 4}")
    assert a.sample_calibration_error() == b.sample_calibration_error()
    errors = [load_scenario(scenario_name="Sweep",
                            scenario_text=f"{{random_seed: {k}}}"
                            ).sample_calibration_error() for k in range(20)]
    translations, rotations = np.array(errors).T
    assert np.all((translations >= 0.02) & (translations <= 0.05))
    assert np.all(np.degrees(rotations) <= 2.0)
    assert translations.std() > 0.005


def test_dumped_scenario_loads_back():
    scenario = load_scenario(scenario_name="OneOfEverything")
    text = yaml_dump_typed(scenario)
    again = yaml_load_typed(schema=Scenario, data=text)
    assert yaml_dump_typed(again) == text


def test_unknown_key_is_an_error(tmp_path):
    path = tmp_path / "bad.scenarios.yaml"
    path.write_text("Bad:\n  object: {name: can, colour: red}\n")
    with pytest.raises(ValueError, match=r"scenario 'Bad'.*colour"):
        load_scenario(path, "Bad")
    with pytest.raises(ValueError, match="tolerence"):
        load_scenario(scenario_text="{rectifier: {options: {tolerence: 1}}}")


def test_unknown_scenario_or_file_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="'Nope' is not in.*Default"):
        load_scenario(scenario_name="Nope")
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_scenario(tmp_path / "missing.yaml", "Default")


def test_unknown_object_is_an_error():
    with pytest.raises(ValueError, match="object.name must be one of"):
        load_scenario(scenario_text="{object: {name: teapot}}")


def test_object_must_be_one_of_the_directives_models():
    with pytest.raises(ValueError, match="names no model of the directives"):
        load_scenario(scenario_name="Default", scenario_text=(
            "{object: {name: 005_tomato_soup_can}}"))


def test_out_of_range_values_are_errors():
    with pytest.raises(ValueError, match="tolerance must be positive"):
        load_scenario(scenario_text="{rectifier: {options: {tolerance: -1}}}")
    with pytest.raises(ValueError, match="rectifier.method"):
        load_scenario(scenario_text="{rectifier: {method: magic}}")
    for neighbours in (2, -1):
        with pytest.raises(ValueError, match="rectifier.normal_neighbours"):
            load_scenario(scenario_text=f"{{rectifier: {{normal_neighbours: {neighbours}}}}}")
    with pytest.raises(ValueError, match="translation_range_m"):
        load_scenario(scenario_text="{calibration_error: "
                      "{translation_range_m: [0.05, 0.01]}}")
    with pytest.raises(ValueError, match="rates.camera_hz"):
        load_scenario(scenario_text="{rates: {camera_hz: 0}}")
    # Values set by YAML after construction are checked too.
    with pytest.raises(ValueError, match="controller.*max_retries"):
        load_scenario(scenario_text="{controller: {max_retries: -1}}")
    with pytest.raises(ValueError, match="vision.open_phases.*'looking'"):
        load_scenario(scenario_text="{vision: {open_phases: [looking]}}")
    with pytest.raises(ValueError, match="vision.camera 'camera9'"):
        load_scenario(scenario_text="{vision: {camera: camera9}}")


def test_with_object_swaps_the_object_everywhere():
    from fusion_systems.scenario import with_object

    base = load_scenario(scenario_name="Default")
    box = with_object(base, "003_cracker_box")
    assert box.object.name == box.controller.object_name == "003_cracker_box"
    files = [d.add_model.file for d in box.directives if d.add_model]
    assert files[-1].endswith("003_cracker_box.sdf")
    assert base.object.name == "can"  # the original is untouched
    with pytest.raises(ValueError, match="name must be one of"):
        with_object(base, "teapot")


def test_default_is_realistic_and_ideal_the_named_oracle():
    default = load_scenario(scenario_name="Default")
    assert default.vision.model.source == "acquired"
    assert default.sensor_noise.fingertip.gain_error_std > 0
    assert default.sensor_noise.fingertip.force_bias_std > 0
    assert default.wrench_compensation.mass_error_fraction > 0
    assert default.contact_localiser.surface_radius_error != 0
    assert default.plant_config.contact_model == "hydroelastic_with_fallback"
    assert any(d.add_model.file.endswith("hand_arm_compliant.sdf")
               for d in default.directives if d.add_model)
    assert default.joint_encoders.position_noise_std > 0
    assert default.kinematic_error.joint_offset_error_std > 0
    assert default.rectifier.support_z_W != 0.0
    ideal = load_scenario(scenario_name="Ideal")
    assert ideal.vision.model.source == "reference_views"
    assert ideal.sensor_noise.fingertip.gain_error_std == 0
    assert ideal.kinematic_error.joint_offset_error_std == 0
    assert ideal.plant_config.contact_model == "point"


def test_two_cameras_scenario_adds_a_calibrated_second_camera():
    scenario = load_scenario(scenario_name="DefaultTwoCameras")
    assert set(scenario.cameras) == {"camera0", "camera1"}
    assert scenario.vision.more_cameras == ["camera1"]
    assert scenario.cameras["camera1"].name == "camera1"
    # Otherwise Default: the default camera and vision settings unchanged.
    default = load_scenario(scenario_name="Default")
    assert default.vision.more_cameras == []
    assert default.sensor_noise.colour is None
    assert default.vision.recognition.method == "sift"
    assert (yaml_dump_typed(scenario.cameras["camera0"])
            == yaml_dump_typed(default.cameras["camera0"]))
    with pytest.raises(ValueError, match="more_cameras"):
        load_scenario(scenario_name="Default",
                      scenario_text="{vision: {more_cameras: [camera9]}}")
    with pytest.raises(ValueError, match="method"):
        load_scenario(scenario_name="Default",
                      scenario_text="{vision: {recognition: {method: orb}}}")
