"""Object recognition and 6D pose from one RGB-D frame (paper Section III-A-2).

``recognise`` runs these stages, each reported in ``RecognitionResult``:

0. region of interest: the table, the dominant plane of the depth image
   (seeded RANSAC, ``geometry.fit_plane``), is cut away so that SIFT runs only on what
   stands on it (the checkerboard lies on it and is ignored), on the crop
   around that region, enlarged 2x when it is small
   (``features.detect_features``);
1. SIFT features (``features.extract_sift``) matched against every stored
   model with Lowe's ratio test; the second neighbour of the test is the
   nearest one that belongs to another 3D point of the model, because a
   model merged from several views holds the same point more than once;
2. each model with enough matches: RANSAC (``geometry.ransac_rigid``,
   seeded and single-threaded, on 3D-3D correspondences: the image
   keypoints lifted with depth against the model keypoints in O); the model
   with the most inliers is recognised;
3. iterative least squares (``scipy.optimize.least_squares``) on eq. (1),
   the 3D reprojection error ``sum_i |X_CO F_i - C_i(x, y, z)|^2`` of the
   inliers, robustified (soft L1);
4. optionally point-to-plane ICP (``geometry.icp_point_to_plane``) of the
   object's depth points onto
   the model surface, kept only if it stays close to the feature pose (so
   that it cannot drift far about an axis of symmetry, which the features
   fix);
5. verification: where the depth image sees the model's surface at the
   final pose, it must agree with it (``depth_consistency``; occluders in
   front are allowed), which rejects the rare RANSAC pose built on a
   handful of coincidental matches;
6. rescue by geometry, when a view has few distinctive features (the
   mustard bottle's plain back, a small can behind fingers): a pose from
   ``rescue_min_inliers`` to ``min_inliers`` RANSAC inliers, or one that
   failed the depth check, is refit jointly to its matches and the
   object's depth points (``_joint_fit``), and kept, with the status
   ``STATUS_GEOMETRY`` and the number of agreeing matches as confidence,
   only if enough matches agree with it to within 3 mm, the model surface
   explains the depth points around it and the depth check passes with a
   stricter threshold.  The model is still the one the features chose:
   geometry alone does not tell the similar cans apart.

The pose goes into W through the calibrated camera pose: ``X_WO = X_WC X_CO``.
``covariance_O`` is the registration's covariance of the pose error in O
(``vision.uncertainty``; the camera calibration's share is the caller's).

Every stage is seeded and single-threaded where it draws or sums (no
Open3D), so the same images, models and seed give bit-identical results
whatever the machine load or thread count.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import time

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.pose_fitting.prior import without_turn
from fusion_systems.pose_fitting.symmetry import revolution_twist
from fusion_systems.vision.camera import CameraIntrinsics, backproject, depth_to_points
from fusion_systems.vision.config import RecognitionOptions
from fusion_systems.vision.features import detect_features
from fusion_systems.vision.geometry import (fit_plane, icp_point_to_plane,
                                            ransac_rigid, voxel_downsample)
from fusion_systems.vision.uncertainty import (feature_information,
                                               registration_covariance,
                                               surface_information)

STATUS_OK = "ok"
STATUS_GEOMETRY = "recognised by geometry (few features)"


@dataclasses.dataclass(frozen=True)
class RecognitionResult:
    """What ``recognise`` found.

    Attributes:
        status: ``"ok"``, ``STATUS_GEOMETRY`` (``"recognised by geometry
            (few features)"``: a rescued pose, stage 6) or why it failed
            (``"no depth"``, ``"no features"``, ``"too few matches"``,
            ``"too few inliers"``, ``"inconsistent with depth"``);
            ``success`` is true for the first two.
        model_name: the recognised model ("" on failure before a choice).
        X_CO, X_WO: the model frame's pose in the camera and in W (None on
            failure).
        translation_W: p_WO (3,), nan on failure.
        quaternion_wxyz: unit quaternion of R_WO (w, x, y, z), nan on failure.
        confidence: the number of RANSAC inliers of the chosen model (of a
            rescued pose: the number of its matches that agree with it).
        n_features: SIFT features in the region of interest.
        matches: ratio-test matches per model.
        inliers: RANSAC inliers per model.
        ransac_rms_m, lsq_rms_m: RMS 3D error of the inliers after RANSAC and
            after least squares; icp_rms_m and icp_fitness: the ICP's
            inlier RMS point-to-plane distance and fitness (nan if not run; of a rescued pose, the
            RMS distance and the fraction of the depth points near it that
            its model surface explains); icp_used: whether the ICP pose was
            kept.
        depth_fitness: ``depth_consistency`` of the final pose: the fraction
            of the model's visible, unoccluded points that the depth confirms.
        turned_by_texture: a geometric pose refit to the SIFT matches that
            agree with it or with one of its look-alikes
            (``FpfhOptions.texture_check``).
        covariance_O: (6, 6) covariance of the registration's pose error
            xi = [w; v] in O (X_CO_true = X_CO exp(xi), rad and m; see
            ``vision.uncertainty``), nan on failure.
        times_s: wall time of each stage.
    """

    status: str
    model_name: str = ""
    X_CO: RigidTransform | None = None
    X_WO: RigidTransform | None = None
    translation_W: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(3, np.nan))
    quaternion_wxyz: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(4, np.nan))
    confidence: float = 0.0
    n_features: int = 0
    matches: dict = dataclasses.field(default_factory=dict)
    inliers: dict = dataclasses.field(default_factory=dict)
    ransac_rms_m: float = float("nan")
    lsq_rms_m: float = float("nan")
    icp_rms_m: float = float("nan")
    icp_fitness: float = float("nan")
    icp_used: bool = False
    depth_fitness: float = float("nan")
    turned_by_texture: bool = False
    covariance_O: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full((6, 6), np.nan))
    times_s: dict = dataclasses.field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status in (STATUS_OK, STATUS_GEOMETRY)


@functools.lru_cache(maxsize=8)
def _pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) ray of each pixel, p_C = z * ray."""
    v, u = np.mgrid[0:intrinsics.height, 0:intrinsics.width]
    return np.stack([(u - intrinsics.cx) / intrinsics.fx,
                     (v - intrinsics.cy) / intrinsics.fy,
                     np.ones(u.shape)], axis=-1)


