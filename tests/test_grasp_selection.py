"""Grasps chosen for what touch can tell: predicted contacts, the free
directions they (with the table) leave, the choice among candidates, and
the estimate a failed close corrects."""

import itertools

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from fusion_systems import hand
from fusion_systems.grasping import HandArmKinematics, ObjectShape, object_shape
from fusion_systems.grasping.phases import GraspControllerConfig, GraspSequencer
from fusion_systems.grasping.selection import (felt_shift, grasp_information,
                                               name_twist, predict_contacts,
                                               predict_probe, score_grasp)
from fusion_systems.pose_fitting.observability import eigh, free_from_eigen

# A 50 x 70 x 120 mm box standing on its base (O at the footprint's centre).
SIDES = np.array([0.05, 0.07, 0.12])
BOX = ObjectShape("box", np.array(list(itertools.product(
    *[(-s / 2, s / 2) for s in SIDES]))) + [0.0, 0.0, SIDES[2] / 2])


@pytest.fixture(scope="module")
def kinematics():
    return HandArmKinematics()


def _sequencer(kinematics, shape):
    return GraspSequencer(GraspControllerConfig(), shape, kinematics=kinematics,
                          p_WBase=np.zeros(3))


def _at(yaw_deg):
    return RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(yaw_deg)), [0.5, 0.0, 0.0])


def test_opposite_faces_leave_the_slide_along_them_free():
    # A thumb on the box's -y face, three fingers spread over its +y face,
    # and the table: only the slide along the faces is free.
    p_O = np.array([[0.0, -0.035, 0.06], [-0.015, 0.035, 0.03],
                    [0.01, 0.035, 0.06], [0.0, 0.035, 0.09]])
    m_O = np.array([[0, -1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0]], float)
    radius = 0.05
    eigenvalues, vectors = eigh(grasp_information(p_O, m_O, radius))
    assert eigenvalues[0] < 1e-12 < 1e-3 < eigenvalues[1]
    (free,) = free_from_eigen(eigenvalues, vectors, radius, 1e-4)
    assert name_twist(free, radius) == "translation along the object's x"
    # Without the table the height and the tilt about y are free too.
    eigenvalues, vectors = eigh(grasp_information(p_O, m_O, radius, support=False))
    free = free_from_eigen(eigenvalues, vectors, radius, 1e-4)
    assert len(free) == 3
    # They span the slides along x and z and the turn about y (any basis).
    free[:, :3] *= radius
    spanned = np.zeros((3, 6))
    spanned[0, 3] = spanned[1, 5] = spanned[2, 1] = 1.0
    np.testing.assert_allclose(np.linalg.svd(free @ spanned.T)[1], 1.0, atol=1e-9)


def test_a_closing_fingertip_meets_the_near_face(kinematics):
    sequencer = _sequencer(kinematics, BOX)
    ranked = sequencer.choose(_at(0.0))
    record, grasp, score = ranked[0]
    X_PO = grasp.X_WP_grasp.inverse() @ _at(0.0)
    contacts = predict_contacts(BOX, X_PO, sequencer._closures, sequencer._p_PT,
                                hand.TIP_RADIUS)
    assert contacts.found.all()
    # The thumb on the -y face, the fingers on the +y face, on the surface.
    np.testing.assert_allclose(contacts.m_O[0], [0, -1, 0], atol=1e-9)
    np.testing.assert_allclose(contacts.m_O[1:], [[0, 1, 0]] * 3, atol=1e-9)
    np.testing.assert_allclose(np.abs(contacts.p_O[:, 1]), 0.035, atol=1e-9)
    assert np.all((contacts.closure > 0) & (contacts.closure < 1))


def test_the_box_grasp_chosen_constrains_more_than_the_nominal(kinematics):
    # Turned 70 degrees: the nominal pinch puts the thumb and the fingers on
    # one line across the faces, so the turn about that line is free besides
    # the slide along the faces.
    sequencer = _sequencer(kinematics, BOX)
    ranked = sequencer.choose(_at(70.0))
    nominal = next(r for r, _, _ in ranked if r["pinch_offset_m"] == 0.0
                   and r["grasp_height_m"] == 0.06)
    assert set(nominal["free_directions"]) == {
        "translation along the object's y", "rotation about the object's z"}
    chosen, _, score = ranked[0]
    assert score.feasible
    assert chosen["free_directions"] == ["translation along the object's y"]
    assert chosen["pinch_offset_m"] != 0.0


def test_every_can_grasp_leaves_the_axial_turn_free(kinematics):
    sequencer = _sequencer(kinematics, object_shape("can"))
    ranked = sequencer.choose(_at(0.0))
    assert len(ranked) >= 6
    for record, _, score in ranked:
        assert score.feasible
        assert record["free_directions"] == ["rotation about the object's z"]


