"""Model acquisition of an object on a table from one or K RGB-D views
(paper III-A-1; K views are the paper's future work, "a second 3D camera
could provide both a better object model").

Images in, model out: each view is ``(rgb, depth, intrinsics,
X_WC_believed)``, the depth as the sensor measured it (with its noise) and
the camera pose as the robot believes it (its calibration), never the truth.
Per view:

1. back-project the depth image to points in W;
2. find the table plane (seeded RANSAC, ``geometry.fit_plane``, refined by
   least squares on its inliers);
3. cluster the points above the plane (Open3D ``cluster_dbscan``) and pick
   the object's cluster (the one nearest ``seed_px`` in the first view,
   else the largest);
4. refine the object's silhouette by colour segmentation (``cv2.grabCut`` in
   a band around the depth cluster's silhouette);
5. fill the depth inside the silhouette by inpainting (``cv2.inpaint``) from
   the cluster's own depths, then back-project the object's pixels.

Then, for all views together:

6. with K > 1, register each view after the first onto the ones before it
   (seeded, deterministic point-to-plane ICP of the object points from the
   believed camera poses), which removes the views' relative calibration
   error; the first view anchors the model; a view whose registration is
   not accepted (its relative error beyond ``registration_max_correction``,
   for example a second camera with its own centimetres of calibration
   error) is left out of the model, which it would otherwise carve through;
7. extrude every view's object points along the table normal down to the
   table into one voxel grid (each point fills its voxel column from the
   table up to itself);
8. carve away voxels that any view shows to be free space: a voxel whose
   centre projects outside that view's silhouette, or in front of its
   (inpainted) measured depth, is empty;
9. output the boundary voxels of the carved volume, moved half a voxel out
   onto the volume's faces, as the model's surface points, with outward
   normals (Open3D PCA normals, oriented by the gradient of the smoothed
   occupancy), and every view's SIFT keypoints inside its silhouette
   lifted to 3D with its inpainted depth and (registered) camera pose;
10. give each surface point its own error (``ObjectModel.sigmas_O``): a
   point some view saw (facing that camera, inside its silhouette and
   within the carving tolerance of its measured depth) has the sensor's
   depth noise at its range, the least over the views that saw it; a point
   no view saw, the extrusion's guess, ``unseen_sigma_m``.

Accuracy of a single view at 0.6 m with Kinect-like noise: a Chamfer
distance of 1.5-2.5 mm to the true surface for the can and the box- and
can-shaped YCB objects, about 3 mm for the drill, 5-7 mm for the mustard
bottle, whose hidden lower back is wider than anything the camera sees
above it (see ``tests/test_acquisition.py``); views from around the object
carve that hidden back away.

Model frame O (all model quantities are in O): origin at the centre of the
footprint's bounding box on the first view's fitted table plane, +z along
that plane's normal (up, towards the camera), +x along the first camera's
viewing direction projected onto the table, +y = z x x.  The report gives
``X_WO_believed`` (O in the robot's believed W) and, per view, ``X_CO`` (O in
that camera's frame, which is what the view measured): for scoring, the true
pose of O in the object's body is ``true_X_BO(X_WB_true, X_WC_true, X_CO)``.

The hidden back of the object is the extrusion's guess where no view sees
it: an object that is not a prism along the table normal comes out fuller
than it is under an overhang (a handle) and thinner where its hidden part
is wider than what the cameras see above it.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import time

import cv2
import numpy as np
import open3d as o3d
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo
from scipy import ndimage
from scipy.spatial import cKDTree

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.camera import CameraIntrinsics, depth_to_points
from fusion_systems.vision.config import AcquisitionConfig
from fusion_systems.vision.features import detect_features, extract_sift
from fusion_systems.vision.geometry import (fit_plane, icp_point_to_plane,
                                            voxel_downsample)


# The table within this horizontal distance of the object joins the
# registration of the views.
_TABLE_RING_M = 0.15


class AcquisitionError(RuntimeError):
    """The view holds no table plane or no object cluster."""


@dataclasses.dataclass(frozen=True)
class AcquisitionView:
    """One RGB-D view of the object alone on the table.

    Attributes:
        rgb: (H, W, 3|4) uint8 colour image registered to ``depth``.
        depth: (H, W) depth in metres along the optical axis, as measured
            (with the sensor's noise); 0, nan or inf where missing.
        intrinsics: a ``CameraIntrinsics``, a pydrake ``CameraInfo`` or a
            3x3 camera matrix.
        X_WC_believed: the camera's optical frame C (x right, y down, z
            forward) in W as the robot believes it (its calibration, not the
            truth); W's +z must be up.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: object
    X_WC_believed: RigidTransform


