"""Recognition and 6D pose from the depth image alone: FPFH features,
seeded RANSAC, ICP (the geometric peer of ``recognition.recognise``).

``recognise_geometric`` runs:

0. region of interest: the depth points above the table plane
   (``recognition.table_free_mask``), on a ``voxel_m`` grid
   (``geometry.voxel_downsample``), split into clusters of points closer
   than ``cluster_distance_m`` (connected components of a ``cKDTree``
   neighbour graph), the ``max_clusters`` largest with at least
   ``min_cluster_points`` points;
1. FPFH features (Rusu, Blodow and Beetz 2009, "Fast Point Feature
   Histograms for 3D registration") of the scene cloud (normals oriented
   towards the camera) and of each model's surface points (its own
   outward normals), computed by Open3D (each point's histogram on its own:
   deterministic whatever the thread count);
2. per (cluster, model) pair whose sizes are compatible (a cluster wider
   than 1.5 times the model plus ``2 cluster_distance_m`` is not that
   object alone):
   mutual nearest neighbours in feature space (``mutual_filter``; else each
   cluster point's nearest model feature), then the same seeded, single-threaded RANSAC the
   SIFT pipeline uses (``geometry.ransac_rigid``, with Open3D's edge-length
   check of the drawn triples; not Open3D's multi-threaded RANSAC, whose
   result changes with the load);
3. for the three hypotheses with the most inliers per cluster point:
   point-to-plane ICP (``geometry.icp_point_to_plane``) of the cluster's
   points onto the model surface;
4. the pair whose pose explains the most of its cluster, weighted by how
   well the depth image agrees with it (``recognition.depth_consistency``)
   wins; it must explain ``min_fitness`` of its cluster and pass
   ``min_depth_fitness``;
5. with ``texture_check``: the image's SIFT features matched to the
   winner's (``recognition``'s ratio test) choose among the poses its
   shape allows: the pose itself, its half turns about the model's
   principal axes and, for a body of revolution, its turns about the axis
   in 30 deg steps, each upright and upside down; the candidate with the
   most matches within ``texture_check_radius_m`` is refit to them and the
   depth by the SIFT pipeline's geometric rescue, which keeps it only if
   enough matches agree closely and the depth agrees; else the shape's pose
   stands.

Geometry alone does not read labels: objects of one shape (the cans) are
told apart by size only; a symmetric shape's pose is fixed only up to its
symmetry (a can's turn about its axis, a box or a can upside down), unless
stage 5 reads the texture.

``recognise_combined`` runs the SIFT pipeline and falls back on this one
when texture fails; ``RECOGNISERS`` maps ``RecognitionOptions.method`` to
the function.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
import open3d as o3d
from pydrake.math import RigidTransform
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.camera import CameraIntrinsics, depth_to_points
from fusion_systems.vision.config import FpfhOptions, RecognitionOptions
from fusion_systems.vision.geometry import (icp_point_to_plane, nearest_rows,
                                            ransac_rigid, voxel_downsample)
from fusion_systems.vision.recognition import (STATUS_OK, RecognitionResult,
                                               _Frame, _per_model, _prepared,
                                               _ratio_matches, _recognise,
                                               _rescue, _revolution, _success,
                                               _surface_tree,
                                               check_feature_settings,
                                               depth_consistency, free_turn,
                                               recognise)
from fusion_systems.vision.uncertainty import (registration_covariance,
                                               surface_information)


def fpfh_features(points: np.ndarray, normals: np.ndarray,
                  options: FpfhOptions) -> np.ndarray:
    """(N, 33) FPFH descriptors of ``points`` with ``normals``."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    feature = o3d.pipelines.registration.compute_fpfh_feature(
        cloud, o3d.geometry.KDTreeSearchParamRadius(options.feature_radius_m))
    return np.asarray(feature.data).T.copy()


def scene_normals(points_C: np.ndarray, options: FpfhOptions) -> np.ndarray:
    """Normals of a depth cloud in C, oriented towards the camera centre."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_C))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=options.normal_radius_m, max_nn=30))
    normals = np.asarray(cloud.normals).copy()
    flip = np.einsum("ni,ni->n", normals, points_C) > 0
    normals[flip] *= -1
    return normals


@dataclasses.dataclass(frozen=True)
class _ModelFeatures:
    points_O: np.ndarray
    features: np.ndarray
    diameter: float


# A partial single-view model underestimates the object's size: a cluster
# up to this many times its diameter may still be it.
_MAX_WIDTH_RATIO = 1.5
# How many RANSAC hypotheses (most inliers per cluster point first) go on to
# ICP and the depth check.
_REFINED = 3

def _model_features(model: ObjectModel, options: FpfhOptions) -> _ModelFeatures:
    """The model's voxel-grid points and their FPFH features, computed once
    per model and options (in ``recognition``'s per-model cache)."""
    def make(m):
        points = voxel_downsample(m.points_O, options.voxel_m)
        _, nearest = _surface_tree(m).query(points)
        features = fpfh_features(points, m.normals_O[nearest], options)
        diameter = float(np.linalg.norm(points.max(0) - points.min(0)))
        return _ModelFeatures(points, features, diameter)
    return _per_model(model, ("fpfh", dataclasses.astuple(options)), make)


def clusters(points: np.ndarray, options: FpfhOptions) -> list[np.ndarray]:
    """Index arrays of the clusters of ``points`` (points closer than
    ``cluster_distance_m`` are connected), largest first, at most
    ``max_clusters`` with at least ``min_cluster_points`` each."""
    if len(points) == 0:
        return []
    pairs = cKDTree(points).query_pairs(options.cluster_distance_m,
                                        output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(points), len(points)))
    _, label = connected_components(graph, directed=False)
    sizes = np.bincount(label)
    # Largest first; equal sizes keep the labels' order.
    order = np.lexsort((np.arange(len(sizes)), -sizes))
    return [np.flatnonzero(label == k) for k in order[:options.max_clusters]
            if sizes[k] >= options.min_cluster_points]


