"""Single-view model acquisition on rendered table scenes."""

import dataclasses

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from scipy.spatial import cKDTree

from conftest import needs_shared_data
from fusion_systems.objects import CAN_HEIGHT, object_surface_points
from fusion_systems.vision.acquisition import (AcquisitionConfig,
                                               AcquisitionError,
                                               acquire_model,
                                               chamfer_distance_mm)
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.scene import render_scene


def in_W(X_WA: RigidTransform, p_A: np.ndarray) -> np.ndarray:
    return p_A @ X_WA.rotation().matrix().T + X_WA.translation()


def noisy_view(objects, seed=0):
    view = render_scene(objects, checkerboard=True)
    return dataclasses.replace(view, depth=add_depth_noise(
        view.depth, focal_length=view.intrinsics.fx, rng=seed))


def acquire_and_compare(name, X_WO_true, **config):
    view = noisy_view([(name, X_WO_true)])
    model, report = acquire_model(
        [(view.rgb, view.depth, view.intrinsics, view.X_WC)], name=name,
        config=AcquisitionConfig(**config))
    truth_O, truth_normals_O = object_surface_points(name, 20000)
    truth_W = in_W(X_WO_true, truth_O)
    model_W = in_W(report.X_WO_believed, model.points_O)
    return view, model, report, truth_W, truth_normals_O, model_W


def test_can_model_matches_the_true_cylinder():
    X_WO_true = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.0])
    view, model, report, truth_W, truth_normals_O, model_W = \
        acquire_and_compare("can", X_WO_true)
    # 2.5 mm voxels put the surface within about half a voxel, plus about
    # 1 mm of Kinect noise at 0.6 m: 3 mm is the bound (measured ~1.5 mm).
    assert chamfer_distance_mm(model_W, truth_W) < 3.0
    # Height: half a voxel of quantisation and the noise of the top face.
    assert abs(report.extent_O[2] - CAN_HEIGHT) < 0.005
    # The frame O stands where the can does: footprint centre, z up.
    np.testing.assert_allclose(report.X_WO_believed.translation(),
                               X_WO_true.translation(), atol=0.003)
    z_W = report.X_WO_believed.rotation().matrix()[:, 2]
    assert np.degrees(np.arccos(z_W[2])) < 1.0
    # The silhouette found is the can's (labels are the ground truth).
    truth_mask = view.mask_of("can")
    iou = (truth_mask & report.views[0].mask).sum() / (truth_mask | report.views[0].mask).sum()
    assert iou > 0.95
    # The carved model agrees with the view: no model point is seen where
    # the camera saw past the object (outside its silhouette, dilated by
    # the half-voxel offset of the surface points).
    k = view.intrinsics
    p_C = in_W(view.X_WC.inverse(), model_W)
    u = np.rint(k.fx * p_C[:, 0] / p_C[:, 2] + k.cx).astype(int)
    v = np.rint(k.fy * p_C[:, 1] / p_C[:, 2] + k.cy).astype(int)
    near_silhouette = cv2.dilate(report.views[0].mask.astype(np.uint8),
                                 np.ones((5, 5), np.uint8)) > 0
    assert near_silhouette[v, u].all()
    # Normals point outward: they agree with the nearest true normal.
    _, nearest = cKDTree(truth_W).query(model_W)
    truth_normals_W = truth_normals_O @ X_WO_true.rotation().matrix().T
    normals_W = model.normals_O @ report.X_WO_believed.rotation().matrix().T
    agree = np.sum(normals_W * truth_normals_W[nearest], axis=1) > 0
    assert agree.mean() > 0.95
    # Keypoints lie on the surface, from the (inpainted) depth.
    assert len(model.keypoints_O) >= 20
    distances, _ = cKDTree(truth_W).query(in_W(report.X_WO_believed,
                                               model.keypoints_O))
    assert np.median(distances) < 0.002 and distances.max() < 0.005
    assert model.descriptors.shape == (len(model.keypoints_O), 128)
    np.testing.assert_allclose(model.metadata["X_WO_believed"],
                               report.X_WO_believed.GetAsMatrix4())


@pytest.mark.parametrize("name", ["can", pytest.param(
    "003_cracker_box", marks=needs_shared_data)])
def test_each_samples_error_says_where_the_camera_saw_the_object(name):
    X_WO_true = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.0])
    view, model, report, truth_W, truth_normals_O, model_W = \
        acquire_and_compare(name, X_WO_true)
    config = AcquisitionConfig()
    sigmas = model.sigmas_O
    assert sigmas.shape == (len(model.points_O),)
    seen = sigmas < config.unseen_sigma_m
    np.testing.assert_array_equal(sigmas[~seen], config.unseen_sigma_m)
    # One view sees the near side and the top: under a third of the
    # surface (measured 0.29 on the can, 0.30 on the box).
    assert 0.2 < seen.mean() < 0.45
    assert model.metadata["seen_fraction"] == pytest.approx(seen.mean())
    # Every seen sample faces the camera.
    normals_W = model.normals_O @ report.X_WO_believed.rotation().matrix().T
    towards_camera = view.X_WC.translation() - model_W[seen]
    assert np.all(np.sum(normals_W[seen] * towards_camera, axis=1) > 0)
    # A seen sample's sigma is the depth noise at its range, 1.6e-3 z^2.
    z = in_W(view.X_WC.inverse(), model_W[seen])[:, 2]
    np.testing.assert_allclose(sigmas[seen], config.depth_sigma_coefficient * z**2)
    # And the sigmas tell the model's error: the seen samples lie closer to
    # the true surface than the unseen ones (measured RMS 0.60 against 0.93
    # mm on the can, 0.59 against 3.6 on the box), within about their sigma
    # (RMS of distance / sigma 1.02 on the can, 1.25 on the box: the voxels'
    # own quantisation comes on top).
    # (Point-to-plane: the true surface is sampled coarser than the model.)
    _, nearest = cKDTree(truth_W).query(model_W)
    truth_normals_W = truth_normals_O @ X_WO_true.rotation().matrix().T
    distances = np.abs(np.sum((model_W - truth_W[nearest]) * truth_normals_W[nearest], 1))

    def rms(x):
        return np.sqrt(np.mean(x**2))
    assert rms(distances[seen]) < 0.8 * rms(distances[~seen])
    assert 0.7 < rms(distances[seen] / sigmas[seen]) < 2.0