@dataclasses.dataclass(frozen=True)
class ViewReport:
    """Diagnostics of one view of an acquisition.

    Attributes:
        X_WC_registered: the view's camera pose after the view-to-view
            registration (the first view's is its believed pose).
        X_CO: the model frame O in this view's camera frame C, which is
            what the view measured: the scoring derives the true pose of O
            from it and the camera's true pose (``true_X_BO``).
        registration_fitness, registration_rms_m: the share of the view's
            points the registration paired and their RMS distance (nan for
            the first view or when not registered).
        registration_accepted: whether the correction was kept.
        registration_contradiction: how much the registered view and the
            views registered before it contradict each other (the larger of
            the share of its object points that one of them shows to be
            free space and the share of theirs that it shows free; nan for
            the first view or when no registration paired enough points).
        n_valid_pixels, n_table_inliers, n_clusters, n_cluster_points,
        n_mask_depth, n_mask_refined, n_inpainted, n_voxels_carved,
        n_keypoints: the view's counts (pixels, points, voxels).
        mask: (H, W) bool silhouette of the object.
    """

    X_WC_registered: RigidTransform
    X_CO: RigidTransform
    registration_fitness: float
    registration_rms_m: float
    registration_accepted: bool
    registration_contradiction: float
    n_valid_pixels: int
    n_table_inliers: int
    n_clusters: int
    n_cluster_points: int
    n_mask_depth: int
    n_mask_refined: int
    n_inpainted: int
    n_voxels_carved: int
    n_keypoints: int
    mask: np.ndarray


@dataclasses.dataclass(frozen=True)
class AcquisitionReport:
    """Diagnostics of one acquisition.

    Attributes:
        X_WO_believed: the model frame O in the robot's believed W (through
            the first view's believed camera pose).
        table_normal_W, table_offset_m: the first view's table plane
            n . p + d = 0 in the believed W, n up.
        n_voxels_extruded: voxels filled by the extrusion of all views.
        n_surface_points, n_keypoints: the model's sizes.
        extent_O: (3,) size of the model's bounding box in O.
        views: one ``ViewReport`` per view, in the given order.
        times_s: seconds spent per stage.
    """

    X_WO_believed: RigidTransform
    table_normal_W: np.ndarray
    table_offset_m: float
    n_voxels_extruded: int
    n_surface_points: int
    n_keypoints: int
    extent_O: np.ndarray
    views: list
    times_s: dict


def true_X_BO(X_WB_true: RigidTransform, X_WC_true: RigidTransform,
              X_CO: RigidTransform) -> RigidTransform:
    """For scoring only: the acquired model frame O in the object's body
    frame B, X_BO = X_WB_true^-1 X_WC_true X_CO, from the object's and the
    camera's true poses at acquisition and the view's measured ``X_CO``
    (``ViewReport.X_CO``)."""
    return X_WB_true.inverse() @ X_WC_true @ X_CO


def _as_intrinsics(intrinsics, shape) -> CameraIntrinsics:
    if isinstance(intrinsics, CameraIntrinsics):
        result = intrinsics
    elif isinstance(intrinsics, CameraInfo):
        result = CameraIntrinsics.from_camera_info(intrinsics)
    else:
        K = np.asarray(intrinsics, float)
        if K.shape != (3, 3):
            raise ValueError("intrinsics must be a CameraIntrinsics, a "
                             f"CameraInfo or a 3x3 matrix, got {K.shape}")
        result = CameraIntrinsics(width=shape[1], height=shape[0],
                                  fx=K[0, 0], fy=K[1, 1], cx=K[0, 2],
                                  cy=K[1, 2])
    if (result.height, result.width) != tuple(shape):
        raise ValueError(f"intrinsics are {result.width}x{result.height} but "
                         f"the depth image is {shape[1]}x{shape[0]}")
    return result


