"""The benchmark's realistic scenes: resting poses, places in view,
distractors that do not touch, the hand at pre-grasp, other lights."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from conftest import needs_shared_data
from fusion_systems.vision import realistic_scenes
from fusion_systems.vision.camera import (CameraIntrinsics, default_X_WC,
                                          kinect_camera_config)
from fusion_systems.vision.scene import render_scene

INTRINSICS = CameraIntrinsics.from_config(kinect_camera_config())


def test_can_rests_upright_upside_down_and_on_its_side():
    poses = realistic_scenes.resting_poses("can")
    assert realistic_scenes.is_upright(poses[0])
    axes_z = np.array([R.col(2)[2] for R in poses])
    assert np.any(axes_z < -0.99)            # upside down
    assert np.any(np.abs(axes_z) < 0.01)     # lying on its side
    assert not any(0.1 < abs(z) < 0.99 for z in axes_z)  # nothing tilted


def test_poses_in_view_rest_on_the_table_inside_the_image():
    rng = np.random.default_rng(0)
    for R in realistic_scenes.resting_poses("can")[:3]:
        X_WO = realistic_scenes.pose_in_view("can", R, X_WC=default_X_WC(),
                                        intrinsics=INTRINSICS, rng=rng)
        view = render_scene([("can", X_WO)])
        mask = view.mask_of("can")
        assert mask.sum() > 500
        rows, cols = np.nonzero(mask)
        assert rows.min() > 0 and cols.min() > 0
        assert rows.max() < INTRINSICS.height - 1 and cols.max() < INTRINSICS.width - 1


def test_distractors_stand_apart():
    rng = np.random.default_rng(1)
    X_WO = realistic_scenes.pose_in_view("can", realistic_scenes.resting_poses("can")[0],
                                    X_WC=default_X_WC(), intrinsics=INTRINSICS, rng=rng)
    others = realistic_scenes.distractors("can", X_WO, ("can", "003_cracker_box"),
                                     p_WCamera=default_X_WC().translation(), rng=rng,
                                     count=(1, 1))
    assert [name for name, _ in others] == ["003_cracker_box"]
    name, X = others[0]
    gap = (np.linalg.norm(X.translation()[:2] - X_WO.translation()[:2])
           - realistic_scenes.footprint_radius("can", X_WO.rotation()))
    assert gap > 0.0


def test_hand_at_pre_grasp_hides_part_of_the_object():
    # In front of the arm's base, which is near the camera: the hand comes
    # between them.
    X_WO = RigidTransform([0.55, -0.08, 0.0])
    q = realistic_scenes.pre_grasp_q("can", X_WO)
    assert q is not None
    alone = render_scene([("can", X_WO)]).mask_of("can").sum()
    view = render_scene([("can", X_WO)], hand_q=q)
    assert view.mask_of("hand_arm").sum() > 1000
    assert view.mask_of("can").sum() < alone


def test_light_rigs_differ_from_the_headlight():
    rigs = realistic_scenes.light_rigs(2, seed=0)
    assert all(r.lights and r.cast_shadows for r in rigs)
    X_WO = realistic_scenes.pose_in_view("can", realistic_scenes.resting_poses("can")[0],
                                    X_WC=default_X_WC(), intrinsics=INTRINSICS,
                                    rng=np.random.default_rng(3))
    plain = render_scene([("can", X_WO)]).rgb.astype(float)
    lit = render_scene([("can", X_WO)], renderer_params=rigs[0]).rgb.astype(float)
    assert np.mean(np.abs(plain - lit)) > 5.0



def _faces_down(name):
    poses = realistic_scenes.resting_poses(name)
    return np.array([poses[i].matrix().T @ [0.0, 0.0, -1.0]
                     for i in realistic_scenes.distinct_resting_poses(name)])


def _assert_apart(normals):
    cosines = normals @ normals.T - 2 * np.eye(len(normals))
    assert cosines.max() <= np.cos(np.radians(75.0)) + 1e-9


def test_can_is_acquired_upright_upside_down_and_on_its_sides():
    assert realistic_scenes.distinct_resting_poses("can")[0] == 0  # upright first
    can = _faces_down("can")
    assert 5 <= len(can) <= 6
    assert sum(abs(n[2]) > 0.99 for n in can) == 2  # its bottom and its lid
    _assert_apart(can)
    with pytest.raises(ValueError, match="min_angle_deg"):
        realistic_scenes.distinct_resting_poses("can", min_angle_deg=0.0)


@needs_shared_data
def test_box_is_acquired_on_each_of_its_six_faces():
    box = _faces_down("003_cracker_box")
    assert len(box) == 6
    _assert_apart(box)
