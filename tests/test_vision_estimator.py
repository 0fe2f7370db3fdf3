import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from fusion_systems.systems.vision_estimator import (NO_ESTIMATE_YET, NO_IMAGE,
                                                      VisionPoseEstimator,
                                                      VisionPoseEstimatorConfig)
from fusion_systems.vision.depth_noise import DepthNoiseConfig
from fusion_systems.vision.reference_model import build_reference_model
from fusion_systems.vision.scene import render_scene

X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, -0.7), [0.49, -0.01, 0.0])


@pytest.fixture(scope="module")
def setup():
    model = build_reference_model("can", n_views=8)
    view = render_scene([("can", X_WO)])
    return model, view


def images(rgb, depth):
    h, w = depth.shape
    color = ImageRgba8U(w, h)
    color.mutable_data[:, :, :3] = rgb
    color.mutable_data[:, :, 3] = 255
    z = ImageDepth32F(w, h)
    z.mutable_data[:, :, 0] = depth
    return color, z


def updated(system, color, depth, time=0.0):
    context = system.CreateDefaultContext()
    context.SetTime(time)
    system.GetInputPort("color_image").FixValue(context, AbstractValue.Make(color))
    system.GetInputPort("depth_image").FixValue(context, AbstractValue.Make(depth))
    system.ExecuteForcedEvents(context)  # runs the periodic update once
    return context


def test_ports_and_no_feedthrough(setup):
    model, view = setup
    system = VisionPoseEstimator([model], view.intrinsics.camera_info, view.X_WC)
    for name in ("model_name", "X_WO", "confidence", "status", "valid", "result"):
        system.GetOutputPort(name)
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    assert system.GetOutputPort("status").Eval(context) == NO_ESTIMATE_YET
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    assert system.period == pytest.approx(0.1)


def test_estimate_from_fixed_images(setup):
    model, view = setup
    config = VisionPoseEstimatorConfig(depth_noise=DepthNoiseConfig(), seed=3)
    system = VisionPoseEstimator([model], view.intrinsics, view.X_WC, config=config)
    # Through the simulator: the periodic update at t = 0 fills the state.
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    color, depth = images(view.rgb, view.depth)
    system.GetInputPort("color_image").FixValue(context, AbstractValue.Make(color))
    system.GetInputPort("depth_image").FixValue(context, AbstractValue.Make(depth))
    simulator.AdvanceTo(0.05)
    assert system.GetOutputPort("status").Eval(context) == "ok"
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0
    assert system.GetOutputPort("model_name").Eval(context) == "can"
    assert system.GetOutputPort("confidence").Eval(context)[0] >= 6
    X = system.GetOutputPort("X_WO").Eval(context)
    assert np.linalg.norm(X.translation() - X_WO.translation()) < 0.005
    axis_error = np.arccos(min(1.0, X.rotation().col(2) @ X_WO.rotation().col(2)))
    assert np.degrees(axis_error) < 2.0
    assert system.GetOutputPort("result").Eval(context).success


def test_blank_image_gives_a_failure_status(setup):
    model, view = setup
    system = VisionPoseEstimator([model], view.intrinsics, view.X_WC)
    context = updated(system, *images(np.zeros_like(view.rgb), view.depth))
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    status = system.GetOutputPort("status").Eval(context)
    assert status in ("no features", "too few matches")
    assert system.GetOutputPort("confidence").Eval(context)[0] == 0.0
    # Wrong image sizes do not raise either.
    small = images(view.rgb[:240, :320], view.depth[:240, :320])
    context = updated(system, *small)
    assert system.GetOutputPort("status").Eval(context).startswith("image size")
    # An empty frame (the camera gated off) says so.
    empty = (ImageRgba8U(), ImageDepth32F())
    context = updated(system, *empty)
    assert system.GetOutputPort("status").Eval(context) == NO_IMAGE
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0


def test_bad_construction(setup):
    model, view = setup
    with pytest.raises(ValueError, match="models"):
        VisionPoseEstimator([], view.intrinsics, view.X_WC)
    with pytest.raises(ValueError, match="period"):
        VisionPoseEstimatorConfig(period=0.0)


def test_accessors_name_the_ports(setup):
    model, view = setup
    system = VisionPoseEstimator([model], view.intrinsics, view.X_WC)
    for name in ("color_image", "depth_image"):
        assert getattr(system, f"get_{name}_input_port")().get_name() == name
    for name in ("model_name", "X_WO", "confidence", "status", "valid",
                 "covariance", "result"):
        assert getattr(system, f"get_{name}_output_port")().get_name() == name
    before = system.get_covariance_output_port().Eval(
        system.CreateDefaultContext())
    assert np.all(np.isinf(np.diag(before)))