def _project(intrinsics: CameraIntrinsics, p_C: np.ndarray):
    """Pixel (u, v) and depth z of points in C."""
    z = p_C[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * p_C[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * p_C[:, 1] / z + intrinsics.cy
    return u, v, z


def _transform(X_AB: RigidTransform, p_B: np.ndarray) -> np.ndarray:
    return (X_AB.rotation().matrix() @ p_B.T).T + X_AB.translation()


def _find_table(p_W: np.ndarray, p_WC: np.ndarray,
                config: AcquisitionConfig) -> tuple[np.ndarray, float]:
    """The table plane (n, d) with n . p + d = 0 and n towards the camera."""
    rng = np.random.default_rng(config.seed)
    remaining = p_W
    if len(remaining) > config.plane_sample_points:
        remaining = remaining[rng.choice(len(remaining),
                                         config.plane_sample_points,
                                         replace=False)]
    # The largest plane may be a wall or a box's face: try the next ones.
    for _ in range(3):
        if len(remaining) < 3:
            continue  # nothing left to fit: falls through to the error
        n, d, inliers = fit_plane(remaining, threshold=config.plane_distance_m,
                                  iterations=config.plane_iterations, rng=rng)
        if n @ p_WC + d < 0:
            n, d = -n, -d
        tilt = math.degrees(math.acos(np.clip(n[2], -1.0, 1.0)))
        if config.max_table_tilt_deg is None or tilt <= config.max_table_tilt_deg:
            break
        remaining = remaining[~inliers]
    else:
        raise AcquisitionError(
            "no table plane within "
            f"{config.max_table_tilt_deg} deg of horizontal in the view")
    # Least-squares refinement on all inliers.
    on_plane = np.abs(p_W @ n + d) < config.plane_distance_m
    centre = p_W[on_plane].mean(axis=0)
    _, _, vt = np.linalg.svd(p_W[on_plane] - centre, full_matrices=False)
    n_ls = vt[2] if vt[2] @ n > 0 else -vt[2]
    return n_ls, float(-n_ls @ centre)


def _choose_cluster(labels: np.ndarray, pixels_rc: np.ndarray,
                    seed_px) -> int:
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    if len(ids) == 0:
        raise AcquisitionError("no object above the table: DBSCAN found no "
                               "cluster")
    if seed_px is None:
        return int(ids[np.argmax(counts)])
    u, v = seed_px
    near = np.argmin(np.hypot(pixels_rc[:, 1] - u, pixels_rc[:, 0] - v)
                     + np.where(labels >= 0, 0.0, np.inf))
    return int(labels[near])


def _refine_silhouette(rgb: np.ndarray, cluster: np.ndarray,
                       table: np.ndarray, config: AcquisitionConfig
                       ) -> np.ndarray:
    """grabCut in a band around the depth silhouette ``cluster``."""
    if not config.colour_refinement or config.refine_band_px <= 0:
        return cluster
    kernel = cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * config.refine_band_px + 1,) * 2)
    band = cv2.dilate(cluster.astype(np.uint8), kernel) > 0
    rows, cols = np.nonzero(band)
    margin = config.refine_band_px + 10
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1,
                                              cluster.shape[0])
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1,
                                              cluster.shape[1])
    crop = (slice(r0, r1), slice(c0, c1))
    labels = np.full((r1 - r0, c1 - c0), cv2.GC_BGD, np.uint8)
    labels[band[crop]] = cv2.GC_PR_FGD
    labels[band[crop] & table[crop]] = cv2.GC_PR_BGD
    labels[cluster[crop]] = cv2.GC_FGD
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(np.ascontiguousarray(rgb[crop][:, :, ::-1]), labels, None,
                bgd, fgd, config.grabcut_iterations, cv2.GC_INIT_WITH_MASK)
    foreground = np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    # Keep only the pieces connected to the depth cluster.
    _, components = cv2.connectedComponents(foreground, connectivity=8)
    keep = np.unique(components[cluster[crop]])
    refined = np.zeros_like(cluster)
    refined[crop] = np.isin(components, keep[keep > 0])
    return refined | cluster


def _inpaint_depth(depth: np.ndarray, known: np.ndarray, mask: np.ndarray,
                   config: AcquisitionConfig) -> tuple[np.ndarray, int]:
    """Depth inside ``mask``: ``known`` pixels as measured, other measured
    pixels if they agree with the inpainted surface, the rest inpainted."""
    rows, cols = np.nonzero(mask)
    margin = 2 * config.inpaint_radius_px + 2
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1,
                                              mask.shape[0])
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1,
                                              mask.shape[1])
    crop = (slice(r0, r1), slice(c0, c1))
    source = np.where(known[crop], depth[crop], 0.0).astype(np.float32)
    unknown = (~known[crop]).astype(np.uint8)
    # Navier-Stokes: OpenCV 5.1's Telea returns garbage on float32 images.
    filled = cv2.inpaint(source, unknown, config.inpaint_radius_px,
                         cv2.INPAINT_NS)
    measured = depth[crop]
    agrees = (np.isfinite(measured) & (measured > 0)
              & (np.abs(measured - filled) < config.depth_agreement_m))
    combined = np.where(known[crop] | agrees, measured, filled)
    if config.median_filter_px > 1:
        # Depth noise would push single columns of the extrusion up.
        combined = cv2.medianBlur(combined.astype(np.float32),
                                  config.median_filter_px)
    result = np.full(depth.shape, np.nan, np.float32)
    result[crop] = combined
    result[~mask] = np.nan
    n_inpainted = int(np.count_nonzero(mask[crop] & ~known[crop] & ~agrees))
    return result, n_inpainted