def table_free_mask(depth: np.ndarray, intrinsics: CameraIntrinsics, *,
                    plane_threshold: float = 0.006, above_plane: float = 0.008,
                    seed: int = 0) -> np.ndarray:
    """(H, W) bool: pixels with depth standing above the dominant plane."""
    z = np.asarray(depth, float)
    valid = np.isfinite(z) & (z > 0)
    rays = _pixel_rays(intrinsics)
    # Every sixth pixel in each direction is plenty for the plane.
    sub = valid[::6, ::6]
    points = z[::6, ::6][sub][:, None] * rays[::6, ::6][sub]
    if len(points) < 100:
        return valid
    n, d, _ = fit_plane(points, threshold=plane_threshold, iterations=200,
                        rng=np.random.default_rng(seed))
    if d < 0:  # orient the normal towards the camera (origin of C)
        n, d = -n, -d
    with np.errstate(invalid="ignore"):
        height = np.where(valid, z, 0.0) * (rays @ n) + d
    return valid & (height > above_plane)


class _ModelIndex:
    """A FLANN k-d forest over the descriptors of all the models, with each
    descriptor's model and 3D point."""

    def __init__(self, models: list[ObjectModel]):
        self.models = list(models)  # holding them keeps their ids unique
        self.owner = np.concatenate(
            [np.full(len(m.descriptors), i) for i, m in enumerate(models)])
        self.keypoints_O = np.concatenate(
            [np.asarray(m.keypoints_O, float).reshape(-1, 3) for m in models])
        self.first = np.cumsum([0] + [len(m.descriptors) for m in models])
        self.matcher = cv2.FlannBasedMatcher(dict(algorithm=1, trees=4),
                                             dict(checks=64))
        descriptors = np.concatenate(
            [np.asarray(m.descriptors, np.float32).reshape(-1, 128) for m in models])
        self.size = len(descriptors)
        if self.size:
            self.matcher.add([descriptors])
            # FLANN's randomised trees draw from OpenCV's global RNG: seed it
            # so the forest (and so the matches) do not depend on call order.
            cv2.setRNGSeed(0)
            self.matcher.train()


