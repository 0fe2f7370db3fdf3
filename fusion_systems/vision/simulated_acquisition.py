"""Acquiring a catalogue object's model in simulation: render, add the
sensor's noise, acquire (``acquisition.acquire_model``, which sees only the
images and the believed camera poses).

The K views come from K camera poses around the object (a second camera,
or the robot carrying one): the first is the given camera's, the others that
pose turned about the vertical axis through the object by 360 k / K deg.

``acquire_resting_poses`` acquires one model per distinct resting pose
(``realistic_scenes.distinct_resting_poses``), as an operator would put the
object down on each side in turn: a database of them shows recognition the
faces that an upright acquisition never sees (a can's lid, a box's back).
"""

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraConfig

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.acquisition import (AcquisitionReport,
                                               AcquisitionView, acquire_model,
                                               true_X_BO)
from fusion_systems.vision.calibration import inject_calibration_error
from fusion_systems.vision.camera import camera_X_WC, kinect_camera_config
from fusion_systems.vision.colour_noise import add_colour_noise
from fusion_systems.vision.config import (AcquisitionConfig, ColourNoiseConfig,
                                          DepthNoiseConfig)
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.realistic_scenes import (distinct_resting_poses,
                                                    pose_on_table, resting_poses)
from fusion_systems.vision.scene import render_scene

# Where the object stands for acquisition by default (W: z up, table z = 0).
DEFAULT_X_WB_ACQUISITION = RigidTransform([0.5, 0.0, 0.0])

# How far off the robot believes each later view's camera pose, relative to
# the first, when it carries the camera round the object: its arm's forward
# kinematics at the hand, millimetres and half a degree (the scenarios'
# kinematic model, 0.5 mm and 0.3 deg off at each joint after Nubiola and
# Bonev 2013, leaves the palm 4.0 mm and 0.53 deg off on Default's seed).
CARRIED_VIEW_ERROR = (0.005, np.radians(0.5))


def acquisition_camera_poses(X_WC: RigidTransform, p_W_centre: np.ndarray,
                             views: int) -> list[RigidTransform]:
    """``views`` camera poses: ``X_WC`` turned about the vertical axis
    through ``p_W_centre`` by 360 k / views deg, k = 0 .. views - 1."""
    if not (isinstance(views, int) and views >= 1):
        raise ValueError(f"views must be an int >= 1, got {views!r}")
    centre = RigidTransform(np.asarray(p_W_centre, float))
    return [centre @ RigidTransform(RotationMatrix.MakeZRotation(
        2 * np.pi * k / views)) @ centre.inverse() @ X_WC for k in range(views)]


def carried_camera_beliefs(X_WC_believed_first: RigidTransform,
                           X_WC_true: Sequence[RigidTransform],
                           seed=0) -> list[RigidTransform]:
    """The robot's belief of each view's camera pose when it carries one
    camera round the object: the first view's belief (its calibration,
    errors and all), and each later view that belief moved as the camera
    truly moved, off by ``CARRIED_VIEW_ERROR`` (its direction and axis
    drawn from ``(seed, k)``): the views share the calibration's error and
    differ by the arm's.

    Raises:
        ValueError: ``X_WC_true`` is not a non-empty sequence of
            RigidTransforms, or ``X_WC_believed_first`` is not one.
    """
    X_WC_true = list(X_WC_true)
    if not X_WC_true or not all(isinstance(X, RigidTransform)
                                for X in [X_WC_believed_first, *X_WC_true]):
        raise ValueError("carried_camera_beliefs needs X_WC_believed_first, a "
                         "RigidTransform, and X_WC_true, a non-empty sequence "
                         f"of them; got {X_WC_believed_first!r}, {X_WC_true!r}")
    X_CW_first = X_WC_true[0].inverse()
    return [X_WC_believed_first] + [
        inject_calibration_error(X_WC_believed_first @ X_CW_first @ X,
                                 *CARRIED_VIEW_ERROR, seed=[seed, k])
        for k, X in enumerate(X_WC_true[1:], start=1)]