def _viewing_frame(n_W: np.ndarray, d: float, X_WC: RigidTransform,
                   p_W: np.ndarray) -> RigidTransform:
    """Frame T on the table: z = n, x = the viewing direction projected,
    origin under the centroid of ``p_W``."""
    z = n_W
    view = X_WC.rotation().matrix()[:, 2]
    x = view - (view @ z) * z
    if np.linalg.norm(x) < 1e-6:  # looking straight down: use image "down"
        x = X_WC.rotation().matrix()[:, 1] - (X_WC.rotation().matrix()[:, 1]
                                              @ z) * z
    x /= np.linalg.norm(x)
    centroid = p_W.mean(axis=0)
    origin = centroid - (centroid @ z + d) * z
    return RigidTransform(RotationMatrix(np.column_stack([x, np.cross(z, x),
                                                          z])), origin)


def _extrude(p_T: np.ndarray, v: float):
    """The voxel grid (in T) of the points ``p_T`` extruded down to the
    table: each point fills its column from the table up to the highest
    voxel whose centre is below it (so the height errs by at most half a
    voxel either way); a grey closing bridges columns no pixel happened to
    hit.  Returns (occupancy, grid origin in T)."""
    p = p_T.copy()
    p[:, 2] = np.maximum(p[:, 2], 0.0)
    low = np.array([p[:, 0].min() - 2 * v, p[:, 1].min() - 2 * v, 0.0])
    high = p.max(axis=0) + 2 * v
    shape = np.ceil((high - low) / v).astype(int)
    ijk = np.minimum(((p - low) / v).astype(int), shape - 1)
    ijk[:, 2] = np.clip(np.floor(p[:, 2] / v - 0.5), 0, shape[2] - 1)
    top = np.full(shape[:2], -1, int)
    np.maximum.at(top, (ijk[:, 0], ijk[:, 1]), ijk[:, 2])
    top = ndimage.grey_closing(top, size=(3, 3))
    return np.arange(shape[2])[None, None, :] <= top[:, :, None], low


def _free_space(X_CA: RigidTransform, p_A: np.ndarray, view: "_Segmented",
                tolerance: float, margin_m: float = 0.0) -> np.ndarray:
    """Whether ``view`` shows each point ``p_A`` (in A, ``X_CA`` the view's
    camera in A) to be free space: inside the silhouette, in front of the
    measured depth by more than ``tolerance``; outside it, where the ray
    sees past the point or has no depth.  With ``margin_m`` > 0, only points
    farther than that outside the silhouette or in front of the depth
    count.  Points outside the image: False."""
    intrinsics, mask = view.intrinsics, view.mask
    u, vv, z = _project(intrinsics, _transform(X_CA, p_A))
    col, row = np.rint(u).astype(int), np.rint(vv).astype(int)
    inside = ((z > 0) & (col >= 0) & (col < intrinsics.width)
              & (row >= 0) & (row < intrinsics.height))
    row_i, col_i = row[inside], col[inside]
    in_silhouette = mask[row_i, col_i]
    if margin_m > 0:
        # Each pixel's distance (px) to the silhouette.
        outside_px = cv2.distanceTransform((~mask).astype(np.uint8),
                                           cv2.DIST_L2, 5)
        in_silhouette |= (outside_px[row_i, col_i]
                          <= intrinsics.fx * margin_m / z[inside])
        tolerance = max(tolerance, margin_m)
    measured = np.where(in_silhouette, view.depth_in_mask[row_i, col_i],
                        view.depth[row_i, col_i])
    measured_ok = np.isfinite(measured) & (measured > 0)
    free = np.zeros(len(p_A), bool)
    # Outside the silhouette the ray sees past the object (or has no depth,
    # which on a table means an edge): the point is free unless something
    # nearer than it occludes it.
    free[inside] = np.where(
        in_silhouette, measured_ok & (z[inside] < measured - tolerance),
        ~measured_ok | (measured > z[inside] - tolerance))
    return free


def _carve_tolerance(config: AcquisitionConfig) -> float:
    return (1.5 * config.voxel_size_m if config.carve_tolerance_m is None
            else config.carve_tolerance_m)


def _carve(occupied: np.ndarray, low: np.ndarray, X_CT: RigidTransform,
           view: "_Segmented", config: AcquisitionConfig) -> int:
    """Removes from ``occupied`` (in place) the voxels one view shows to be
    free space; returns how many."""
    idx = np.argwhere(occupied)
    free = _free_space(X_CT, low + (idx + 0.5) * config.voxel_size_m, view,
                       _carve_tolerance(config))
    occupied[tuple(idx[free].T)] = False
    return int(free.sum())


