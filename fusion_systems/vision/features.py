"""SIFT features (Lowe 2004) through OpenCV."""

from __future__ import annotations

import cv2
import numpy as np


def extract_sift(rgb: np.ndarray, mask: np.ndarray | None = None, *,
                 n_features: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints and descriptors of an RGB image.

    Args:
        rgb: (H, W, 3) or (H, W, 4) uint8 image (RGB or RGBA).
        mask: optional (H, W) mask; features are kept where it is non-zero.
        n_features: keep at most this many (0: all).

    Returns:
        ``(keypoints_px, descriptors)``: (K, 2) float32 pixel coordinates
        (u, v) and (K, 128) float32 descriptors; K may be 0.
    """
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise ValueError(
            "rgb must be an (H, W, 3|4) uint8 image, got "
            f"{image.dtype} array of shape {image.shape}")
    gray = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]),
                        cv2.COLOR_RGB2GRAY)
    if mask is not None:
        mask = (np.asarray(mask) != 0).astype(np.uint8)
        if mask.shape != gray.shape:
            raise ValueError(
                f"mask must have shape {gray.shape}, got {mask.shape}")
    sift = cv2.SIFT_create(nfeatures=n_features)
    keypoints, descriptors = sift.detectAndCompute(gray, mask)
    if descriptors is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    points = np.array([k.pt for k in keypoints], dtype=np.float32)
    return points.reshape(-1, 2), descriptors.astype(np.float32)
