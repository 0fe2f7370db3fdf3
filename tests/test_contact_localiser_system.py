"""ContactLocaliser alone, with FixValue inputs."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia, WeldJoint
from pydrake.systems.analysis import Simulator

from fusion_systems.contact_sensing import Ellipsoid, Sphere
from fusion_systems.systems.contact_localiser import ContactLocaliser, ContactLocaliserConfig

X_TS = [RigidTransform(), RigidTransform(RollPitchYaw(0.2, -0.4, 1.0), [0.003, 0.0, -0.002])]
SURFACES = [Sphere(0.01, (0.005, 0.0, 0.0)), Ellipsoid((0.008, 0.01, 0.012), (0.0, 0.0, 0.004))]
INFOS = [("thumb", "thumb_ft", "thumb_tip", SURFACES[0]),
         ("index", "index_ft", "index_tip", SURFACES[1])]


def _plant():
    plant = MultibodyPlant(1e-3)
    M = SpatialInertia.SolidSphereWithMass(0.01, 0.01)
    palm = plant.AddRigidBody("palm", M)
    for (finger, joint, tip_name, _), X in zip(INFOS, X_TS):
        distal = plant.AddRigidBody(f"{finger}_distal", M)
        plant.WeldFrames(palm.body_frame(), distal.body_frame(),
                         RigidTransform([0.05, 0.02 * len(finger), 0.0]))
        tip = plant.AddRigidBody(tip_name, M)
        S = plant.AddFrame(FixedOffsetFrame(f"{finger}_S", tip.body_frame(), X))
        plant.AddJoint(WeldJoint(joint, distal.body_frame(), S,
                                 RigidTransform(RollPitchYaw(0.1, 0.5, 0.0), [0, 0, 0.03])))
    plant.Finalize()
    return plant


def _body_poses(plant, X_WPalm):
    context = plant.CreateDefaultContext()
    plant.SetFreeBodyPose(context, plant.GetBodyByName("palm"), X_WPalm)
    return list(plant.get_body_poses_output_port().Eval(context)), context


def _contact_wrench(surface, p_SC, f_S):
    return np.r_[np.cross(p_SC, f_S), f_S]


def test_localises_in_palm_and_world_frames():
    plant = _plant()
    system = ContactLocaliser(plant, INFOS)
    context = system.CreateDefaultContext()
    X_WPalm = RigidTransform(RollPitchYaw(0.3, 0.2, -0.7), [0.4, 0.1, 0.3])
    poses, plant_context = _body_poses(plant, X_WPalm)
    # Thumb: 2 N pushing the +x pole of its sphere; index: below threshold.
    p_SC = np.array([0.015, 0.0, 0.0])
    wrenches = np.r_[_contact_wrench(SURFACES[0], p_SC, [-2.0, 0.3, 0.1]),
                     0, 0, 0, 0.05, 0.0, -0.1]
    system.wrenches_input.FixValue(context, wrenches)
    system.body_poses_input.FixValue(context, poses)
    # From state: nothing until the periodic update runs.
    assert not any(system.HasDirectFeedthrough(i, j) for i in range(2)
                   for j in range(system.num_output_ports()))
    np.testing.assert_array_equal(system.valid_output.Eval(context), 0.0)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.0)
    np.testing.assert_array_equal(system.valid_output.Eval(context), [1.0, 0.0])
    assert system.reasons_output.Eval(context) == ("ok", "force below min_force")

    frame_S = plant.GetFrameByName("thumb_S")
    palm = plant.GetBodyByName("palm").body_frame()
    X_PS = frame_S.CalcPose(plant_context, palm)
    X_WS = frame_S.CalcPoseInWorld(plant_context)
    np.testing.assert_allclose(system.p_PC_output.Eval(context)[:3], X_PS @ p_SC, atol=1e-12)
    np.testing.assert_allclose(system.p_WC_output.Eval(context)[:3], X_WS @ p_SC, atol=1e-12)
    np.testing.assert_allclose(system.n_PC_output.Eval(context)[:3],
                               X_PS.rotation() @ [1.0, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(system.n_PC_output.Eval(context)[3:], 0.0)
    np.testing.assert_allclose(system.torsion_output.Eval(context), 0.0, atol=1e-12)
    for i, finger in enumerate(("thumb", "index")):
        X_PSi = plant.GetFrameByName(f"{finger}_S").CalcPose(plant_context, palm)
        np.testing.assert_allclose(system.fingertip_p_PT_output.Eval(context)[3 * i:3 * i + 3],
                                   X_PSi @ np.asarray(SURFACES[i].center), atol=1e-12)
    # The invalid finger reports its tip centre, never NaN.
    np.testing.assert_allclose(system.p_PC_output.Eval(context)[3:],
                               system.fingertip_p_PT_output.Eval(context)[3:])


def test_ellipsoid_finger_threshold_and_rate():
    plant = _plant()
    config = ContactLocaliserConfig(period=0.05, min_force=1.0)
    system = ContactLocaliser(plant, INFOS, config=config)
    context = system.CreateDefaultContext()
    poses, plant_context = _body_poses(plant, RigidTransform())
    p_SC = np.array([0.0, 0.0, 0.016])  # the ellipsoid's top
    system.wrenches_input.FixValue(
        context, np.r_[np.zeros(6), _contact_wrench(SURFACES[1], p_SC, [0.1, 0.0, -0.8])])
    system.body_poses_input.FixValue(context, poses)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.01)
    assert system.reasons_output.Eval(context)[1] == "force below min_force"
    system.wrenches_input.FixValue(
        context, np.r_[np.full(6, np.nan), _contact_wrench(SURFACES[1], p_SC, [0.1, 0.0, -1.6])])
    simulator.AdvanceTo(0.04)  # the next update is at 0.05 s
    assert system.reasons_output.Eval(context)[1] == "force below min_force"
    simulator.AdvanceTo(0.0501)  # updates at t act on the step after t
    assert system.reasons_output.Eval(context) == ("wrench is not finite", "ok")
    X_PS = plant.GetFrameByName("index_S").CalcPose(
        plant_context, plant.GetBodyByName("palm").body_frame())
    np.testing.assert_allclose(system.p_PC_output.Eval(context)[3:], X_PS @ p_SC, atol=1e-9)
    np.testing.assert_allclose(system.torsion_output.Eval(context), 0.0, atol=1e-12)
    assert np.all(np.isfinite(system.p_PC_output.Eval(context)))


def test_rejects_bad_arguments():
    plant = _plant()
    with pytest.raises(ValueError, match="surface"):
        ContactLocaliser(plant, [("thumb", "thumb_ft", "thumb_tip")])
    with pytest.raises(ValueError, match="palm_body_name"):
        ContactLocaliser(plant, INFOS, palm_body_name="hand")
    with pytest.raises(ValueError, match="min_force"):
        ContactLocaliserConfig(min_force=-1)
    with pytest.raises(ValueError, match="config"):
        ContactLocaliser(plant, INFOS, config=None)