def _sample_sigmas(p_W: np.ndarray, n_W: np.ndarray, views: list,
                   config: AcquisitionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Each surface point's own error (module doc, stage 10) and whether a
    view saw it: ``(sigmas, seen)``."""
    sigmas = np.full(len(p_W), config.unseen_sigma_m)
    seen_by_any = np.zeros(len(p_W), bool)
    tolerance = (1.5 * config.voxel_size_m if config.carve_tolerance_m is None
                 else config.carve_tolerance_m)
    for view in views:
        X_CW = view.X_WC.inverse()
        p_C = _transform(X_CW, p_W)
        facing = np.einsum("ij,ij->i", p_C, n_W @ X_CW.rotation().matrix().T) < 0
        u, v, z = _project(view.intrinsics, p_C)
        col, row = np.rint(u).astype(int), np.rint(v).astype(int)
        inside = facing & (z > 0) & (col >= 0) & (col < view.intrinsics.width) \
            & (row >= 0) & (row < view.intrinsics.height)
        idx = np.flatnonzero(inside)
        measured = view.depth_in_mask[row[idx], col[idx]]
        seen = idx[view.mask[row[idx], col[idx]] & np.isfinite(measured)
                   & (np.abs(z[idx] - measured) < tolerance)]
        sigmas[seen] = np.minimum(sigmas[seen],
                                  config.depth_sigma_coefficient * z[seen] ** 2)
        seen_by_any[seen] = True
    return sigmas, seen_by_any


def _surface(occupied: np.ndarray, low: np.ndarray, v: float):
    """Surface points of the voxel volume (in T) and outward normals."""
    interior = ndimage.binary_erosion(occupied, border_value=0)
    boundary = occupied & ~interior
    idx = np.argwhere(boundary)
    points = low + (idx + 0.5) * v
    # Outward = down the gradient of the smoothed occupancy.
    smooth = ndimage.gaussian_filter(occupied.astype(float), sigma=1.0,
                                     mode="constant")
    gradient = np.stack(np.gradient(smooth), axis=-1)[tuple(idx.T)]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=20))
    normals = np.asarray(cloud.normals)
    normals *= np.where(np.sum(normals * -gradient, axis=1) < 0, -1.0,
                        1.0)[:, None]
    # Boundary voxel centres lie half a voxel inside the carved volume's
    # faces: move them out onto the surface.
    return points + 0.5 * v * normals, normals


@dataclasses.dataclass
class _Segmented:
    """One view with its object segmented (in the view's believed W)."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    X_WC: RigidTransform
    mask: np.ndarray
    depth_in_mask: np.ndarray
    p_W: np.ndarray
    p_W_table: np.ndarray
    n_W: np.ndarray
    d: float
    counts: dict


def _checked_view(view, i: int) -> AcquisitionView:
    if isinstance(view, (tuple, list)) and len(view) == 4:
        view = AcquisitionView(*view)
    if not isinstance(view, AcquisitionView):
        raise ValueError(f"views[{i}] must be an AcquisitionView or an (rgb, "
                         "depth, intrinsics, X_WC_believed) tuple, got "
                         f"{type(view)}")
    if not isinstance(view.X_WC_believed, RigidTransform):
        raise ValueError(f"views[{i}].X_WC_believed must be a RigidTransform,"
                         f" got {type(view.X_WC_believed)}")
    depth = np.asarray(view.depth, float)
    rgb = np.asarray(view.rgb)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"views[{i}].depth must be an (H, W) image, got "
                         f"{depth.shape}")
    if (rgb.ndim != 3 or rgb.shape[:2] != depth.shape
            or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8):
        raise ValueError(f"views[{i}].rgb must be an {depth.shape + (3,)} "
                         f"uint8 image like depth, got {rgb.dtype} {rgb.shape}")
    try:
        camera = _as_intrinsics(view.intrinsics, depth.shape)
    except ValueError as error:
        raise ValueError(f"views[{i}].{error}") from None
    return AcquisitionView(np.ascontiguousarray(rgb[:, :, :3]), depth, camera,
                           view.X_WC_believed)


def _segment(view: AcquisitionView, config: AcquisitionConfig,
             seed_px) -> _Segmented:
    """Stages 1-5 of the module doc on one view."""
    depth, camera, X_WC = view.depth, view.intrinsics, view.X_WC_believed
    valid = np.isfinite(depth) & (depth > 0)
    if valid.sum() < 3 * config.min_object_points:
        raise AcquisitionError(f"only {int(valid.sum())} pixels have depth")
    pixels_rc = np.argwhere(valid)  # same row-major order as depth_to_points
    p_W = _transform(X_WC, depth_to_points(depth, camera, valid))
    n_W, d = _find_table(p_W, X_WC.translation(), config)
    height = p_W @ n_W + d
    table = np.zeros(depth.shape, bool)
    table[valid] = np.abs(height) < config.plane_distance_m
    candidate = (height > config.min_height_m) & (height < config.max_height_m)
    if candidate.sum() < config.min_object_points:
        raise AcquisitionError("no object above the table: only "
                               f"{int(candidate.sum())} points stand on it")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_W[candidate]))
    labels = np.asarray(cloud.cluster_dbscan(config.cluster_eps_m,
                                             config.cluster_min_points))
    chosen = _choose_cluster(labels, pixels_rc[candidate], seed_px)
    in_cluster = labels == chosen
    n_cluster = int(in_cluster.sum())
    if n_cluster < config.min_object_points:
        raise AcquisitionError(f"the object's cluster has {n_cluster} points, "
                               f"fewer than {config.min_object_points}")
    cluster = np.zeros(depth.shape, bool)
    cluster[tuple(pixels_rc[candidate][in_cluster].T)] = True
    mask = _refine_silhouette(view.rgb, cluster, table, config)
    depth_in_mask, n_inpainted = _inpaint_depth(depth, cluster, mask, config)
    p_W_object = _transform(X_WC, depth_to_points(
        np.nan_to_num(depth_in_mask, nan=0.0), camera, mask))
    # The table around the object fixes height and tilt in the registration.
    centre_W = p_W_object.mean(axis=0)
    near = table[valid] & (np.linalg.norm((p_W - centre_W)[:, :2], axis=1)
                           < _TABLE_RING_M)
    counts = dict(n_valid_pixels=int(valid.sum()),
                  n_table_inliers=int(table.sum()),
                  n_clusters=int(labels.max() + 1), n_cluster_points=n_cluster,
                  n_mask_depth=int(cluster.sum()), n_mask_refined=int(mask.sum()),
                  n_inpainted=n_inpainted)
    return _Segmented(view.rgb, depth, camera, X_WC, mask, depth_in_mask,
                      p_W_object, p_W[near], n_W, d, counts)