def _covariance(setup, sigma_m, sigma_deg):
    model, view = setup
    config = VisionPoseEstimatorConfig(calibration_sigma_m=sigma_m,
                                       calibration_sigma_rad=np.radians(sigma_deg))
    system = VisionPoseEstimator([model], view.intrinsics, view.X_WC, config=config)
    context = updated(system, *images(view.rgb, view.depth))
    assert system.get_valid_output_port().Eval(context)[0] == 1.0
    return system.get_covariance_output_port().Eval(context)


def test_covariance_is_symmetric_psd_and_grows_with_calibration_sigma(setup):
    small = _covariance(setup, 0.0, 0.0)
    large = _covariance(setup, 0.02, 2.0)
    for covariance in (small, large):
        assert covariance.shape == (6, 6)
        np.testing.assert_allclose(covariance, covariance.T, atol=1e-15)
        assert np.linalg.eigvalsh(covariance).min() > 0
    # The calibration's share is PSD and adds to every direction.
    assert np.linalg.eigvalsh(large - small).min() > -1e-12
    # 2 deg per axis: the rotation sigma is at least that, and the lever arm
    # of the camera at about 0.6 m turns it into centimetres of translation.
    assert np.sqrt(np.diag(large)[:3]).min() >= np.radians(2.0) - 1e-9
    assert np.sqrt(np.diag(large)[3:]).max() > 0.02
    # Without calibration error a feature-rich view fixes the can to about
    # a millimetre (rad: its axis; the turn about it from the texture).
    assert np.sqrt(np.diag(small)[3:]).max() < 0.002


def test_two_cameras_fuse_their_poses(setup):
    """A second camera on the other side of the table: each camera's
    believed pose off in its own way, the fused position lies between the
    two cameras' estimates and its covariance is below either's."""
    model, view = setup
    p_W, target = np.array([0.92, 0.0, 0.55]), np.array([0.5, -0.1, 0.03])
    from fusion_systems.vision.camera import look_at
    from fusion_systems.vision.calibration import inject_calibration_error
    X_WC1 = look_at(p_W, target)
    other = render_scene([("can", X_WO)], X_WC=X_WC1)
    believed = [inject_calibration_error(view.X_WC, 0.01, 0.0, seed=0),
                inject_calibration_error(X_WC1, 0.01, 0.0, seed=1)]
    one = VisionPoseEstimator([model], view.intrinsics, believed[0])
    two = VisionPoseEstimator([model], view.intrinsics, believed[0],
                              more_cameras=[(other.intrinsics, believed[1])])
    assert two.GetInputPort("color_image_1") and two.GetInputPort("depth_image_1")
    context = two.CreateDefaultContext()
    for suffix, v in (("", view), ("_1", other)):
        color, depth = images(v.rgb, v.depth)
        two.GetInputPort(f"color_image{suffix}").FixValue(context, AbstractValue.Make(color))
        two.GetInputPort(f"depth_image{suffix}").FixValue(context, AbstractValue.Make(depth))
    two.ExecuteForcedEvents(context)
    assert two.get_valid_output_port().Eval(context)[0] == 1.0
    each = [two.Estimate(context, k) for k in (0, 1)]
    assert all(r.success for r in each)
    fused = two.get_X_WO_output_port().Eval(context).translation()
    a, b = (r.X_WO.translation() for r in each)
    # Between the two along the line joining them, and near it.
    s = (fused - a) @ (b - a) / ((b - a) @ (b - a))
    assert 0.0 < s < 1.0
    assert np.linalg.norm(a + s * (b - a) - fused) < 0.25 * np.linalg.norm(b - a)
    covariance = two.get_covariance_output_port().Eval(context)
    single = one.Covariance(each[0])
    assert np.trace(covariance[3:, 3:]) < np.trace(single[3:, 3:])


def test_fuse_poses_weighs_by_information():
    from fusion_systems.vision.uncertainty import fuse_poses
    A = RigidTransform(RollPitchYaw(0.0, 0.0, 0.2), [0.5, 0.0, 0.0])
    B = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.5, 0.03, 0.0])
    X, covariance = fuse_poses([A, B], [np.eye(6) * 1e-4, np.eye(6) * 3e-4])
    # Three times the information in A: a quarter of the way to B.
    np.testing.assert_allclose(X.translation(), [0.5, 0.0075, 0.0], atol=1e-9)
    assert RollPitchYaw(X.rotation()).yaw_angle() == pytest.approx(0.25, abs=1e-6)
    np.testing.assert_allclose(np.diag(covariance), 0.75e-4, rtol=1e-6)
    with pytest.raises(ValueError, match="one 6x6 covariance per pose"):
        fuse_poses([A], [])