def _matches(scene_features: np.ndarray, model: _ModelFeatures,
             mutual: bool) -> np.ndarray:
    """(M, 2) pairs (scene index, model index): each scene point's nearest
    model feature, only those that are each other's nearest if ``mutual``
    (``geometry.nearest_rows``: exact, whatever BLAS does)."""
    to_model, to_scene = nearest_rows(scene_features, model.features)
    n = len(scene_features)
    keep = to_scene[to_model] == np.arange(n) if mutual else np.ones(n, bool)
    return np.column_stack([np.flatnonzero(keep), to_model[keep]])


def recognise_geometric(rgb: np.ndarray, depth: np.ndarray,
                        intrinsics: CameraIntrinsics, models: list[ObjectModel],
                        *, X_WC: RigidTransform,
                        options: RecognitionOptions | None = None
                        ) -> RecognitionResult:
    """Recognises the object in a depth image by its shape (stages in the
    module doc); the colour image is only validated.

    Args and returns as ``recognition.recognise``; ``confidence`` is the
    winner's RANSAC inlier count, ``matches`` and ``inliers`` the feature
    matches and RANSAC inliers per model in the largest cluster it was
    tried on, ``n_features`` the scene's voxel points, ``icp_rms_m`` and
    ``icp_fitness`` the winner's ICP, ``depth_fitness`` its
    ``depth_consistency``.
    """
    return _recognise_geometric(_prepared(rgb, depth, intrinsics, models, options),
                                models, X_WC)


def _recognise_geometric(frame: _Frame, models: list[ObjectModel],
                         X_WC: RigidTransform) -> RecognitionResult:
    """``recognise_geometric`` on a prepared frame."""
    options, depth, mask, intrinsics = (frame.options, frame.depth, frame.mask,
                                        frame.intrinsics)
    times = frame.times()
    fpfh = options.fpfh
    if fpfh.texture_check:
        check_feature_settings(models, options)
    start = time.perf_counter()
    points_C = voxel_downsample(depth_to_points(depth, intrinsics, mask), fpfh.voxel_m)
    groups = clusters(points_C, fpfh)
    times["roi"] += time.perf_counter() - start
    if not groups:
        return RecognitionResult(status="no object cluster", times_s=times,
                                 n_features=len(points_C))

    start = time.perf_counter()
    normals = scene_normals(points_C, fpfh)
    scene_features = fpfh_features(points_C, normals, fpfh)
    model_features = [_model_features(m, fpfh) for m in models]
    times["features"] = time.perf_counter() - start

    start = time.perf_counter()
    hypotheses = []
    matches, inliers = {}, {}
    for g, index in enumerate(groups):
        cluster_C = points_C[index]
        width = float(np.linalg.norm(cluster_C.max(0) - cluster_C.min(0)))
        for i, (model, features) in enumerate(zip(models, model_features)):
            if width > _MAX_WIDTH_RATIO * features.diameter + 2 * fpfh.cluster_distance_m:
                continue
            pairs = _matches(scene_features[index], features, fpfh.mutual_filter)
            if len(pairs) < 3:
                matches.setdefault(model.name, len(pairs))
                inliers.setdefault(model.name, 0)
                continue
            # Each cluster draws from its own stream: the result does not
            # depend on the order of the models.
            T, inlier = ransac_rigid(
                features.points_O[pairs[:, 1]], cluster_C[pairs[:, 0]],
                threshold=fpfh.ransac_threshold_m,
                iterations=fpfh.ransac_iterations,
                rng=np.random.default_rng([options.seed, g]),
                edge_tolerance=fpfh.edge_tolerance)
            if model.name not in matches:
                matches[model.name], inliers[model.name] = len(pairs), len(inlier)
            if len(inlier) >= 3:
                hypotheses.append((-len(inlier) / len(index), g, i, T, len(inlier)))
    best = None
    # ICP and the depth check on the most promising hypotheses only.
    for _, g, i, T, n_inliers in sorted(hypotheses, key=lambda h: h[:3])[:_REFINED]:
        model, cluster_C = models[i], points_C[groups[g]]
        T, rms, fitness = icp_point_to_plane(
            cluster_C, T, _surface_tree(model), model.points_O, model.normals_O,
            threshold=fpfh.icp_threshold_m)
        if T is None:
            continue
        consistency = depth_consistency(T, model, depth, intrinsics,
                                        tolerance=options.depth_tolerance)
        score = fitness * consistency
        if best is None or score > best[0]:
            best = (score, T, model, rms, fitness, consistency, n_inliers, cluster_C)
    times["registration"] = time.perf_counter() - start
    common = dict(n_features=len(points_C), matches=matches, inliers=inliers,
                  times_s=times)
    if best is None:
        return RecognitionResult(status="too few matches", **common)
    _, T, model, rms, fitness, consistency, n_inliers, cluster_C = best
    stages = dict(confidence=float(n_inliers), icp_rms_m=rms, icp_fitness=fitness,
                  icp_used=True, depth_fitness=consistency)
    if fitness < fpfh.min_fitness or consistency < fpfh.min_depth_fitness:
        return RecognitionResult(status="inconsistent with depth",
                                 model_name=model.name, **stages, **common)
    if fpfh.texture_check:
        start = time.perf_counter()
        checked = _texture_checked(T, model, frame)
        times["texture_check"] = time.perf_counter() - start
        if checked is not None:
            T, refit = checked
            stages.update(refit, turned_by_texture=True)
    start = time.perf_counter()
    covariance = registration_covariance(surface_information(
        T, cluster_C, model.points_O, model.normals_O, _surface_tree(model),
        threshold=fpfh.icp_threshold_m,
        depth_sigma_coefficient=options.depth_sigma_coefficient,
        free_twist=free_turn(model, options)))
    times["covariance"] = time.perf_counter() - start
    return _success(T, X_WC, STATUS_OK, model.name, covariance, stages, common)