def _normals(points: np.ndarray) -> np.ndarray:
    """PCA normals of a point cloud (unoriented: point-to-plane distances
    do not care)."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=20))
    return np.asarray(cloud.normals)


# The registration's contradiction test: a view contradicts another where it
# shows free space more than this beyond the other's surface. Views that
# agree disagree at the limbs (what one sees face on, the other sees at its
# silhouette's edge, where the grabCut silhouette and the inpainted depth are
# a few millimetres off): on the can, at the true poses, 14-16 % of a view 90
# degrees round without a margin, at most 1.5 % with 5 mm.
_CONTRADICTION_MARGIN_M = 0.005


def _register(views: list[_Segmented], config: AcquisitionConfig) -> list:
    """Stage 6 for several views: each view after the first, in turn, is
    registered by point-to-plane ICP onto the views before it (object
    points and the table around the object, 3 mm voxels), starting from its
    believed camera pose; the correction is kept if it pairs enough points,
    stays within ``registration_max_correction`` and the view, so moved,
    does not contradict the views accepted before it (which carve the
    model) by more than ``registration_max_contradiction``
    (``_contradiction``).  Updates each
    accepted view's ``X_WC`` and ``p_W``; returns (fitness, rms, accepted,
    contradiction) per view."""
    results = [(float("nan"), float("nan"), False, float("nan"))]
    accepted_views = [views[0]]
    for view in views[1:]:
        before = views[:len(results)]
        target = voxel_downsample(np.concatenate(
            [p for v in before for p in (v.p_W, v.p_W_table)]), 0.003)
        normals = _normals(target)
        normals[target @ views[0].n_W + views[0].d < config.min_height_m] = \
            views[0].n_W
        T, rms, fitness = icp_point_to_plane(
            voxel_downsample(np.concatenate([view.p_W, view.p_W_table]), 0.003),
            np.eye(4), cKDTree(target), target, normals,
            threshold=config.registration_threshold_m)
        if T is None:
            results.append((fitness, rms, False, float("nan")))
            continue
        # T maps the target's W into this view's: the view's points and
        # camera move by its inverse.
        correction = RigidTransform(T).inverse()
        contradiction = _contradiction(correction, view, accepted_views, config)
        max_m, max_rad = config.registration_max_correction
        accepted = (fitness >= config.registration_min_fitness
                    and np.linalg.norm(correction.translation()) < max_m
                    and correction.rotation().ToAngleAxis().angle() < max_rad
                    and contradiction <= config.registration_max_contradiction)
        if accepted:
            view.X_WC = correction @ view.X_WC
            view.p_W = _transform(correction, view.p_W)
            view.p_W_table = _transform(correction, view.p_W_table)
            accepted_views.append(view)
        results.append((fitness, rms, accepted, contradiction))
    return results


def _contradiction(correction: RigidTransform, view: _Segmented, before: list,
                   config: AcquisitionConfig) -> float:
    """How much ``view``, moved by ``correction``, and the views ``before``
    it contradict each other: the larger of the share of its object points
    (5 mm voxels) that one of them shows to be free space, and the share of
    theirs that it shows free, by more than ``_CONTRADICTION_MARGIN_M``."""
    tolerance = _carve_tolerance(config)
    mine = voxel_downsample(_transform(correction, view.p_W), 0.005)
    theirs = voxel_downsample(np.concatenate([v.p_W for v in before]), 0.005)
    seen_through = np.zeros(len(mine), bool)
    for other in before:
        seen_through |= _free_space(other.X_WC.inverse(), mine, other, tolerance,
                                    _CONTRADICTION_MARGIN_M)
    return float(max(seen_through.mean(), _free_space(
        (correction @ view.X_WC).inverse(), theirs, view, tolerance,
        _CONTRADICTION_MARGIN_M).mean()))


def _keypoints(view: _Segmented, X_WO: RigidTransform,
               config: AcquisitionConfig):
    """SIFT keypoints inside the eroded silhouette, lifted to O with the
    inpainted depth and the view's (registered) camera pose."""
    kernel = np.ones((2 * config.keypoint_erosion_px + 1,) * 2, np.uint8)
    mask = cv2.erode(view.mask.astype(np.uint8), kernel)
    if config.upsample_below > 0:
        keypoints_px, descriptors = detect_features(
            view.rgb, mask, upsample_below=config.upsample_below,
            equalise=config.equalise_brightness)
    else:
        keypoints_px, descriptors = extract_sift(
            view.rgb, mask, equalise=config.equalise_brightness)
    cols = np.rint(keypoints_px[:, 0]).astype(int)
    rows = np.rint(keypoints_px[:, 1]).astype(int)
    z = view.depth_in_mask[rows, cols] if len(rows) else np.zeros(0)
    lifted = np.isfinite(z) & (z > 0)
    keypoints_px, descriptors = keypoints_px[lifted], descriptors[lifted]
    uv, z, camera = keypoints_px.astype(float), z[lifted], view.intrinsics
    p_C = np.column_stack([(uv[:, 0] - camera.cx) / camera.fx * z,
                           (uv[:, 1] - camera.cy) / camera.fy * z, z])
    return keypoints_px, descriptors, _transform(X_WO.inverse() @ view.X_WC,
                                                 p_C)


