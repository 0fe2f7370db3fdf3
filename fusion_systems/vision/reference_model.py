"""Reference object models from rendered views of an object at a known pose.

The database's models normally come from single-view acquisition
(``fusion_systems.vision.acquisition``); in simulation the exact surface is
known, so a reference model takes its points from the catalogue
(``object_surface_points``) and its SIFT keypoints
(``features.detect_features``: ``extract_sift`` on the object's crop, as
recognition computes them) from a few rendered views of the object standing on the table at known poses, turned about its
vertical axis so that every side is seen (the can may face the camera with
any side).  Each keypoint inside the object's label mask is lifted with the
rendered depth into C, then into O through the known ``X_WO`` and the
camera's ``X_WC``; keypoints whose depth falls off the object (silhouette
edges) are dropped.
"""

from __future__ import annotations

import datetime

import cv2
import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.sensors import CameraConfig
from scipy.spatial import cKDTree

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.objects import OBJECT_NAMES, object_surface_points
from fusion_systems.vision.camera import backproject
from fusion_systems.vision.features import detect_features
from fusion_systems.vision.scene import render_scene

# Where the reference views put the object (its usual place on the table).
REFERENCE_p_WO = (0.5, 0.0, 0.0)
# A lifted keypoint farther than this from the surface is an edge artefact.
SURFACE_TOLERANCE = 0.004


def build_reference_model(name: str, *, n_views: int = 24,
                          camera: CameraConfig | None = None,
                          n_points: int = 20000, seed: int = 0,
                          equalise_brightness: bool = False) -> ObjectModel:
    """An ``ObjectModel`` of a catalogue object from rendered reference views.

    Args:
        name: one of ``fusion_systems.objects.OBJECT_NAMES``.
        n_views: views at yaw angles 2 pi k / n_views about O's z axis
            (24: every side within 7.5 deg of a view; with 12, within 15
            deg, the mustard bottle's plainer sides gave only 4 to 6
            consistent matches in about a third of its views).
        camera: the camera; ``kinect_camera_config()`` if None.
        n_points: surface points of the model.
        seed: seed of the surface sampling.
        equalise_brightness: SIFT on the brightness-equalised crops (for
            recognition with ``RecognitionOptions.equalise_brightness``).

    Returns:
        The model, in the object frame O.  ``colour_view`` is the views'
        crops around the object side by side (``keypoints_px`` index into
        it); ``metadata`` holds the views' ``X_WO`` and ``X_WC`` (4x4 lists),
        each keypoint's view, and ``"X_BO"`` (identity: the body frame is O).
    """
    if name not in OBJECT_NAMES:
        raise ValueError(f"name must be one of {OBJECT_NAMES}, got {name!r}")
    if not (isinstance(n_views, int) and n_views >= 1):
        raise ValueError(f"n_views must be a positive int, got {n_views!r}")
    points_O, normals_O = object_surface_points(name, n=n_points, seed=seed)
    surface = cKDTree(points_O)
    crops, keypoints_px, descriptors, keypoints_O, views = [], [], [], [], []
    poses = []
    x_offset = 0
    for k in range(n_views):
        X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, 2 * np.pi * k / n_views),
                              REFERENCE_p_WO)
        view = render_scene([(name, X_WO)], camera=camera, checkerboard=False)
        # Eroded so that no descriptor straddles the silhouette.
        mask = cv2.erode(view.mask_of(name).astype(np.uint8),
                         np.ones((5, 5), np.uint8))
        uv, desc = detect_features(view.rgb, mask, equalise=equalise_brightness)
        p_CK = backproject(view.depth, view.intrinsics, uv)
        p_OK = (view.X_WC.inverse() @ X_WO).inverse().multiply(
            np.nan_to_num(p_CK).T).T
        distance, _ = surface.query(p_OK)
        keep = np.isfinite(p_CK).all(axis=1) & (distance < SURFACE_TOLERANCE)
        rows, cols = np.nonzero(mask)
        top, bottom = rows.min(), rows.max() + 1
        left, right = cols.min(), cols.max() + 1
        crops.append(view.rgb[top:bottom, left:right])
        keypoints_px.append(uv[keep] - [left - x_offset, top])
        descriptors.append(desc[keep])
        keypoints_O.append(p_OK[keep])
        views += [k] * int(keep.sum())
        poses.append({"X_WO": X_WO.GetAsMatrix4().tolist(),
                      "X_WC": view.X_WC.GetAsMatrix4().tolist()})
        x_offset += right - left
    height = max(c.shape[0] for c in crops)
    colour_view = np.concatenate(
        [np.pad(c, ((0, height - c.shape[0]), (0, 0), (0, 0))) for c in crops],
        axis=1)
    return ObjectModel(
        name=name, points_O=points_O, normals_O=normals_O,
        colour_view=colour_view,
        keypoints_px=np.concatenate(keypoints_px).astype(np.float32),
        descriptors=np.concatenate(descriptors).astype(np.float32),
        keypoints_O=np.concatenate(keypoints_O),
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(),
        metadata={"source": "reference_views", "object": name, "views": poses,
                  "keypoint_view": views,
                  "sift_equalised": equalise_brightness,
                  "X_BO": np.eye(4).tolist()})
