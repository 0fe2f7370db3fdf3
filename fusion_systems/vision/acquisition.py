"""Single-view model acquisition of an object on a table (paper III-A-1).

From one registered RGB-D view of an unknown object standing on a table:

1. back-project the depth image to points in W;
2. find the table plane (Open3D ``segment_plane``, RANSAC, refined by least
   squares on its inliers);
3. cluster the points above the plane (Open3D ``cluster_dbscan``) and pick
   the object's cluster (the one nearest ``seed_px``, else the largest);
4. refine the object's silhouette by colour segmentation (``cv2.grabCut`` in
   a band around the depth cluster's silhouette);
5. fill the depth inside the silhouette by inpainting (``cv2.inpaint``) from
   the cluster's own depths, then back-project the object's pixels;
6. extrude those points along the table normal down to the table into a
   voxel grid (each point fills its voxel column from the table up to itself);
7. carve away voxels that the view shows to be free space: a voxel whose
   centre projects outside the silhouette, or in front of the (inpainted)
   measured depth, is empty;
8. output the boundary voxels of the carved volume, moved half a voxel out
   onto the volume's faces, as the model's surface points, with outward
   normals (Open3D PCA normals, oriented by the gradient of the smoothed
   occupancy), and SIFT keypoints inside the silhouette lifted to 3D with
   the inpainted depth.

Accuracy on rendered views at 0.6 m with Kinect-like noise: a Chamfer
distance of 1.5-2.5 mm to the true surface for the can and the box- and
can-shaped YCB objects, about 3 mm for the drill, 5-7 mm for the mustard
bottle, whose hidden
lower back is wider than anything the camera sees above it (see
``tests/test_acquisition.py``).

Model frame O (all model quantities are in O): origin at the centre of the
footprint's bounding box on the table, +z along the table normal (up, towards
the camera), +x along the camera's viewing direction projected onto the
table, +y = z x x.  ``metadata["X_WO"]`` is the pose of O in W at acquisition.

The hidden back of the object is the extrusion's guess: where the camera
cannot see, an object that is not a prism along the table normal comes out
fuller than it is under an overhang (a handle) and thinner where its hidden
part is wider than what the camera sees above it.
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
from fusion_systems.vision.features import extract_sift


class AcquisitionError(RuntimeError):
    """The view holds no table plane or no object cluster."""


@dataclasses.dataclass(frozen=True)
class AcquisitionConfig:
    """Options of ``acquire_model`` (metres, pixels, degrees as named).

    Attributes:
        voxel_size_m: edge of the carving voxels (the model's resolution).
        plane_distance_m: RANSAC inlier distance of the table plane.
        plane_iterations: RANSAC iterations.
        plane_sample_points: points sub-sampled (seeded) for RANSAC; the
            inliers are then taken among all points.
        max_table_tilt_deg: the table normal must lie within this angle of
            +z of W (W's +z is up); None accepts any plane.
        min_height_m: points higher than this above the table are object
            candidates (below it they are table, noise or the object's foot,
            which the colour refinement recovers).
        max_height_m: candidates higher than this are ignored.
        cluster_eps_m: DBSCAN neighbourhood radius.
        cluster_min_points: DBSCAN core-point neighbour count.
        min_object_points: the chosen cluster must have this many points.
        seed_px: (u, v) pixel on or near the object: the cluster with the
            point nearest to it in the image is chosen; None picks the
            largest cluster.
        colour_refinement: refine the silhouette with grabCut.
        refine_band_px: width of the band around the depth silhouette in
            which grabCut may add or remove pixels.
        grabcut_iterations: grabCut iterations.
        inpaint_radius_px: ``cv2.inpaint`` neighbourhood radius.
        depth_agreement_m: a measured depth in the silhouette but outside
            the cluster is kept if it agrees with the inpainted depth within
            this, else the inpainted value is used.
        median_filter_px: aperture (3 or 5) of the median filter applied to
            the silhouette's depth against noise; 0 or 1 disables.
        carve_tolerance_m: a voxel is free space only if it lies more than
            this in front of the measured depth; None: 1.5 voxels.
        keypoint_erosion_px: SIFT keypoints are taken this far inside the
            silhouette so their descriptors see little background.
        seed: random seed (RANSAC sub-sampling and Open3D's RANSAC).
    """

    voxel_size_m: float = 0.0025
    plane_distance_m: float = 0.004
    plane_iterations: int = 300
    plane_sample_points: int = 20000
    max_table_tilt_deg: float | None = 30.0
    min_height_m: float = 0.006
    max_height_m: float = 0.5
    cluster_eps_m: float = 0.01
    cluster_min_points: int = 10
    min_object_points: int = 200
    seed_px: tuple[int, int] | None = None
    colour_refinement: bool = True
    refine_band_px: int = 6
    grabcut_iterations: int = 3
    inpaint_radius_px: int = 3
    depth_agreement_m: float = 0.01
    median_filter_px: int = 5
    carve_tolerance_m: float | None = None
    keypoint_erosion_px: int = 2
    seed: int = 0

    def __post_init__(self):
        if self.median_filter_px not in (0, 1, 3, 5):
            raise ValueError("config.median_filter_px must be 0, 1, 3 or 5, "
                             f"got {self.median_filter_px}")
        for field in ("voxel_size_m", "plane_distance_m", "cluster_eps_m",
                      "max_height_m", "depth_agreement_m"):
            if not getattr(self, field) > 0:
                raise ValueError(f"config.{field} must be > 0, got "
                                 f"{getattr(self, field)}")


@dataclasses.dataclass(frozen=True)
class AcquisitionReport:
    """Diagnostics of one acquisition.

    Attributes:
        X_WO: the model frame O in W.
        table_normal_W: unit normal of the table plane (up).
        table_offset_m: d of the plane n . p + d = 0 in W.
        n_valid_pixels: pixels with a depth.
        n_table_inliers: points on the table plane.
        n_clusters: DBSCAN clusters above the table.
        n_cluster_points: points of the chosen cluster.
        n_mask_depth, n_mask_refined: silhouette pixels before and after
            the colour refinement.
        n_inpainted: silhouette pixels whose depth was inpainted.
        n_voxels_extruded, n_voxels_carved: voxels filled by the extrusion
            and removed by the carving.
        n_surface_points: model points.
        n_keypoints: SIFT keypoints kept.
        extent_O: (3,) size of the model's bounding box in O.
        mask: (H, W) bool final silhouette.
        times_s: seconds spent per stage.
    """

    X_WO: RigidTransform
    table_normal_W: np.ndarray
    table_offset_m: float
    n_valid_pixels: int
    n_table_inliers: int
    n_clusters: int
    n_cluster_points: int
    n_mask_depth: int
    n_mask_refined: int
    n_inpainted: int
    n_voxels_extruded: int
    n_voxels_carved: int
    n_surface_points: int
    n_keypoints: int
    extent_O: np.ndarray
    mask: np.ndarray
    times_s: dict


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
    o3d.utility.random.seed(config.seed)
    remaining = p_W
    if len(remaining) > config.plane_sample_points:
        remaining = remaining[rng.choice(len(remaining),
                                         config.plane_sample_points,
                                         replace=False)]
    # The largest plane may be a wall or a box's face: try the next ones.
    for _ in range(3):
        if len(remaining) < 3:
            continue  # nothing left to fit: falls through to the error
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(remaining))
        plane, inliers = cloud.segment_plane(config.plane_distance_m, 3,
                                             config.plane_iterations)
        n, d = np.asarray(plane[:3], float), float(plane[3])
        n, d = n / np.linalg.norm(n), d / np.linalg.norm(n)
        if n @ p_WC + d < 0:
            n, d = -n, -d
        tilt = math.degrees(math.acos(np.clip(n[2], -1.0, 1.0)))
        if config.max_table_tilt_deg is None or tilt <= config.max_table_tilt_deg:
            break
        remaining = np.delete(remaining, inliers, axis=0)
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
                    config: AcquisitionConfig) -> int:
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    if len(ids) == 0:
        raise AcquisitionError("no object above the table: DBSCAN found no "
                               "cluster")
    if config.seed_px is None:
        return int(ids[np.argmax(counts)])
    u, v = config.seed_px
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


def _carve(p_T: np.ndarray, X_CT: RigidTransform, intrinsics: CameraIntrinsics,
           mask: np.ndarray, depth_in_mask: np.ndarray, depth: np.ndarray,
           config: AcquisitionConfig):
    """Extrusion into voxels, then space carving against the view.

    Returns the occupancy grid, the grid origin in T and the voxel counts.
    """
    v = config.voxel_size_m
    p = p_T.copy()
    p[:, 2] = np.maximum(p[:, 2], 0.0)
    low = np.array([p[:, 0].min() - 2 * v, p[:, 1].min() - 2 * v, 0.0])
    high = p.max(axis=0) + 2 * v
    shape = np.ceil((high - low) / v).astype(int)
    ijk = np.minimum(((p - low) / v).astype(int), shape - 1)
    # Extrusion: each point fills its column from the table up to the
    # highest voxel whose centre is below it (so the height errs by at most
    # half a voxel either way); a grey closing bridges columns no pixel
    # happened to hit.
    ijk[:, 2] = np.clip(np.floor(p[:, 2] / v - 0.5), 0, shape[2] - 1)
    top = np.full(shape[:2], -1, int)
    np.maximum.at(top, (ijk[:, 0], ijk[:, 1]), ijk[:, 2])
    top = ndimage.grey_closing(top, size=(3, 3))
    occupied = np.arange(shape[2])[None, None, :] <= top[:, :, None]
    n_extruded = int(occupied.sum())
    # Carving: project every occupied voxel centre into the view.
    idx = np.argwhere(occupied)
    centres_T = low + (idx + 0.5) * v
    u, vv, z = _project(intrinsics, _transform(X_CT, centres_T))
    col, row = np.rint(u).astype(int), np.rint(vv).astype(int)
    inside = ((z > 0) & (col >= 0) & (col < intrinsics.width)
              & (row >= 0) & (row < intrinsics.height))
    row_i, col_i = row[inside], col[inside]
    tolerance = (1.5 * v if config.carve_tolerance_m is None
                 else config.carve_tolerance_m)
    in_silhouette = mask[row_i, col_i]
    measured = np.where(in_silhouette, depth_in_mask[row_i, col_i],
                        depth[row_i, col_i])
    measured_ok = np.isfinite(measured) & (measured > 0)
    free = np.zeros(len(idx), bool)
    # Outside the silhouette the ray sees past the object (or has no depth,
    # which on a table means an edge): the voxel is empty unless something
    # nearer than it occludes it.
    free[inside] = np.where(
        in_silhouette, measured_ok & (z[inside] < measured - tolerance),
        ~measured_ok | (measured > z[inside] - tolerance))
    occupied[tuple(idx[free].T)] = False
    return occupied, low, n_extruded, int(free.sum())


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


def acquire_model(rgb: np.ndarray, depth: np.ndarray, intrinsics,
                  X_WC: RigidTransform, *, name: str,
                  config: AcquisitionConfig = AcquisitionConfig(),
                  metadata: dict | None = None
                  ) -> tuple[ObjectModel, AcquisitionReport]:
    """Builds an object model from one RGB-D view (see the module doc).

    Args:
        rgb: (H, W, 3|4) uint8 colour image registered to ``depth``.
        depth: (H, W) depth in metres along the optical axis; 0, nan or inf
            where missing.
        intrinsics: a ``CameraIntrinsics``, a pydrake ``CameraInfo`` or a
            3x3 camera matrix.
        X_WC: the camera's optical frame C (x right, y down, z forward) in
            W; W's +z must be up (the robot base or the table frame).
        name: the model's name.
        config: the options.
        metadata: extra JSON-serialisable entries for the model's metadata.

    Returns:
        ``(model, report)``.

    Raises:
        ValueError: malformed images, intrinsics or name.
        AcquisitionError: no table plane, or no object on it.
    """
    times = {}
    start = time.perf_counter()
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if not isinstance(X_WC, RigidTransform):
        raise ValueError(f"X_WC must be a RigidTransform, got {type(X_WC)}")
    depth = np.asarray(depth, float)
    rgb = np.asarray(rgb)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got {depth.shape}")
    if (rgb.ndim != 3 or rgb.shape[:2] != depth.shape
            or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8):
        raise ValueError(f"rgb must be an {depth.shape + (3,)} uint8 image "
                         f"like depth, got {rgb.dtype} {rgb.shape}")
    rgb = np.ascontiguousarray(rgb[:, :, :3])
    camera = _as_intrinsics(intrinsics, depth.shape)

    valid = np.isfinite(depth) & (depth > 0)
    if valid.sum() < 3 * config.min_object_points:
        raise AcquisitionError(f"only {int(valid.sum())} pixels have depth")
    pixels_rc = np.argwhere(valid)  # same row-major order as depth_to_points
    p_W = _transform(X_WC, depth_to_points(depth, camera, valid))
    n_W, d = _find_table(p_W, X_WC.translation(), config)
    height = p_W @ n_W + d
    table = np.zeros(depth.shape, bool)
    table[valid] = np.abs(height) < config.plane_distance_m
    times["table"] = time.perf_counter() - start

    candidate = (height > config.min_height_m) & (height < config.max_height_m)
    if candidate.sum() < config.min_object_points:
        raise AcquisitionError("no object above the table: only "
                               f"{int(candidate.sum())} points stand on it")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_W[candidate]))
    labels = np.asarray(cloud.cluster_dbscan(config.cluster_eps_m,
                                             config.cluster_min_points))
    chosen = _choose_cluster(labels, pixels_rc[candidate], config)
    in_cluster = labels == chosen
    n_cluster = int(in_cluster.sum())
    if n_cluster < config.min_object_points:
        raise AcquisitionError(f"the object's cluster has {n_cluster} points, "
                               f"fewer than {config.min_object_points}")
    cluster = np.zeros(depth.shape, bool)
    cluster[tuple(pixels_rc[candidate][in_cluster].T)] = True
    times["cluster"] = time.perf_counter() - start - sum(times.values())

    mask = _refine_silhouette(rgb, cluster, table, config)
    times["colour"] = time.perf_counter() - start - sum(times.values())
    depth_in_mask, n_inpainted = _inpaint_depth(depth, cluster, mask, config)
    p_W_object = _transform(X_WC, depth_to_points(
        np.nan_to_num(depth_in_mask, nan=0.0), camera, mask))
    times["inpaint"] = time.perf_counter() - start - sum(times.values())

    X_WT = _viewing_frame(n_W, d, X_WC, p_W_object)
    X_CT = X_WC.inverse() @ X_WT
    occupied, low, n_extruded, n_carved = _carve(
        _transform(X_WT.inverse(), p_W_object), X_CT, camera, mask,
        depth_in_mask, depth, config)
    if not occupied.any():
        raise AcquisitionError("the carving removed every voxel")
    points_T, normals = _surface(occupied, low, config.voxel_size_m)
    times["voxels"] = time.perf_counter() - start - sum(times.values())

    # O: T moved to the footprint's bounding-box centre.
    footprint = np.argwhere(occupied.any(axis=2))
    centre_T = low[:2] + (footprint.min(0) + footprint.max(0) + 1) * 0.5 \
        * config.voxel_size_m
    X_WO = X_WT @ RigidTransform([centre_T[0], centre_T[1], 0.0])
    points_O = points_T - [centre_T[0], centre_T[1], 0.0]

    kernel = np.ones((2 * config.keypoint_erosion_px + 1,) * 2, np.uint8)
    keypoint_mask = cv2.erode(mask.astype(np.uint8), kernel)
    keypoints_px, descriptors = extract_sift(rgb, keypoint_mask)
    cols = np.rint(keypoints_px[:, 0]).astype(int)
    rows = np.rint(keypoints_px[:, 1]).astype(int)
    z = depth_in_mask[rows, cols] if len(rows) else np.zeros(0)
    lifted = np.isfinite(z) & (z > 0)
    keypoints_px, descriptors = keypoints_px[lifted], descriptors[lifted]
    uv, z = keypoints_px.astype(float), z[lifted]
    p_C = np.column_stack([(uv[:, 0] - camera.cx) / camera.fx * z,
                           (uv[:, 1] - camera.cy) / camera.fy * z, z])
    keypoints_O = _transform(X_WO.inverse() @ X_WC, p_C)
    times["keypoints"] = time.perf_counter() - start - sum(times.values())

    extent = points_O.max(axis=0) - points_O.min(axis=0)
    info = {
        "method": "single-view extrusion and carving (Bimbo et al. III-A-1)",
        "X_WO": X_WO.GetAsMatrix4().tolist(),
        "X_WC": X_WC.GetAsMatrix4().tolist(),
        "intrinsics": dataclasses.asdict(camera),
        "voxel_size_m": config.voxel_size_m,
        "table_plane_W": [*n_W.tolist(), d],
        "mask_bbox_px": [int(c) for c in (*np.argwhere(mask).min(0)[::-1],
                                          *np.argwhere(mask).max(0)[::-1])],
        "extent_m": extent.tolist(),
    }
    info.update(metadata or {})
    model = ObjectModel(
        name=name, points_O=points_O, normals_O=normals, colour_view=rgb,
        keypoints_px=keypoints_px, descriptors=descriptors,
        keypoints_O=keypoints_O,
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"),
        metadata=info)
    report = AcquisitionReport(
        X_WO=X_WO, table_normal_W=n_W, table_offset_m=d,
        n_valid_pixels=int(valid.sum()), n_table_inliers=int(table.sum()),
        n_clusters=int(labels.max() + 1), n_cluster_points=n_cluster,
        n_mask_depth=int(cluster.sum()), n_mask_refined=int(mask.sum()),
        n_inpainted=n_inpainted, n_voxels_extruded=n_extruded,
        n_voxels_carved=n_carved, n_surface_points=len(points_O),
        n_keypoints=len(keypoints_O), extent_O=extent, mask=mask,
        times_s=times)
    return model, report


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