def acquire_model(views, *, name: str, config: AcquisitionConfig | None = None,
                  metadata: dict | None = None
                  ) -> tuple[ObjectModel, AcquisitionReport]:
    """Builds an object model from one or more RGB-D views (module doc).

    Args:
        views: a sequence of ``AcquisitionView`` (or ``(rgb, depth,
            intrinsics, X_WC_believed)`` tuples) of the object, which stays
            put, alone on the table.
        name: the model's name.
        config: the options; defaults if None.
        metadata: extra JSON-serialisable entries for the model's metadata.

    Returns:
        ``(model, report)``.

    Raises:
        ValueError: malformed views, intrinsics, name or config.
        AcquisitionError: a view shows no table plane or no object on it.
    """
    start = time.perf_counter()
    config = AcquisitionConfig() if config is None else dataclasses.replace(config)
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if isinstance(views, AcquisitionView) or not len(views):
        raise ValueError("views must be a non-empty sequence of views")
    checked = [_checked_view(v, i) for i, v in enumerate(views)]
    segmented = [_segment(v, config, config.seed_px if i == 0 else None)
                 for i, v in enumerate(checked)]
    times = {"segmentation": time.perf_counter() - start}
    registration = _register(segmented, config)
    times["registration"] = time.perf_counter() - start - sum(times.values())

    first = segmented[0]
    used = [v for v, r in zip(segmented, registration) if v is first or r[2]]
    p_W = np.concatenate([v.p_W for v in used])
    X_WT = _viewing_frame(first.n_W, first.d, first.X_WC, p_W)
    occupied, low = _extrude(_transform(X_WT.inverse(), p_W),
                             config.voxel_size_m)
    n_extruded = int(occupied.sum())
    carved = {id(v): _carve(occupied, low, v.X_WC.inverse() @ X_WT, v, config)
              for v in used}
    if not occupied.any():
        raise AcquisitionError("the carving removed every voxel")
    points_T, normals = _surface(occupied, low, config.voxel_size_m)
    sigmas, seen = _sample_sigmas(_transform(X_WT, points_T),
                                  normals @ X_WT.rotation().matrix().T, used, config)
    # O: T moved to the footprint's bounding-box centre.
    footprint = np.argwhere(occupied.any(axis=2))
    centre_T = low[:2] + (footprint.min(0) + footprint.max(0) + 1) * 0.5 \
        * config.voxel_size_m
    X_WO = X_WT @ RigidTransform([centre_T[0], centre_T[1], 0.0])
    points_O = points_T - [centre_T[0], centre_T[1], 0.0]
    times["voxels"] = time.perf_counter() - start - sum(times.values())

    keypoints = {id(v): _keypoints(v, X_WO, config) for v in used}
    colour_view, keypoints_px = _colour_view(used, [keypoints[id(v)] for v in used])
    times["keypoints"] = time.perf_counter() - start - sum(times.values())
    view_reports = [ViewReport(
        X_WC_registered=v.X_WC, X_CO=v.X_WC.inverse() @ X_WO,
        registration_fitness=r[0], registration_rms_m=r[1],
        registration_accepted=r[2], registration_contradiction=r[3],
        n_voxels_carved=carved.get(id(v), 0),
        n_keypoints=len(keypoints[id(v)][0]) if id(v) in keypoints else 0,
        mask=v.mask, **v.counts)
        for v, r in zip(segmented, registration)]
    model = ObjectModel(
        name=name, points_O=points_O, normals_O=normals, colour_view=colour_view,
        keypoints_px=keypoints_px.astype(np.float32),
        descriptors=np.concatenate([keypoints[id(v)][1] for v in used]),
        keypoints_O=np.concatenate([keypoints[id(v)][2] for v in used]),
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"),
        metadata=_metadata(X_WO, view_reports, checked, config, points_O,
                           first, dict(metadata or {},
                                       seen_fraction=float(seen.mean()))),
        sigmas_O=sigmas)
    extent = points_O.max(axis=0) - points_O.min(axis=0)
    report = AcquisitionReport(
        X_WO_believed=X_WO, table_normal_W=first.n_W, table_offset_m=first.d,
        n_voxels_extruded=n_extruded, n_surface_points=len(points_O),
        n_keypoints=len(model.keypoints_O), extent_O=extent,
        views=view_reports, times_s=times)
    return model, report


