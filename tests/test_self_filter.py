"""The robot self-filter (fusion_systems.vision.self_filter) on a ray-cast
depth image of the hand-arm and a box beside its fingers, seen through a
camera whose believed pose is 3 cm and 2 degrees off, with the robot's
imperfect kinematic model."""

import numpy as np
import open3d as o3d
import pytest
import trimesh
from pydrake.math import RigidTransform, RollPitchYaw

from fusion_systems.contact_sensing.configs import (JOINT_OFFSET_ERROR_STD,
                                                    LINK_POSITION_ERROR_STD,
                                                    KinematicErrorConfig)
from conftest import load_module
from fusion_systems.grasping import HandArmKinematics
from fusion_systems.paths import PROJECT_ROOT
from fusion_systems.vision.camera import CameraIntrinsics, look_at
from fusion_systems.vision.self_filter import (RobotSurface, SelfFilterConfig,
                                               _mesh_of, robot_pixels)

INTRINSICS = CameraIntrinsics(width=200, height=150, fx=180.0, fy=180.0,
                              cx=99.5, cy=74.5)


def _robot_meshes(kinematics, q):
    """The hand-arm's visual geometry in W at ``q``, as one mesh."""
    plant, inspector = kinematics.plant, kinematics.scene_graph.model_inspector()
    plant.SetPositions(kinematics.context, q)
    meshes = []
    for index in plant.GetBodyIndices(kinematics.model):
        body = plant.get_body(index)
        X_WB = body.EvalPoseInWorld(kinematics.context)
        for geometry in plant.GetVisualGeometriesForBody(body):
            mesh = _mesh_of(inspector.GetShape(geometry))
            mesh.apply_transform((X_WB @ inspector.GetPoseInFrame(geometry))
                                 .GetAsMatrix4())
            meshes.append(mesh)
    return trimesh.util.concatenate(meshes)


def _depth(mesh, X_WC):
    """Ray-cast depth (m) of ``mesh`` from the camera at X_WC (Open3D's
    raycasting), inf on a miss."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    v, u = np.mgrid[0:INTRINSICS.height, 0:INTRINSICS.width]
    d_C = np.stack([(u.ravel() - INTRINSICS.cx) / INTRINSICS.fx,
                    (v.ravel() - INTRINSICS.cy) / INTRINSICS.fy,
                    np.ones(u.size)], axis=1)
    # With the direction's z in C 1, the ray parameter is the depth.
    d_W = d_C @ X_WC.rotation().matrix().T
    rays = np.hstack([np.tile(X_WC.translation(), (len(d_W), 1)), d_W])
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    return hit["t_hit"].numpy().astype(float).reshape(u.shape)


@pytest.fixture(scope="module")
def scene():
    truth = HandArmKinematics()
    believed = HandArmKinematics(kinematic_error=KinematicErrorConfig(
        link_position_error_std=LINK_POSITION_ERROR_STD,
        joint_offset_error_std=JOINT_OFFSET_ERROR_STD, seed=3))
    q = np.zeros(truth.plant.num_positions())
    q[1], q[2] = 0.5, 0.6  # shoulder and elbow bent: the hand reaches out
    X_WP = truth.palm_pose(q)
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    box.apply_translation(X_WP.multiply([0.0, 0.0, 0.09]))
    robot = _robot_meshes(truth, q)
    X_WC_true = look_at(X_WP.translation() + [0.5, -0.3, 0.3],
                        X_WP.multiply([0.0, 0.0, 0.06]))
    robot_depth, box_depth = _depth(robot, X_WC_true), _depth(box, X_WC_true)
    depth = np.minimum(robot_depth, box_depth)
    truth_mask = np.isfinite(robot_depth) & (robot_depth <= box_depth)
    # The robot's belief: its camera 3 cm and 2 degrees off.
    X_WC = X_WC_true @ RigidTransform(RollPitchYaw(np.radians([1.2, -1.0, 1.2])),
                                      [0.02, -0.015, 0.015])
    believed.plant.SetPositions(believed.context, q)
    surface = RobotSurface.of(believed.plant, believed.scene_graph,
                              believed.model, spacing=0.004)
    p_WR, n_WR = surface.in_world(believed.plant, believed.context)
    window = (slice(0, INTRINSICS.height), slice(0, INTRINSICS.width))
    assert truth_mask.sum() > 1000 and (np.isfinite(box_depth) & ~truth_mask).sum() > 300
    return depth, truth_mask, X_WC, p_WR, n_WR, window


def _scores(mask, truth_mask, depth):
    seen = np.isfinite(depth)
    return ((mask & truth_mask).sum() / truth_mask.sum(),
            (mask & ~truth_mask & seen).sum() / (~truth_mask & seen).sum())


def test_registers_the_robot_through_the_calibration_error(scene):
    depth, truth_mask, X_WC, p_WR, n_WR, window = scene
    mask, T, paired = robot_pixels(depth, INTRINSICS, X_WC, p_WR, n_WR, window)
    found, wrong = _scores(mask, truth_mask, depth)
    # Every robot pixel but a few on silhouettes; of the box's, only those
    # within the padding of a finger.
    assert found > 0.97 and wrong < 0.05, (found, wrong)
    assert T is not None and paired >= SelfFilterConfig().min_points
    # Refined from the first registration: the same mask.
    again, T_again, _ = robot_pixels(depth, INTRINSICS, X_WC, p_WR, n_WR,
                                     window, T_init=T)
    assert _scores(again, truth_mask, depth)[0] > 0.97
    assert np.linalg.norm(T_again[:3, 3] - T[:3, 3]) < 0.002


def test_without_the_registration_the_calibration_error_leaks_the_robot(scene):
    """Why it registers: the believed pose alone misses much of the robot."""
    depth, truth_mask, X_WC, p_WR, n_WR, window = scene
    mask, _, _ = robot_pixels(depth, INTRINSICS, X_WC, p_WR, n_WR, window,
                              register=False)
    found, _ = _scores(mask, truth_mask, depth)
    assert 0.0 < found < 0.8, found


def test_nothing_in_view_gives_no_mask_and_no_registration(scene):
    depth, _, X_WC, p_WR, n_WR, window = scene
    mask, T, paired = robot_pixels(np.full(depth.shape, np.inf), INTRINSICS,
                                   X_WC, p_WR, n_WR, window)
    assert not mask.any() and T is None and paired == 0


@pytest.mark.parametrize("field, value", [("padding", 0.0), ("voxel", np.nan),
                                          ("icp_thresholds", []),
                                          ("icp_thresholds", [0.01, -1.0]),
                                          ("min_points", 2)])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=f"self_filter.{field}"):
        SelfFilterConfig(**{field: value})


def test_finds_the_hand_in_the_push_station():
    """In the station's own camera, through its calibration error and
    kinematic model: the robot's pixels near the can at the approach."""
    benchmark = load_module(PROJECT_ROOT / "benchmarks" / "self_filter.py",
                            "self_filter_benchmark")
    result = benchmark.run("Push", times=[2.0, 3.0])
    assert result["frames_with_robot"] == 2
    assert result["found_share_min"]["registered"] > 0.95
    assert result["others_taken_share_max"]["registered"] < 0.03
    assert result["found_share_median"]["unregistered"] < 0.8
