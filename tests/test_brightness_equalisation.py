"""Brightness equalisation before SIFT: a view lit three times dimmer keeps
its features, and those match the brighter view's at the same places;
recognition refuses a model whose features were extracted otherwise."""

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.camera import CameraIntrinsics
from fusion_systems.vision.features import equalise_brightness, extract_sift
from fusion_systems.vision.recognition import RecognitionOptions, recognise


INTRINSICS = CameraIntrinsics(width=64, height=48, fx=50.0, fy=50.0,
                              cx=32.0, cy=24.0)


def _raw_model() -> ObjectModel:
    """A model without ``sift_equalised`` in its metadata: raw features."""
    return ObjectModel(
        name="raw_model", points_O=np.zeros((1, 3)), normals_O=np.zeros((1, 3)),
        colour_view=np.zeros((1, 1, 3), np.uint8),
        keypoints_px=np.zeros((0, 2), np.float32),
        descriptors=np.zeros((0, 128), np.float32), keypoints_O=np.zeros((0, 3)),
        created="2026-12-24", metadata={})


@pytest.fixture(scope="module")
def texture():
    """A textured grey scene (seeded), as RGB."""
    rng = np.random.default_rng(0)
    gray = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)), (0, 0), 3)
    gray = np.clip((gray - gray.mean()) * 4 + 128, 0, 255).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def test_a_dimmer_view_keeps_its_features_when_equalised(texture):
    # 0.3: the benchmark's other lights leave objects 2-4 times darker than
    # the acquisition's headlight (README, Vision).
    dim = np.rint(texture * 0.3).astype(np.uint8)
    raw_bright, raw_dim = (len(extract_sift(i)[0]) for i in (texture, dim))
    assert raw_dim < 0.1 * raw_bright  # SIFT's absolute contrast threshold
    uv_b, d_b = extract_sift(texture, equalise=True)
    uv_d, d_d = extract_sift(dim, equalise=True)
    assert len(uv_d) > 0.7 * len(uv_b)
    # The dim view's descriptors find the bright view's keypoints.
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    pairs = [m for m, n in matcher.knnMatch(d_d, d_b, k=2)
             if m.distance < 0.8 * n.distance]
    same_place = [np.linalg.norm(uv_d[m.queryIdx] - uv_b[m.trainIdx]) < 1.5
                  for m in pairs]
    assert len(pairs) > 0.5 * len(uv_d)
    assert np.mean(same_place) > 0.9


def test_equalisation_meters_the_masked_region(texture):
    gray = texture[:, :, 0].copy()
    mask = np.zeros(gray.shape, bool)
    mask[:, :160] = True
    gray[:, 160:] = 255  # a bright background outside the region
    tile = 1000  # one tile: the gain alone shows
    region = equalise_brightness(gray, mask, tile_px=tile)[mask]
    whole = equalise_brightness(gray, tile_px=tile)[mask]
    assert abs(region.mean() - 128) < abs(whole.mean() - 128)


def test_bad_inputs_are_named(texture):
    with pytest.raises(ValueError, match="gray"):
        equalise_brightness(texture)
    with pytest.raises(ValueError, match="tile_px"):
        equalise_brightness(texture[:, :, 0], tile_px=0)


def test_recognition_refuses_a_model_extracted_otherwise():
    rgb = np.zeros((48, 64, 3), np.uint8)
    depth = np.full((48, 64), 0.6)
    with pytest.raises(ValueError, match="raw_model.*equalise_brightness"):
        recognise(rgb, depth, INTRINSICS, [_raw_model()], X_WC=RigidTransform(),
                  options=RecognitionOptions(equalise_brightness=True))


def test_a_scenario_that_equalises_acquires_its_model_so():
    """The station's camera acquires the model with the scenario's setting,
    so its recognition can match it."""
    from fusion_systems.scenario import load_scenario
    from fusion_systems.station import LoadVisionModel
    from fusion_systems.vision.camera import camera_X_WC
    with pytest.raises(ValueError, match="equalise_brightness"):
        load_scenario(scenario_name="Default", scenario_text=(
            "{vision: {recognition: {equalise_brightness: true}}}"))
    scenario = load_scenario(scenario_name="Default", scenario_text=(
        "{vision: {recognition: {equalise_brightness: true}, "
        "model: {acquisition: {equalise_brightness: true}}}}"))
    X_WC = camera_X_WC(scenario.cameras[scenario.vision.camera])
    model = LoadVisionModel(scenario, X_WC)
    assert model.metadata["sift_equalised"] is True
    assert len(model.descriptors) > 0


def test_the_vision_estimator_refuses_such_a_model_when_built():
    """Before the simulation starts, not at its first frame."""
    from fusion_systems.systems.vision_estimator import VisionPoseEstimator
    from fusion_systems.vision.config import VisionPoseEstimatorConfig
    config = VisionPoseEstimatorConfig(
        options=RecognitionOptions(equalise_brightness=True))
    with pytest.raises(ValueError, match="raw_model"):
        VisionPoseEstimator([_raw_model()], INTRINSICS, RigidTransform(),
                            config=config)