def _turn(R: np.ndarray, c: np.ndarray) -> np.ndarray:
    """4x4 X_OS: the rotation R about the point c."""
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, c - R @ c
    return S


def _look_alikes(model: ObjectModel) -> list[np.ndarray]:
    """[X_OS], the identity first: the poses X_CO X_OS the model's shape
    allows as well as X_CO (stage 5), computed once per model."""
    def make(m):
        centre = m.points_O.mean(axis=0)
        q = m.points_O - centre
        _, axes = np.linalg.eigh(q.T @ q)
        flips = [_turn(2 * np.outer(a, a) - np.eye(3), centre) for a in axes.T]
        u = _revolution(m)
        if u is None:
            return [np.eye(4)] + flips
        a, c = u[:3], np.cross(u[:3], u[3:])  # the axis and its point
        # Upside down: half a turn about the principal axis most across a.
        flip = flips[int(np.argmin(np.abs(axes.T @ a)))]
        turns = [_turn(cv2.Rodrigues(a * np.radians(angle))[0], c)
                 for angle in range(0, 360, 30)]
        return turns + [S @ flip for S in turns]
    return _per_model(model, "look_alikes", make)


def _texture_checked(T: np.ndarray, model: ObjectModel, frame: _Frame):
    """Stage 5: (X_CO 4x4, stage fields) of the look-alike of ``T`` that the
    image's SIFT matches to ``model`` support, refit by the SIFT
    pipeline's rescue; None when the texture does not confirm one."""
    options = frame.options
    descriptors, p_CK = frame.lifted_features()
    if len(descriptors) < options.rescue_min_inliers:
        return None
    pairs = _ratio_matches(descriptors, [model], options)[model.name]
    p_O, p_C = model.keypoints_O[pairs[:, 1]], p_CK[pairs[:, 0]]
    best, agree = None, np.zeros(0, int)
    for S in _look_alikes(model):
        X = T @ S
        close = np.flatnonzero(np.linalg.norm(p_O @ X[:3, :3].T + X[:3, 3] - p_C, axis=1)
                               < options.fpfh.texture_check_radius_m)
        if len(close) > len(agree):
            best, agree = X, close
    if len(agree) < options.rescue_min_inliers:
        return None
    return _rescue(best, model, p_O, p_C, agree, frame.depth, frame.mask,
                   frame.intrinsics, options)


def recognise_combined(rgb: np.ndarray, depth: np.ndarray,
                       intrinsics: CameraIntrinsics, models: list[ObjectModel],
                       *, X_WC: RigidTransform,
                       options: RecognitionOptions | None = None
                       ) -> RecognitionResult:
    """``recognition.recognise`` (texture), and when it fails
    ``recognise_geometric`` (shape), whose stage times add to the first's
    (``times_s`` keys of the fallback are prefixed ``fpfh_``). The two
    share the frame's table mask and SIFT features, computed once."""
    frame = _prepared(rgb, depth, intrinsics, models, options)
    first = _recognise(frame, models, X_WC)
    if first.success:
        return first
    second = _recognise_geometric(frame, models, X_WC)
    times = dict(first.times_s, **{f"fpfh_{k}": v for k, v in second.times_s.items()})
    status = (second.status if second.success
              else f"sift: {first.status}; fpfh: {second.status}")
    return dataclasses.replace(second, status=status, times_s=times)


RECOGNISERS = {"sift": recognise, "fpfh": recognise_geometric,
               "combined": recognise_combined}
