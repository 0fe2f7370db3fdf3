"""The registration covariance's depth-point part on a can: a one-view
model a little out of round, its points taken as independent, claims the
turn about the can's axis; blind to that turn (the recogniser's
``revolution_turn_from_features``) it leaves it to the features."""

import numpy as np
from scipy.spatial import cKDTree

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.config import RecognitionOptions
from fusion_systems.vision.recognition import free_turn
from fusion_systems.vision.uncertainty import (registration_covariance,
                                               surface_information)

_K = 1.6e-3   # Kinect depth noise coefficient (RecognitionOptions' default)


def _can(lobes_m, n=4000, seed=0):
    """Side points and outward normals of a 33 mm can 115 mm tall whose
    radius varies by ``lobes_m`` three times round (a one-view model's
    shape error)."""
    rng = np.random.default_rng(seed)
    a, z = rng.uniform(-np.pi, np.pi, n), rng.uniform(0.0, 0.115, n)
    r = 0.033 + lobes_m * np.cos(3 * a)
    points = np.c_[r * np.cos(a), r * np.sin(a), z]
    # The normal of the surface r(a): along (r, -dr/da) in the radial frame.
    dr = -3 * lobes_m * np.sin(3 * a)
    normals = np.c_[r * np.cos(a) + dr * np.sin(a), r * np.sin(a) - dr * np.cos(a),
                    np.zeros(n)]
    return points, normals / np.linalg.norm(normals, axis=1)[:, None]


def _covariance(points_O, normals_O, free_twist):
    # The camera 0.8 m along O's -x, looking at the near half of the can.
    T_CO = np.eye(4)
    T_CO[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    T_CO[:3, 3] = [0.0, 0.06, 0.8]
    near = points_O[:, 0] < 0
    scene_C = points_O[near] @ T_CO[:3, :3].T + T_CO[:3, 3]
    return registration_covariance(surface_information(
        T_CO, scene_C, points_O, normals_O, cKDTree(points_O), threshold=0.005,
        depth_sigma_coefficient=_K, free_twist=free_twist))


def test_depth_points_blind_to_the_turn_leave_it_to_the_prior():
    points, normals = _can(lobes_m=0.0005)
    turn = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    claimed = np.sqrt(np.diag(_covariance(points, normals, None)))
    blind = np.sqrt(np.diag(_covariance(points, normals, turn)))
    # Half a millimetre out of round, 2000 independent points: the turn
    # looks known to under a degree.
    assert np.degrees(claimed[2]) < 1.0, claimed
    # Blind to it, only the weak prior (pi rad) bounds it ...
    np.testing.assert_allclose(blind[2], np.pi, rtol=0.01)
    # ... and what the depth points do see is kept: the can's position
    # across the view (its x is along the rays) to within 10 %.
    np.testing.assert_allclose(blind[4], claimed[4], rtol=0.1)


def test_the_recogniser_s_switch_finds_the_can_s_axis_only_when_asked():
    side, side_normals = _can(lobes_m=0.0)
    # With its lid, so that the slide along the axis is seen.
    rng = np.random.default_rng(1)
    r, a = 0.033 * np.sqrt(rng.uniform(0, 1, 1500)), rng.uniform(-np.pi, np.pi, 1500)
    points = np.r_[side, np.c_[r * np.cos(a), r * np.sin(a), np.full(1500, 0.115)]]
    normals = np.r_[side_normals, np.tile([0.0, 0.0, 1.0], (1500, 1))]
    model = ObjectModel(
        name="cylinder", points_O=points, normals_O=normals,
        colour_view=np.zeros((2, 2, 3), np.uint8),
        keypoints_px=np.zeros((0, 2), np.float32),
        descriptors=np.zeros((0, 128), np.float32),
        keypoints_O=np.zeros((0, 3)), created="2026-12-22T00:00:00Z")
    assert free_turn(model, RecognitionOptions()) is None
    u = free_turn(model, RecognitionOptions(revolution_turn_from_features=True))
    assert u is not None and abs(abs(u[2]) - 1.0) < 1e-3, u