def acquire_object(name: str, *, views: int = 1,
                   X_WC_believed: Sequence[RigidTransform],
                   camera_config: CameraConfig | None = None,
                   X_WB: RigidTransform = DEFAULT_X_WB_ACQUISITION,
                   depth_noise: DepthNoiseConfig | None = None,
                   colour_noise: ColourNoiseConfig | None = None,
                   config: AcquisitionConfig | None = None,
                   model_name: str | None = None, seed: int = 0,
                   X_WC_true: Sequence[RigidTransform] | None = None
                   ) -> tuple[ObjectModel, AcquisitionReport]:
    """Renders the catalogue object ``name`` alone on the table at ``X_WB``
    from ``views`` camera poses (``acquisition_camera_poses`` of the
    camera's), adds the depth noise and acquires its model.

    Args:
        name: a catalogue object (``fusion_systems.objects.OBJECT_NAMES``).
        views: how many views.
        X_WC_believed: the robot's belief of each of the ``views`` true
            camera poses (its calibration; e.g. the checkerboard's, or
            ``calibration.inject_calibration_error`` of the truth).
        camera_config: the camera; ``kinect_camera_config()`` if None.
        X_WB: the object's true pose at acquisition (simulator only).
        depth_noise: the sensor's depth noise; the Kinect's if None.
        colour_noise: the colour sensor's noise and blur; none if None.
        config: the acquisition's options.
        model_name: the model's name (default ``name``).
        X_WC_true: the true camera pose of each view (simulator only; fixed
            cameras such as a second one); default: the camera's turned
            about the object (``acquisition_camera_poses``).
        seed: seed of the depth noise (view k draws from (seed, k)) and of
            the colour noise (from (seed, k, 1)).

    Returns:
        ``(model, report)``.  For scoring only, ``model.metadata["X_BO"]``
        is the model frame O in the object's body frame B (``true_X_BO``
        through the first view) and ``["X_WB_acquisition"]`` the object's
        true pose then.
    """
    camera_config = kinect_camera_config() if camera_config is None else camera_config
    if X_WC_true is None:
        X_WC_true = acquisition_camera_poses(camera_X_WC(camera_config),
                                             X_WB.translation(), views)
    X_WC_true = list(X_WC_true)
    if len(X_WC_true) != views:
        raise ValueError(f"X_WC_true must hold {views} pose(s), one per view, "
                         f"got {len(X_WC_true)}")
    X_WC_believed = list(X_WC_believed)
    if len(X_WC_believed) != views or not all(
            isinstance(X, RigidTransform) for X in X_WC_believed):
        raise ValueError(f"X_WC_believed must be {views} RigidTransform(s), "
                         f"one per view, got {X_WC_believed!r}")
    noise = DepthNoiseConfig() if depth_noise is None else depth_noise
    acquisition_views = []
    for k, (X_true, X_believed) in enumerate(zip(X_WC_true, X_WC_believed)):
        view = render_scene([(name, X_WB)], camera=camera_config, X_WC=X_true,
                            checkerboard=False)
        depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fy,
                                config=noise, rng=np.random.default_rng([seed, k]))
        rgb = view.rgb if colour_noise is None else add_colour_noise(
            view.rgb, config=colour_noise, rng=np.random.default_rng([seed, k, 1]))
        acquisition_views.append(AcquisitionView(rgb, depth,
                                                 view.intrinsics, X_believed))
    model, report = acquire_model(acquisition_views, name=model_name or name,
                                  config=config, metadata={
                                      "object": name, "depth_noise_seed": seed})
    X_BO = true_X_BO(X_WB, X_WC_true[0], report.views[0].X_CO)
    metadata = dict(model.metadata, X_BO=X_BO.GetAsMatrix4().tolist(),
                    X_WB_acquisition=X_WB.GetAsMatrix4().tolist())
    return dataclasses.replace(model, metadata=metadata), report


def acquire_resting_poses(name: str, *, min_angle_deg: float = 75.0,
                          seed: int = 0, **kwargs
                          ) -> list[tuple[ObjectModel, AcquisitionReport]]:
    """``acquire_object`` of the object put down in each of its distinct
    resting poses (``realistic_scenes.distinct_resting_poses(name,
    min_angle_deg=)``, upright first), each time with its footprint centred
    at ``DEFAULT_X_WB_ACQUISITION``'s place and the same cameras.

    Args:
        name: a catalogue object.
        min_angle_deg: how far apart the poses' faces down are.
        seed: placement k (the k-th pose acquired) draws its noise from
            ``seed + k``.
        kwargs: the other arguments of ``acquire_object`` but ``X_WB`` and
            ``model_name``; by default ``X_WC_true`` circles the footprint's
            centre (``acquisition_camera_poses`` about it), as
            ``acquire_object``'s cameras circle an upright object's.

    Returns:
        ``(model, report)`` per pose; model k is named
        ``f"{name}@rest{i}"``, ``i`` its index in
        ``realistic_scenes.resting_poses(name)`` (also
        ``metadata["resting_pose"]``); ``metadata["object"]`` is ``name``.
    """
    for forbidden in ("X_WB", "model_name"):
        if forbidden in kwargs:
            raise TypeError(f"acquire_resting_poses sets {forbidden} itself")
    p_W_place = DEFAULT_X_WB_ACQUISITION.translation()
    if kwargs.get("X_WC_true") is None:
        # The cameras circle the footprint's centre, whatever the pose.
        config = kwargs.get("camera_config") or kinect_camera_config()
        kwargs["X_WC_true"] = acquisition_camera_poses(
            camera_X_WC(config), p_W_place, kwargs.get("views", 1))
    acquired = []
    for k, i in enumerate(distinct_resting_poses(name, min_angle_deg=min_angle_deg)):
        model, report = acquire_object(
            name, X_WB=pose_on_table(name, resting_poses(name)[i], p_W_place[:2]),
            model_name=f"{name}@rest{i}", seed=seed + k, **kwargs)
        acquired.append((dataclasses.replace(
            model, metadata=dict(model.metadata, resting_pose=i)), report))
    return acquired