def test_seed_pixel_picks_that_object():
    X_WA = RigidTransform([0.45, -0.08, 0.0])
    X_WB = RigidTransform([0.55, 0.06, 0.0])
    view = noisy_view([("can", X_WA), ("can", X_WB)])
    # The seed: the image of the second can's centre.
    p_C = view.X_WC.inverse() @ (X_WB.translation() + [0, 0, 0.06])
    seed_px = (view.intrinsics.fx * p_C[0] / p_C[2] + view.intrinsics.cx,
               view.intrinsics.fy * p_C[1] / p_C[2] + view.intrinsics.cy)
    model, report = acquire_model(
        [(view.rgb, view.depth, view.intrinsics, view.X_WC)], name="b",
        config=AcquisitionConfig(seed_px=list(seed_px)))
    assert report.views[0].n_clusters == 2
    np.testing.assert_allclose(report.X_WO_believed.translation()[:2],
                               X_WB.translation()[:2], atol=0.004)
    # Nothing of the other can got into the model.
    assert np.all(np.linalg.norm(model.points_O[:, :2], axis=1) < 0.045)


@needs_shared_data
@pytest.mark.parametrize("name, bound_mm", [("003_cracker_box", 4.0),
                                            ("035_power_drill", 5.0)])
def test_ycb_models_are_close_to_the_scans(name, bound_mm):
    # Measured ~2.6 and ~2.9 mm; the drill is not a prism, so its hidden
    # side is the extrusion's guess.
    X_WO_true = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.0])
    *_, truth_W, _, model_W = acquire_and_compare(name, X_WO_true)
    assert chamfer_distance_mm(model_W, truth_W) < bound_mm


def table_only_depth(view) -> np.ndarray:
    """The depth of the plane z = 0 of W seen from the view's camera."""
    k = view.intrinsics
    v, u = np.mgrid[0:k.height, 0:k.width]
    rays_C = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy,
                       np.ones(u.shape)], axis=-1)
    R_WC, p_WC = view.X_WC.rotation().matrix(), view.X_WC.translation()
    rays_z_W = rays_C @ R_WC[2]
    with np.errstate(divide="ignore"):
        depth = -p_WC[2] / rays_z_W
    return np.where(depth > 0, depth, np.inf)


def test_empty_table_and_missing_table_are_clear_errors():
    view = render_scene([("can", RigidTransform([0.5, 0.0, 0.0]))])
    depth = table_only_depth(view)
    with pytest.raises(AcquisitionError, match="no object"):
        acquire_model([(view.rgb, depth, view.intrinsics, view.X_WC)], name="x")
    # The same plane seen by a camera whose W is tilted 90 deg: no table.
    X_WC_tilted = RigidTransform(RollPitchYaw(np.pi / 2, 0, 0),
                                 np.zeros(3)) @ view.X_WC
    with pytest.raises(AcquisitionError, match="no table plane"):
        acquire_model([(view.rgb, depth, view.intrinsics, X_WC_tilted)],
                      name="x")


def test_bad_inputs_are_value_errors():
    view = render_scene([("can", RigidTransform([0.5, 0.0, 0.0]))])
    with pytest.raises(ValueError, match="rgb"):
        acquire_model([(view.rgb[:10], view.depth, view.intrinsics, view.X_WC)],
                      name="x")
    with pytest.raises(ValueError, match="intrinsics"):
        acquire_model([(view.rgb, view.depth, np.eye(2), view.X_WC)], name="x")
    with pytest.raises(ValueError, match="name"):
        acquire_model([(view.rgb, view.depth, view.intrinsics, view.X_WC)],
                      name="")
    with pytest.raises(ValueError, match="voxel_size_m"):
        AcquisitionConfig(voxel_size_m=0.0)


def test_chamfer_distance():
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.1, 0.1, (2000, 3))
    assert chamfer_distance_mm(a, a) == 0.0
    assert chamfer_distance_mm([[0, 0, 0]], [[0, 0, 0.002]]) == \
        pytest.approx(2.0)
    # Symmetric, and an extra far point counts in one direction only.
    b = np.vstack([a, [[1.0, 0.0, 0.0]]])
    assert chamfer_distance_mm(a, b) == pytest.approx(chamfer_distance_mm(b, a))
    assert chamfer_distance_mm(a, b) > 0.5 * 900.0 / len(b)
    with pytest.raises(ValueError, match="points_b"):
        chamfer_distance_mm(a, np.zeros((0, 3)))


def test_empty_view_list_and_bad_view_are_value_errors():
    view = render_scene([("can", RigidTransform([0.5, 0.0, 0.0]))])
    with pytest.raises(ValueError, match="views"):
        acquire_model([], name="x")
    with pytest.raises(ValueError, match=r"views\[1\].X_WC_believed"):
        acquire_model([(view.rgb, view.depth, view.intrinsics, view.X_WC),
                       (view.rgb, view.depth, view.intrinsics, None)], name="x")
