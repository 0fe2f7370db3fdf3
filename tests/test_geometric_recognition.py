"""The geometric recogniser (FPFH + seeded RANSAC + ICP) and the combined
mode: the right object and pose from the depth alone, reproducibly, and a
fall-back when texture fails."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from conftest import needs_shared_data
from fusion_systems.metrics import transform_error
from fusion_systems.objects import object_mesh
from fusion_systems.vision import recognition
from fusion_systems.vision.config import FpfhOptions, RecognitionOptions
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.geometric_recognition import (RECOGNISERS,
                                                         recognise_combined,
                                                         recognise_geometric)
from fusion_systems.vision.reference_model import build_reference_model
from fusion_systems.vision.scene import render_scene

BOX = "003_cracker_box"
X_WO_BOX = RigidTransform(RollPitchYaw(0.0, 0.0, 1.2), [0.47, -0.04, 0.0])
# The box's centre in its frame O (footprint centre on the base).
CENTRE_O = object_mesh(BOX).bounds.mean(axis=0)


@pytest.fixture(scope="module")
def models():
    return [build_reference_model(name, n_views=4) for name in ("can", BOX)]


@pytest.fixture(scope="module")
def box_view():
    view = render_scene([(BOX, X_WO_BOX)])
    return view, add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=0)


def test_methods_are_the_options():
    assert set(RECOGNISERS) == {"sift", "fpfh", "combined"}
    with pytest.raises(ValueError, match="method"):
        RecognitionOptions(method="orb")


def test_box_is_found_by_its_shape_alone(models, box_view):
    view, depth = box_view
    # No texture at all: a grey image.
    grey = np.full_like(view.rgb, 128)
    result = recognise_geometric(grey, depth, view.intrinsics, models, X_WC=view.X_WC)
    assert result.success, result.status
    assert result.model_name == BOX
    # A box's shape is the same turned half a turn about any of its axes:
    # the centre and the axes are right, its top may be its bottom.
    centre_error = np.linalg.norm(result.X_WO @ CENTRE_O - X_WO_BOX @ CENTRE_O)
    assert centre_error < 0.005
    _, angle = transform_error(result.X_WO, X_WO_BOX)
    assert min(angle, np.pi - angle) < np.radians(3.0)
    assert result.icp_fitness > 0.8 and result.depth_fitness > 0.8
    assert np.all(np.linalg.eigvalsh(result.covariance_O) > 0)


def test_same_images_give_the_same_pose(models, box_view):
    view, depth = box_view
    first = recognise_geometric(view.rgb, depth, view.intrinsics, models, X_WC=view.X_WC)
    second = recognise_geometric(view.rgb, depth, view.intrinsics, models[::-1],
                                 X_WC=view.X_WC)
    np.testing.assert_array_equal(first.X_WO.GetAsMatrix4(), second.X_WO.GetAsMatrix4())


def test_empty_table_fails_with_a_status(models):
    view = render_scene([])
    result = recognise_geometric(view.rgb, view.depth, view.intrinsics, models,
                                 X_WC=view.X_WC)
    assert not result.success
    assert result.X_WO is None


def test_combined_falls_back_on_geometry_when_texture_fails(models, box_view):
    view, depth = box_view
    grey = np.full_like(view.rgb, 128)
    options = RecognitionOptions()
    result = recognise_combined(grey, depth, view.intrinsics, models,
                                X_WC=view.X_WC, options=options)
    assert result.success and result.model_name == BOX
    assert any(k.startswith("fpfh_") for k in result.times_s)
    # With texture, SIFT answers and FPFH never runs.
    textured = recognise_combined(view.rgb, depth, view.intrinsics, models,
                                  X_WC=view.X_WC, options=dataclasses.replace(options))
    assert textured.success and not any(k.startswith("fpfh_") for k in textured.times_s)



def test_combined_finds_the_mask_and_the_features_once(models, box_view, monkeypatch):
    """The fallback with the texture check reuses the table mask and the SIFT
    features the first recogniser computed, and poses as FPFH alone does."""
    view, depth = box_view
    grey = np.full_like(view.rgb, 128)
    options = RecognitionOptions(fpfh=FpfhOptions(texture_check=True))
    alone = recognise_geometric(grey, depth, view.intrinsics, models,
                                X_WC=view.X_WC, options=options)
    calls = {"mask": 0, "features": 0}

    def counted(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(recognition, "table_free_mask",
                        counted("mask", recognition.table_free_mask))
    monkeypatch.setattr(recognition, "_lifted_features",
                        counted("features", recognition._lifted_features))
    result = recognise_combined(grey, depth, view.intrinsics, models,
                                X_WC=view.X_WC, options=options)
    assert calls == {"mask": 1, "features": 1}
    assert "fpfh_texture_check" in result.times_s
    assert result.model_name == alone.model_name == BOX
    np.testing.assert_array_equal(result.X_WO.GetAsMatrix4(), alone.X_WO.GetAsMatrix4())

@needs_shared_data
def test_similar_cans_are_told_apart_by_size():
    names = ("can", "002_master_chef_can")
    models = [build_reference_model(n, n_views=4) for n in names]
    X_WO = RigidTransform([0.5, 0.02, 0.0])
    view = render_scene([("002_master_chef_can", X_WO)])
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=1)
    result = recognise_geometric(view.rgb, depth, view.intrinsics, models, X_WC=view.X_WC)
    assert result.success and result.model_name == "002_master_chef_can"


def test_texture_check_turns_the_can_the_right_way_up(models):
    """The can's shape is the same upside down and turned about its axis;
    its label's SIFT matches choose the true pose among those look-alikes
    (without them the shape's pose here is upside down, 180 deg off), and a
    grey image leaves the shape's pose standing."""
    X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, 0.7), [0.48, -0.03, 0.0])
    view = render_scene([("can", X_WO)])
    depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=0)
    options = RecognitionOptions(fpfh=FpfhOptions(texture_check=True))
    result = recognise_geometric(view.rgb, depth, view.intrinsics, models,
                                 X_WC=view.X_WC, options=options)
    assert result.success and result.model_name == "can"
    assert result.turned_by_texture
    dp, angle = transform_error(result.X_WO, X_WO)
    assert dp < 0.003 and angle < np.radians(3.0)
    assert "texture_check" in result.times_s
    grey = recognise_geometric(np.full_like(view.rgb, 128), depth, view.intrinsics,
                               models, X_WC=view.X_WC, options=options)
    assert grey.success and not grey.turned_by_texture


def test_texture_check_radius_must_be_positive():
    with pytest.raises(ValueError, match="texture_check_radius_m"):
        FpfhOptions(texture_check_radius_m=0.0)