_INDEXES: "collections.OrderedDict[tuple, _ModelIndex]" = collections.OrderedDict()


def _model_index(models: list[ObjectModel]) -> _ModelIndex:
    """The index of these models, built once per list of models (FLANN is
    about 4x faster than brute force on a few thousand descriptors)."""
    key = tuple(id(m) for m in models)
    index = _INDEXES.get(key)
    if index is None or any(a is not b for a, b in zip(index.models, models)):
        index = _ModelIndex(models)
        _INDEXES[key] = index
        while len(_INDEXES) > 8:
            _INDEXES.popitem(last=False)
    return index


def _ratio_matches(query: np.ndarray, models: list[ObjectModel],
                   options: RecognitionOptions) -> dict[str, np.ndarray]:
    """Per model, (M, 2) index pairs (query, model keypoint) passing Lowe's
    ratio test against all the models' keypoints at once: the second
    neighbour is the nearest one of another 3D point (of this or of another
    model), so a feature common to two objects is ambiguous, as in Lowe's
    database matching."""
    index = _model_index(models)
    empty = np.zeros((0, 2), int)
    result = {m.name: empty for m in models}
    if index.size < 2 or len(query) == 0:
        return result
    k = min(4, index.size)
    knn = [m for m in index.matcher.knnMatch(query, k=k) if len(m) == k]
    if not knn:
        return result
    train = np.array([[m.trainIdx for m in ms] for ms in knn])
    distance = np.array([[m.distance for m in ms] for ms in knn])
    p = index.keypoints_O[train]
    owner = index.owner[train]
    distinct = ((np.linalg.norm(p - p[:, :1], axis=2)
                 > options.distinct_point_distance) | (owner != owner[:, :1]))
    # No other 3D point among the k neighbours: accept.
    has_second = distinct.any(axis=1)
    second = distance[np.arange(len(knn)), np.argmax(distinct, axis=1)]
    keep = ~has_second | (distance[:, 0] < options.ratio * second)
    query_index = np.array([ms[0].queryIdx for ms in knn])[keep]
    best, best_owner = train[keep, 0], owner[keep, 0]
    for i, model in enumerate(models):
        mine = best_owner == i
        result[model.name] = np.column_stack(
            [query_index[mine], best[mine] - index.first[i]])
    return result


def _ransac(p_O: np.ndarray, p_C: np.ndarray, options: RecognitionOptions):
    """RANSAC on given correspondences: (X_CO 4x4, inlier indices).  Each
    model's RANSAC draws from its own generator seeded with
    ``options.seed``, so the result does not depend on the models' order."""
    return ransac_rigid(p_O, p_C, threshold=options.ransac_threshold,
                        iterations=options.ransac_iterations,
                        rng=np.random.default_rng(options.seed))


def _rms(T: np.ndarray, p_O: np.ndarray, p_C: np.ndarray) -> float:
    r = p_O @ T[:3, :3].T + T[:3, 3] - p_C
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1))))


def _least_squares(T0: np.ndarray, p_O: np.ndarray, p_C: np.ndarray) -> np.ndarray:
    """Minimises eq. (1) over the pose, from T0; returns the 4x4 X_CO."""
    R0 = T0[:3, :3]

    def pose(x):
        dR, _ = cv2.Rodrigues(x[:3])
        return dR @ R0, x[3:]

    def residuals(x):
        R, t = pose(x)
        return (p_O @ R.T + t - p_C).ravel()

    x0 = np.concatenate([np.zeros(3), T0[:3, 3]])
    solution = least_squares(residuals, x0, loss="soft_l1", f_scale=0.003)
    R, t = pose(solution.x)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _icp(T_CO: np.ndarray, model: ObjectModel, depth: np.ndarray,
         mask: np.ndarray, intrinsics: CameraIntrinsics,
         options: RecognitionOptions):
    """Point-to-plane ICP of the scene points near the object onto the
    model: (X_CO 4x4 or None, inlier RMSE, fitness)."""
    near = _object_points(T_CO, model, depth, mask, intrinsics,
                          options.icp_threshold, max_points=None)
    if len(near) < 50:
        return None, float("nan"), float("nan")
    T, rms, fitness = icp_point_to_plane(
        voxel_downsample(near, 0.003), T_CO, _surface_tree(model),
        model.points_O, model.normals_O, threshold=options.icp_threshold)
    return T, rms, fitness