def test_an_infeasible_prediction_is_ranked_last(kinematics):
    # The box turned so that it is wider than the hand's reach on the
    # thumb's side for some pinch lines: those rank after the feasible ones.
    sequencer = _sequencer(kinematics, BOX)
    for yaw in (0.0, 45.0, 70.0):
        feasible = [s.feasible for _, _, s in sequencer.choose(_at(yaw))]
        assert feasible == sorted(feasible, reverse=True)


def test_felt_contacts_move_the_estimate_to_meet_them(kinematics):
    sequencer = _sequencer(kinematics, BOX)
    _, grasp, _ = sequencer.choose(_at(0.0))[0]
    X_PO_true = grasp.X_WP_grasp.inverse() @ _at(0.0)
    # The object really sits 12 mm towards the thumb (-y_P) of the estimate:
    # the thumb touched where the truth has its face, the fingers found
    # nothing before the close ended.
    X_PO_estimate = RigidTransform(X_PO_true.rotation(),
                                   X_PO_true.translation() + [0.0, 0.012, 0.0])
    truth = predict_contacts(BOX, X_PO_true, sequencer._closures, sequencer._p_PT,
                             hand.TIP_RADIUS)
    felt = np.full(4, np.nan)
    felt[0] = truth.closure[0]
    s = felt_shift(BOX, X_PO_estimate, sequencer._closures, sequencer._p_PT,
                   hand.TIP_RADIUS, felt, np.array([0.0, 1.0, 0.0]),
                   swept_to=truth.closure[1] - 0.02)
    assert s == pytest.approx(-0.012, abs=1.5e-3)
    assert felt_shift(BOX, X_PO_estimate, sequencer._closures, sequencer._p_PT,
                      hand.TIP_RADIUS, np.full(4, np.nan),
                      np.array([0.0, 1.0, 0.0])) is None


def test_score_names_what_is_free_on_the_robot_s_own_model(kinematics):
    # The hull of points (as the station passes the acquired model) scores
    # as the exact shape does.
    sequencer = _sequencer(kinematics, BOX)
    _, grasp, exact = sequencer.choose(_at(0.0))[0]
    rng = np.random.default_rng(0)
    points = rng.uniform(-SIDES / 2, SIDES / 2, (4000, 3))
    axis = rng.integers(0, 3, len(points))
    points[np.arange(len(points)), axis] = np.sign(
        points[np.arange(len(points)), axis]) * SIDES[axis] / 2
    from fusion_systems.grasping import shape_of_points
    sampled = shape_of_points("box", points + [0, 0, SIDES[2] / 2])
    X_PO = grasp.X_WP_grasp.inverse() @ _at(0.0)
    score = score_grasp(sampled, X_PO, sequencer._closures, sequencer._p_PT,
                        hand.TIP_RADIUS)
    assert score.free_directions == exact.free_directions


def test_a_probe_of_the_near_face_leaves_the_pinched_box_nothing_free(kinematics):
    # The pinch across the box's y faces leaves the slide along x (the
    # approach) free; the middle fingertip, curled onto the palm's centre
    # line, meets the near face (x = -25 mm in O) head on, and with its
    # contact nothing is free.
    sequencer = GraspSequencer(GraspControllerConfig(probe_finger="middle"), BOX,
                               kinematics=kinematics, p_WBase=np.zeros(3))
    record, grasp, score = sequencer.choose(_at(0.0))[0]
    assert record["free_directions"] == ["translation along the object's x"]
    assert record["probe"]["planned"] and record["probe"]["free_directions_after"] == []
    X_PO = grasp.X_WP_grasp.inverse() @ _at(0.0)
    travel = sequencer.config.pregrasp_distance
    probe = predict_probe(BOX, X_PO, sequencer._p_PT_probe, hand.TIP_RADIUS, travel)
    assert probe.found[0]
    np.testing.assert_allclose(probe.m_O[0], [-1.0, 0.0, 0.0], atol=1e-9)
    assert probe.p_O[0, 0] == pytest.approx(-SIDES[0] / 2, abs=1e-9)
    # The tip's foremost point reaches the face once the palm has come as
    # far as the face was ahead of it at the pre-grasp (to the sweep's
    # 0.5 mm step).
    face_ahead = X_PO.translation()[0] - SIDES[0] / 2 + travel
    expected = face_ahead - sequencer._p_PT_probe[0] - hand.TIP_RADIUS
    assert probe.closure[0] == pytest.approx(expected, abs=0.5e-3 + 1e-9)
    # An object 10 mm further away is touched 10 mm later: the controller's
    # correction of its estimate along the approach.
    X_PO_far = RigidTransform(X_PO.rotation(), X_PO.translation() + [0.01, 0.0, 0.0])
    far = predict_probe(BOX, X_PO_far, sequencer._p_PT_probe, hand.TIP_RADIUS, travel)
    assert far.closure[0] - probe.closure[0] == pytest.approx(0.01, abs=0.5e-3 + 1e-9)
