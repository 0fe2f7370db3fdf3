"""The object model kept in the model database (paper Section III-A)."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ObjectModel:
    """One object as the vision system knows it.

    Attributes:
        name: unique model name.
        points_O: (N, 3) surface points in the model frame O, metres.
        normals_O: (N, 3) unit outward normals at ``points_O``.
        colour_view: (H, W, 3) uint8 RGB image the model was acquired from.
        keypoints_px: (K, 2) float32 SIFT keypoint pixel coordinates (u, v)
            in ``colour_view``.
        descriptors: (K, 128) float32 SIFT descriptors.
        keypoints_O: (K, 3) 3D position of each keypoint in O, metres.
        created: ISO 8601 creation time (UTC).
        metadata: JSON-serialisable provenance (e.g. the acquisition
            camera, or in simulation the true pose of O in the object body,
            ``"X_BO"`` as a 4x4 list, used only for evaluation).
        sigmas_O: (N,) standard deviation (m) of each of ``points_O``'s own
            error along its normal, as the acquisition knows it (the depth
            noise where a view saw the sample, a larger guess where none
            did); None: unknown, the samples taken as the true surface.
    """

    name: str
    points_O: np.ndarray
    normals_O: np.ndarray
    colour_view: np.ndarray
    keypoints_px: np.ndarray
    descriptors: np.ndarray
    keypoints_O: np.ndarray
    created: str
    metadata: dict = dataclasses.field(default_factory=dict)
    sigmas_O: np.ndarray | None = None
