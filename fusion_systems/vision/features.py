"""SIFT features (Lowe 2004) through OpenCV: on an image (``extract_sift``)
or on the crop around a region, enlarged when small (``detect_features``, as
recognition and the models' keypoints compute them), optionally on an image
whose brightness has been equalised first."""

from __future__ import annotations

import math

import cv2
import numpy as np

# Brightness equalisation: the region's mean brought to mid-grey (what a
# camera's auto exposure does for its metering region), then
# contrast-limited adaptive histogram equalisation (CLAHE, Zuiderveld 1994,
# in Graphics Gems IV) on tiles of about this many pixels, a size fixed in
# the image so that a model's views and a test image's crop are equalised
# alike, with the clip limit of OpenCV's CLAHE tutorial.
EQUALISE_TILE_PX = 64
EQUALISE_CLIP_LIMIT = 2.0
_MID_GREY = 128.0


def equalise_brightness(gray: np.ndarray, mask: np.ndarray | None = None, *,
                        tile_px: float = EQUALISE_TILE_PX) -> np.ndarray:
    """A grey image with its brightness equalised: scaled so that the mean
    inside ``mask`` (the whole image if None) is mid-grey, then CLAHE on
    tiles of about ``tile_px`` pixels.

    SIFT's detection threshold is on absolute contrast, so an object lit
    two to four times dimmer than at acquisition loses most of its
    keypoints; the descriptors themselves are normalised.

    Args:
        gray: (H, W) uint8 image.
        mask: optional (H, W) mask of the region metered.
        tile_px: CLAHE's tile edge in pixels of ``gray``.

    Returns:
        The (H, W) uint8 image.
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"gray must be (H, W) uint8, got {gray.dtype} {gray.shape}")
    if not tile_px > 0:
        raise ValueError(f"tile_px must be positive, got {tile_px!r}")
    metered = gray if mask is None else gray[np.asarray(mask) != 0]
    mean = float(np.mean(metered)) if metered.size else 0.0
    scaled = np.clip(np.rint(gray * (_MID_GREY / max(mean, 1.0))), 0, 255)
    grid = (max(1, math.ceil(gray.shape[1] / tile_px)),
            max(1, math.ceil(gray.shape[0] / tile_px)))
    clahe = cv2.createCLAHE(clipLimit=EQUALISE_CLIP_LIMIT, tileGridSize=grid)
    return clahe.apply(scaled.astype(np.uint8))


def extract_sift(rgb: np.ndarray, mask: np.ndarray | None = None, *,
                 n_features: int = 0, equalise: bool = False,
                 tile_px: float = EQUALISE_TILE_PX
                 ) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints and descriptors of an RGB image.

    Args:
        rgb: (H, W, 3) or (H, W, 4) uint8 image (RGB or RGBA).
        mask: optional (H, W) mask; features are kept where it is non-zero.
        n_features: keep at most this many (0: all).
        equalise: run SIFT on ``equalise_brightness`` of the grey image,
            metered inside ``mask``; a model's features and the features
            matched against them must agree on this.
        tile_px: the equalisation's tile edge in pixels of ``rgb`` (larger
            for an enlarged crop).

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
    if equalise:
        gray = equalise_brightness(gray, mask, tile_px=tile_px)
    sift = cv2.SIFT_create(nfeatures=n_features)
    keypoints, descriptors = sift.detectAndCompute(gray, mask)
    if descriptors is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    points = np.array([k.pt for k in keypoints], dtype=np.float32)
    return points.reshape(-1, 2), descriptors.astype(np.float32)


def detect_features(rgb: np.ndarray, mask: np.ndarray, *,
                    upsample_below: int = 200, margin: int = 8,
                    equalise: bool = False
                    ) -> tuple[np.ndarray, np.ndarray]:
    """SIFT features inside ``mask``, computed on the crop around it.

    A crop smaller than ``upsample_below`` pixels on its longer side is
    enlarged 2x first: a small object (the tuna can is about 90 x 70 pixels)
    then gives several times more features. ``equalise``: SIFT on the
    brightness-equalised crop (``equalise_brightness``, its tiles
    as large in the image as without the enlargement).

    Returns:
        ``(keypoints_px, descriptors)`` in full-image pixel coordinates.
    """
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    top, left = max(rows.min() - margin, 0), max(cols.min() - margin, 0)
    bottom, right = rows.max() + margin + 1, cols.max() + margin + 1
    crop = np.ascontiguousarray(rgb[top:bottom, left:right, :3])
    crop_mask = (np.asarray(mask[top:bottom, left:right]) != 0).astype(np.uint8)
    scale = 2 if max(crop.shape[:2]) < upsample_below else 1
    if scale > 1:
        crop = cv2.resize(crop, None, fx=scale, fy=scale,
                          interpolation=cv2.INTER_LINEAR)
        crop_mask = cv2.resize(crop_mask, None, fx=scale, fy=scale,
                               interpolation=cv2.INTER_NEAREST)
    uv, descriptors = extract_sift(crop, crop_mask, equalise=equalise,
                                   tile_px=EQUALISE_TILE_PX * scale)
    # Pixel centres: x_crop = (x_scaled + 0.5) / scale - 0.5.
    uv = (uv + 0.5) / scale - 0.5 + np.array([left, top], np.float32)
    return uv.astype(np.float32), descriptors
