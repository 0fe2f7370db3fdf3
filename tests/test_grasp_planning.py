"""Grasp pose selection and palm IK for the hand-arm."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from fusion_systems import hand
from fusion_systems.grasping import (HandArmKinematics, object_shape, palm_axes_for,
                                     palm_rotation, place_target, plan_side_grasp)
from fusion_systems.grasping.poses import PINCH_DEPTH
from conftest import needs_shared_data


@pytest.fixture(scope="module")
def kinematics():
    return HandArmKinematics()


def _home():
    return np.array([hand.HOME_POSITIONS[j] for j in hand.ALL_JOINTS])


def test_side_grasp_of_the_can_faces_it_from_the_base():
    grasp = plan_side_grasp(RigidTransform([0.5, 0.0, 0.0]), object_shape("can"))
    X = grasp.X_WP_grasp
    np.testing.assert_allclose(X.rotation().col(0), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(X.rotation().col(2), [0, 0, 1], atol=1e-12)
    # The can's axis is PINCH_DEPTH in front of the palm, at half its height.
    np.testing.assert_allclose(X.translation(), [0.5 - PINCH_DEPTH, 0, 0.0575], atol=1e-3)
    assert grasp.width == pytest.approx(0.066, abs=1e-3)
    np.testing.assert_allclose(grasp.X_WP_grasp.translation() - grasp.X_WP_pregrasp.translation(),
                               [0.07, 0, 0], atol=1e-12)


@needs_shared_data
def test_side_grasp_keeps_palm_off_a_deep_box():
    # The cracker box turned so that its 72 mm side is across the pinch.
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [0.5, 0.0, 0.0])
    shape = object_shape("003_cracker_box")
    grasp = plan_side_grasp(X_WO, shape)
    near_face = 0.5 - 0.082
    assert grasp.X_WP_grasp.translation()[0] < near_face - 0.01
    assert grasp.width == pytest.approx(0.072, abs=2e-3)


def test_side_grasp_rejects_bad_poses():
    with pytest.raises(ValueError, match="base axis"):
        plan_side_grasp(RigidTransform([0.01, 0.0, 0.0]), object_shape("can"))
    with pytest.raises(ValueError, match="approach_W"):
        palm_rotation([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="p_W_target"):
        place_target(RigidTransform(), [0.0, np.nan, 0.0])


@pytest.mark.parametrize("p_WO", [(0.5, 0.0, 0.0), (0.4, 0.2, 0.0), (0.65, -0.15, 0.0)])
def test_ik_reaches_pregrasp_and_grasp(kinematics, p_WO):
    grasp = plan_side_grasp(RigidTransform(p_WO), object_shape("can"))
    q = _home()
    for X_WP in (grasp.X_WP_hover, grasp.X_WP_pregrasp, grasp.X_WP_grasp):
        result = kinematics.solve_palm(q, p_WQ=X_WP.translation(),
                                       axes=palm_axes_for(X_WP.rotation()))
        assert result.success
        assert result.position_error < 5e-3
        assert result.angle_error < 0.02
        reached = kinematics.palm_pose(result.q)
        np.testing.assert_allclose(reached.translation(), X_WP.translation(), atol=5e-3)
        # The fingers are held where they were.
        np.testing.assert_allclose(result.q[4:], q[4:], atol=1e-9)
        q = result.q


def test_place_ik_sets_the_object_upright_at_the_target(kinematics):
    # An object held tilted by 5 degrees about the palm's y axis.
    X_PO = RigidTransform(RollPitchYaw(0, np.radians(5), 0), [0.065, 0.0, -0.05])
    p_PQ, p_WQ, z_P = place_target(X_PO, [0.45, 0.15, 0.0], clearance=0.03)
    result = kinematics.solve_palm(_home(), p_PQ=p_PQ, p_WQ=p_WQ,
                                   axes=((z_P, (0, 0, 1)),), angle_tolerance=0.01)
    assert result.success
    X_WO = kinematics.palm_pose(result.q) @ X_PO
    np.testing.assert_allclose(X_WO.translation(), [0.45, 0.15, 0.03], atol=1e-3)
    assert X_WO.rotation().col(2)[2] > np.cos(0.012)


def test_ik_rejects_wrong_seed(kinematics):
    with pytest.raises(ValueError, match="q_seed"):
        kinematics.solve_palm(np.zeros(3), p_WQ=[0.4, 0, 0.1])