def _colour_view(segmented, keypoints):
    """The views' colour images side by side, and every view's keypoint
    pixels in that image."""
    width = segmented[0].rgb.shape[1]
    keypoints_px = np.concatenate([k[0] + [i * width, 0]
                                   for i, k in enumerate(keypoints)])
    height = max(v.rgb.shape[0] for v in segmented)
    colour_view = np.concatenate(
        [np.pad(v.rgb, ((0, height - v.rgb.shape[0]), (0, width - v.rgb.shape[1]),
                        (0, 0))) for v in segmented], axis=1)
    return colour_view, keypoints_px


def _metadata(X_WO, view_reports, views, config, points_O, first, extra):
    info = {
        "source": "acquired",
        "method": ("single-view extrusion and carving (Bimbo et al. III-A-1)"
                   if len(views) == 1 else
                   f"{len(views)}-view registration, extrusion and carving"),
        "views": len(views),
        "X_WO_believed": X_WO.GetAsMatrix4().tolist(),
        "X_WC_believed": [v.X_WC_believed.GetAsMatrix4().tolist() for v in views],
        "X_CO": [r.X_CO.GetAsMatrix4().tolist() for r in view_reports],
        "intrinsics": [dataclasses.asdict(v.intrinsics) for v in views],
        "voxel_size_m": config.voxel_size_m,
        "sift_equalised": config.equalise_brightness,
        "table_plane_W": [*first.n_W.tolist(), first.d],
        "extent_m": (points_O.max(axis=0) - points_O.min(axis=0)).tolist(),
    }
    # The views the model was built from: the first and those registered.
    info["views_used"] = 1 + sum(r.registration_accepted for r in view_reports)
    info.update(extra or {})
    return info


def chamfer_distance_mm(points_a: np.ndarray, points_b: np.ndarray) -> float:
    """Symmetric Chamfer distance in millimetres: the mean of the two
    directed mean nearest-neighbour distances (a -> b and b -> a), for
    point sets given in metres in the same frame."""
    a = np.asarray(points_a, float)
    b = np.asarray(points_b, float)
    for label, p in (("points_a", a), ("points_b", b)):
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            raise ValueError(f"{label} must be a non-empty (N, 3) array, got "
                             f"{p.shape}")
    d_ab, _ = cKDTree(b).query(a)
    d_ba, _ = cKDTree(a).query(b)
    return 500.0 * (d_ab.mean() + d_ba.mean())
