"""The vision configs load from YAML, reject typos and validate."""

import dataclasses

import pytest
from pydrake.common.yaml import yaml_load_typed

from fusion_systems.vision.config import (AcquisitionConfig, DepthNoiseConfig,
                                          RecognitionOptions,
                                          VisionPoseEstimatorConfig)

CONFIGS = [RecognitionOptions, DepthNoiseConfig, AcquisitionConfig,
           VisionPoseEstimatorConfig]


@pytest.mark.parametrize("schema", CONFIGS)
def test_defaults_load_and_typos_are_refused(schema):
    assert yaml_load_typed(schema=schema, data="{}") == schema()
    with pytest.raises(RuntimeError, match="typo_key"):
        yaml_load_typed(schema=schema, data="{typo_key: 1}")


def test_nested_yaml_and_validation_of_loaded_values():
    config = yaml_load_typed(schema=VisionPoseEstimatorConfig, data="""
        period: 0.2
        calibration_sigma_m: 0.03
        options: {ratio: 0.8, icp_max_change: [0.02, 0.1]}
        depth_noise: {baseline: 0.08}
        """)
    assert config.options.icp_max_change == [0.02, 0.1]
    assert config.depth_noise.baseline == 0.08
    acquisition = yaml_load_typed(schema=AcquisitionConfig,
                                  data="{seed_px: [3, 4], max_table_tilt_deg: null}")
    assert acquisition.seed_px == [3, 4] and acquisition.max_table_tilt_deg is None
    # yaml_load_typed sets fields after construction: the users validate a
    # copy, which names the field.
    loaded = yaml_load_typed(schema=RecognitionOptions, data="{ratio: -1.0}")
    with pytest.raises(ValueError, match="ratio"):
        dataclasses.replace(loaded)


@pytest.mark.parametrize("schema, field, value", [
    (RecognitionOptions, "icp_max_change", [0.01]),
    (RecognitionOptions, "min_inliers", 2),
    (DepthNoiseConfig, "edge_dropout_probability", 1.5),
    (AcquisitionConfig, "registration_min_fitness", 2.0),
    (AcquisitionConfig, "registration_max_contradiction", -0.1),
    (AcquisitionConfig, "seed_px", [1]),
    (VisionPoseEstimatorConfig, "calibration_sigma_m", -0.01),
    (VisionPoseEstimatorConfig, "period", 0.0),
])
def test_bad_values_name_the_field(schema, field, value):
    with pytest.raises(ValueError, match=field):
        schema(**{field: value})


def test_configs_are_mutable():
    options = RecognitionOptions()
    options.ratio = 0.7
    assert options.ratio == 0.7