def _object_points(T: np.ndarray, model: ObjectModel, depth: np.ndarray,
                   mask: np.ndarray, intrinsics: CameraIntrinsics,
                   margin: float, *, max_points: int | None = 600) -> np.ndarray:
    """The depth points of ``mask`` within the model's bounding sphere (plus
    ``margin``) at pose ``T``, subsampled to about ``max_points`` (None:
    all)."""
    points_C = depth_to_points(depth, intrinsics, mask)
    centre_O = 0.5 * (model.points_O.min(0) + model.points_O.max(0))
    radius = np.max(np.linalg.norm(model.points_O - centre_O, axis=1))
    centre_C = T[:3, :3] @ centre_O + T[:3, 3]
    near = points_C[np.linalg.norm(points_C - centre_C, axis=1) < radius + margin]
    return near if max_points is None else near[::max(1, len(near) // max_points)]


def depth_consistency(T_CO: np.ndarray, model: ObjectModel, depth: np.ndarray,
                      intrinsics: CameraIntrinsics, *, tolerance: float = 0.008,
                      max_points: int = 4000) -> float:
    """How well a pose agrees with the depth image, occlusion-aware.

    The model's surface points facing the camera are projected into the
    depth image.  Where the measured depth is within ``tolerance`` of the
    predicted one the point agrees; where it is farther, the camera sees
    through the object's supposed place and the point disagrees; where it
    is nearer, something occludes it, which says nothing.

    Returns:
        agreeing / (agreeing + disagreeing), 0 when no point can be checked.
    """
    step = max(1, len(model.points_O) // max_points)
    p_C = model.points_O[::step] @ T_CO[:3, :3].T + T_CO[:3, 3]
    n_C = model.normals_O[::step] @ T_CO[:3, :3].T
    facing = (np.sum(n_C * p_C, axis=1) < 0) & (p_C[:, 2] > 0)
    p_C = p_C[facing]
    u = np.rint(p_C[:, 0] / p_C[:, 2] * intrinsics.fx + intrinsics.cx).astype(int)
    v = np.rint(p_C[:, 1] / p_C[:, 2] * intrinsics.fy + intrinsics.cy).astype(int)
    inside = (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    z = depth[v[inside], u[inside]]
    z_model = p_C[inside, 2]
    known = np.isfinite(z) & (z > 0)
    agree = known & (np.abs(z - z_model) < tolerance)
    disagree = known & (z > z_model + tolerance)
    total = agree.sum() + disagree.sum()
    return float(agree.sum() / total) if total else 0.0


def _validate(rgb, depth, intrinsics):
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3|4) uint8, got {rgb.dtype} {rgb.shape}")
    depth = np.asarray(depth, float)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    shape = (intrinsics.height, intrinsics.width)
    if rgb.shape[:2] != shape or depth.shape != shape:
        raise ValueError(f"rgb {rgb.shape[:2]} and depth {depth.shape} must "
                         f"match the intrinsics' {shape}")
    return rgb, depth


def _lifted_features(rgb, depth, mask, intrinsics, options):
    """SIFT descriptors in the mask and their keypoints lifted to 3D in C
    (those with a depth)."""
    uv, descriptors = detect_features(rgb, mask,
                                      upsample_below=options.upsample_below,
                                      equalise=options.equalise_brightness)
    p_CK = backproject(depth, intrinsics, uv)
    lifted = np.isfinite(p_CK).all(axis=1)
    return descriptors[lifted], p_CK[lifted]


def _check_models(models) -> None:
    if not models or not all(isinstance(m, ObjectModel) for m in models):
        raise ValueError("models must be a non-empty list of ObjectModel")
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise ValueError(f"models must have distinct names, got {names}")


@dataclasses.dataclass
class _Frame:
    """What every recogniser starts from (``_prepared``): the options, the
    checked images, the table-free mask, and the mask's SIFT features
    lifted to 3D, extracted when first asked for. ``recognise_combined``
    hands one frame to both its recognisers, so neither is computed
    twice."""

    options: RecognitionOptions
    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    mask: np.ndarray
    mask_s: float
    features: tuple | None = None

    def times(self) -> dict:
        """A recogniser's stage times to start from: ``{"roi": s}``, the
        mask's time for the first to ask and 0 after."""
        s, self.mask_s = self.mask_s, 0.0
        return {"roi": s}

    def lifted_features(self) -> tuple[np.ndarray, np.ndarray]:
        """``_lifted_features`` of the frame, extracted once."""
        if self.features is None:
            self.features = _lifted_features(self.rgb, self.depth, self.mask,
                                             self.intrinsics, self.options)
        return self.features


def _prepared(rgb, depth, intrinsics, models, options) -> _Frame:
    """The ``_Frame`` of the images, with the options (defaults if None);
    raises ValueError on malformed images or models."""
    options = RecognitionOptions() if options is None else dataclasses.replace(options)
    rgb, depth = _validate(rgb, depth, intrinsics)
    _check_models(models)
    start = time.perf_counter()
    mask = table_free_mask(depth, intrinsics, plane_threshold=options.plane_threshold,
                           above_plane=options.above_plane, seed=options.seed)
    return _Frame(options, rgb, depth, intrinsics, mask, time.perf_counter() - start)


def _best_model(models, pairs, matches, p_CK, options):
    """RANSAC on each model's matches; returns (model, T, inliers, p_O, p_C)
    of the model with the most inliers (None if none had enough matches)
    and every tried model's inlier count."""
    best = None
    inliers = {}
    # Most matches first; a model with no more matches than the best
    # inlier count so far cannot win.
    for model in sorted(models, key=lambda m: -matches[m.name]):
        pair = pairs[model.name]
        if len(pair) < max(options.min_matches, 3) or (
                best is not None and len(pair) <= len(best[2])):
            continue
        p_O, p_C = model.keypoints_O[pair[:, 1]], p_CK[pair[:, 0]]
        T, inlier = _ransac(p_O, p_C, options)
        inliers[model.name] = len(inlier)
        if best is None or len(inlier) > len(best[2]):
            best = (model, T, inlier, p_O, p_C)
    return best, inliers


def check_feature_settings(models: list[ObjectModel],
                           options: RecognitionOptions) -> None:
    """Raises ValueError, naming the model, if a model's SIFT features were
    not extracted as ``options.equalise_brightness`` says (its metadata's
    ``"sift_equalised"``; absent: raw): matched against each other, the two
    kinds of descriptor agree by chance only."""
    for model in models:
        equalised = bool(model.metadata.get("sift_equalised", False))
        if equalised != options.equalise_brightness:
            raise ValueError(
                f"model {model.name!r} holds SIFT features of the "
                f"{'equalised' if equalised else 'raw'} image, but "
                f"recognition.equalise_brightness is "
                f"{options.equalise_brightness}: acquire the model with "
                f"the same setting")


def recognise(rgb: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
              models: list[ObjectModel], *, X_WC: RigidTransform,
              options: RecognitionOptions | None = None) -> RecognitionResult:
    """Recognises the object in an RGB-D frame and estimates its pose.

    Args:
        rgb: (H, W, 3|4) uint8 colour image.
        depth: (H, W) depth in metres registered to ``rgb``.
        intrinsics: the camera.
        models: the candidate models (for example the whole database).
        X_WC: the camera's calibrated pose in W.
        options: tuning; defaults if None.

    Returns:
        The ``RecognitionResult``; on failure its ``status`` says why.

    Raises:
        ValueError: malformed images, an empty or repeated model list, or a
            model whose features were not extracted as
            ``options.equalise_brightness`` says.
    """
    return _recognise(_prepared(rgb, depth, intrinsics, models, options),
                      models, X_WC)


def _recognise(frame: _Frame, models: list[ObjectModel],
               X_WC: RigidTransform) -> RecognitionResult:
    """``recognise`` on a prepared frame."""
    options, depth, mask, intrinsics = (frame.options, frame.depth, frame.mask,
                                        frame.intrinsics)
    times = frame.times()
    check_feature_settings(models, options)
    if not mask.any():
        return RecognitionResult(status="no depth", times_s=times)

    start = time.perf_counter()
    descriptors, p_CK = frame.lifted_features()
    times["sift"] = time.perf_counter() - start
    if len(descriptors) < options.min_matches:
        return RecognitionResult(status="no features", n_features=len(descriptors),
                                 times_s=times)

    start = time.perf_counter()
    pairs = _ratio_matches(descriptors, models, options)
    matches = {name: len(p) for name, p in pairs.items()}
    times["matching"] = time.perf_counter() - start

    start = time.perf_counter()
    best, inliers = _best_model(models, pairs, matches, p_CK, options)
    times["ransac"] = time.perf_counter() - start
    common = dict(n_features=len(descriptors), matches=matches, inliers=inliers,
                  times_s=times)
    if best is None:
        return RecognitionResult(status="too few matches", **common)
    model, T, inlier, p_O, p_C = best
    few = len(inlier) < options.min_inliers
    rescue = options.rescue and len(inlier) >= options.rescue_min_inliers
    if few and not rescue:
        return RecognitionResult(status="too few inliers", model_name=model.name,
                                 confidence=float(len(inlier)), **common)
    ransac_rms = _rms(T, p_O[inlier], p_C[inlier])
    stages = dict(confidence=float(len(inlier)), ransac_rms_m=ransac_rms)
    if not few:
        T, refined = _refine(T, model, p_O[inlier], p_C[inlier], depth, mask,
                             intrinsics, options, times)
        stages.update(refined)
    status = STATUS_OK
    if few or stages["depth_fitness"] < options.min_depth_fitness:
        start = time.perf_counter()
        rescued = (_rescue(T, model, p_O, p_C, inlier, depth, mask,
                           intrinsics, options) if rescue else None)
        times["rescue"] = time.perf_counter() - start
        if rescued is None:
            return RecognitionResult(
                status="too few inliers" if few else "inconsistent with depth",
                model_name=model.name, **stages, **common)
        T, refined = rescued
        stages.update(refined)
        status = STATUS_GEOMETRY

    start = time.perf_counter()
    covariance = _covariance(T, model, p_O, p_C, depth, mask, intrinsics,
                             options)
    times["covariance"] = time.perf_counter() - start
    return _success(T, X_WC, status, model.name, covariance, stages, common)


def _success(T, X_WC, status, model_name, covariance, stages, common):
    X_CO = RigidTransform(RotationMatrix(T[:3, :3]), T[:3, 3])
    X_WO = X_WC @ X_CO
    return RecognitionResult(
        status=status, model_name=model_name, X_CO=X_CO, X_WO=X_WO,
        translation_W=X_WO.translation().copy(),
        quaternion_wxyz=X_WO.rotation().ToQuaternion().wxyz(),
        covariance_O=covariance, **stages, **common)


def _covariance(T: np.ndarray, model: ObjectModel, p_O: np.ndarray,
                p_C: np.ndarray, depth: np.ndarray, mask: np.ndarray,
                intrinsics: CameraIntrinsics, options: RecognitionOptions
                ) -> np.ndarray:
    """The registration covariance at the final pose ``T``: the matches it
    maps within the RANSAC threshold and the object's depth points within
    the ICP threshold of the model surface."""
    agree = _agreeing(T, p_O, p_C, options.ransac_threshold)
    scene_C = voxel_downsample(_object_points(
        T, model, depth, mask, intrinsics, options.icp_threshold,
        max_points=None), 0.003)
    return registration_covariance(
        feature_information(T, p_O[agree], p_C[agree], intrinsics,
                            keypoint_sigma_px=options.keypoint_sigma_px,
                            depth_sigma_coefficient=options.depth_sigma_coefficient),
        surface_information(T, scene_C, model.points_O, model.normals_O,
                            _surface_tree(model), threshold=options.icp_threshold,
                            depth_sigma_coefficient=options.depth_sigma_coefficient,
                            free_twist=free_turn(model, options)))


def _refine(T: np.ndarray, model: ObjectModel, p_O: np.ndarray, p_C: np.ndarray,
            depth: np.ndarray, mask: np.ndarray, intrinsics: CameraIntrinsics,
            options: RecognitionOptions, times: dict):
    """Stages 3 to 5 from the RANSAC pose ``T`` and its inliers: least
    squares, bounded ICP, depth check, each timed into ``times``.  Returns
    (X_CO 4x4, the result's stage fields)."""
    start = time.perf_counter()
    T = _least_squares(T, p_O, p_C)
    lsq_rms = _rms(T, p_O, p_C)
    times["least_squares"] = time.perf_counter() - start

    icp_rms = icp_fitness = float("nan")
    icp_used = False
    if options.icp:
        start = time.perf_counter()
        T_icp, icp_rms, icp_fitness = _icp(T, model, depth, mask, intrinsics, options)
        u = _revolution(model) if options.icp_keeps_feature_turn else None
        if T_icp is not None and u is not None:
            T_icp = without_turn(RigidTransform(T), RigidTransform(T_icp),
                                 u).GetAsMatrix4()
        if T_icp is not None:
            change = RigidTransform(np.linalg.inv(T) @ T_icp)
            if (np.linalg.norm(change.translation()) < options.icp_max_change[0]
                    and change.rotation().ToAngleAxis().angle()
                    < options.icp_max_change[1]):
                T, icp_used = T_icp, True
        times["icp"] = time.perf_counter() - start
    start = time.perf_counter()
    depth_fitness = depth_consistency(T, model, depth, intrinsics,
                                      tolerance=options.depth_tolerance)
    times["verification"] = time.perf_counter() - start
    return T, dict(lsq_rms_m=lsq_rms, icp_rms_m=icp_rms, icp_fitness=icp_fitness,
                   icp_used=icp_used, depth_fitness=depth_fitness)


_SURFACES: "collections.OrderedDict[tuple, tuple]" = collections.OrderedDict()
# Entries in the per-model cache: each model keeps a few (its k-d tree,
# its turn of revolution, its FPFH features, ...), and a cache smaller than
# the database searched is emptied by every frame (42 models of every
# resting pose in the vision benchmark).
MODEL_CACHE_SIZE = 512


def _per_model(model: ObjectModel, key: str, make):
    """``make(model)``, computed once per model (and ``key``)."""
    entry = _SURFACES.get((id(model), key))
    if entry is None or entry[0] is not model:
        entry = (model, make(model))
        _SURFACES[(id(model), key)] = entry
        while len(_SURFACES) > MODEL_CACHE_SIZE:
            _SURFACES.popitem(last=False)
    return entry[1]


def _surface_tree(model: ObjectModel) -> cKDTree:
    """A k-d tree of the model's surface points, built once per model."""
    return _per_model(model, "tree", lambda m: cKDTree(m.points_O))


def free_turn(model: ObjectModel, options: RecognitionOptions) -> np.ndarray | None:
    """The twist the covariance's depth points are blind to: the model's
    turn of revolution with ``options.revolution_turn_from_features`` (None
    without, or when the model has none)."""
    if not options.revolution_turn_from_features:
        return None
    return _revolution(model)


def _revolution(model: ObjectModel) -> np.ndarray | None:
    """The model's turn of revolution (``symmetry.revolution_twist``),
    computed once per model."""
    return _per_model(model, "revolution",
                      lambda m: revolution_twist(m.points_O))


def _joint_fit(T: np.ndarray, model: ObjectModel, p_O: np.ndarray,
               p_C: np.ndarray, scene_C: np.ndarray,
               thresholds: list[float]) -> np.ndarray:
    """The pose minimising, together, the 3D error of the feature matches
    ``(p_O, p_C)`` (eq. 1) and the point-to-plane distances of the object's
    depth points ``scene_C`` to the model surface (correspondences within
    each of ``thresholds`` in turn, re-found twice per threshold), soft-L1
    robust.  The depth points fix what the few features fix badly, and the
    features fix what the surface leaves free (the can's turn about its
    axis)."""
    tree = _surface_tree(model)
    for threshold in thresholds:
        for _ in range(2):
            q_O = (scene_C - T[:3, 3]) @ T[:3, :3]
            distance, index = tree.query(q_O, distance_upper_bound=threshold)
            found = np.isfinite(distance)
            s_C, m_O = scene_C[found], model.points_O[index[found]]
            n_O = model.normals_O[index[found]]
            R0 = T[:3, :3]

            def residuals(x):
                R = cv2.Rodrigues(x[:3])[0] @ R0
                plane = np.sum(n_O * ((s_C - x[3:]) @ R - m_O), axis=1)
                return np.concatenate([(p_O @ R.T + x[3:] - p_C).ravel(), plane])

            x = least_squares(residuals, np.concatenate([np.zeros(3), T[:3, 3]]),
                              loss="soft_l1", f_scale=0.003).x
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = cv2.Rodrigues(x[:3])[0] @ R0, x[3:]
    return T


def _agreeing(T: np.ndarray, p_O: np.ndarray, p_C: np.ndarray,
              threshold: float) -> np.ndarray:
    """(M,) bool: the matches that pose ``T`` maps within ``threshold``."""
    return np.linalg.norm(p_O @ T[:3, :3].T + T[:3, 3] - p_C, axis=1) < threshold


def _rescue(T: np.ndarray, model: ObjectModel, p_O: np.ndarray, p_C: np.ndarray,
            inlier: np.ndarray, depth: np.ndarray, mask: np.ndarray,
            intrinsics: CameraIntrinsics, options: RecognitionOptions):
    """Stage 6: a failed feature pose ``T`` of ``model``, fitted to the
    model's matches ``(p_O, p_C)`` indexed by ``inlier``, refit jointly with
    the object's depth points (``_joint_fit``), kept only if at least
    ``rescue_min_inliers`` matches agree with it within
    ``rescue_inlier_threshold`` (a pose turned half a turn, which the
    near-symmetric mustard bottle's shape allows, does not pass), the model
    surface explains the depth points near it and the depth agrees
    strictly.  Returns (X_CO 4x4, stage fields) or None."""
    scene_C = _object_points(T, model, depth, mask, intrinsics,
                             max(options.rescue_fit_thresholds))
    if len(scene_C) < 50:
        return None
    T = _joint_fit(T, model, p_O[inlier], p_C[inlier], scene_C,
                   options.rescue_fit_thresholds)
    # The matches that agree with the fitted pose (some RANSAC inliers of
    # a few-match pose are wrong, some outliers right) refit it once more.
    agree = _agreeing(T, p_O, p_C, options.rescue_inlier_threshold)
    if agree.sum() >= options.rescue_min_inliers:
        T = _joint_fit(T, model, p_O[agree], p_C[agree], scene_C,
                       options.rescue_fit_thresholds[-1:])
        agree = _agreeing(T, p_O, p_C, options.rescue_inlier_threshold)
    tolerance = options.rescue_tolerance
    scene_C = _object_points(T, model, depth, mask, intrinsics, tolerance)
    distance, _ = _surface_tree(model).query((scene_C - T[:3, 3]) @ T[:3, :3])
    explained = distance < tolerance
    fitness = float(explained.mean()) if len(scene_C) else 0.0
    if (agree.sum() < options.rescue_min_inliers
            or fitness < options.rescue_min_fitness):
        return None
    depth_fitness = depth_consistency(T, model, depth, intrinsics,
                                      tolerance=tolerance)
    if depth_fitness < options.rescue_min_depth_fitness:
        return None
    return T, dict(confidence=float(agree.sum()),
                   lsq_rms_m=_rms(T, p_O[agree], p_C[agree]),
                   icp_rms_m=float(np.sqrt(np.mean(distance[explained] ** 2))),
                   icp_fitness=fitness, icp_used=False, depth_fitness=depth_fitness)
