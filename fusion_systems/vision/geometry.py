"""Seeded, single-threaded registration primitives.

Open3D's RANSAC and ICP run on several threads and sum in whatever order the
threads finish, so the same seed gave different poses under machine load.
Everything here is numpy (element-wise arithmetic, ``einsum`` without BLAS,
LAPACK on 3x3 and 6x6 systems) and ``cKDTree`` with one worker: the same
inputs and seed give bit-identical outputs whatever the thread count. The
one BLAS product (``nearest_rows``) only proposes candidates that the
fixed-order sums then decide between.
"""

import functools

import cv2
import numpy as np
from scipy.spatial import cKDTree
from threadpoolctl import ThreadpoolController


def kabsch(p_A: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """The rigid transform(s) T_BA minimising sum |T_BA p_A - p_B|^2.

    Args:
        p_A, p_B: (..., N, 3) corresponding points, N >= 3.

    Returns:
        (..., 4, 4) homogeneous transforms (a batch for batched input).
    """
    p_A, p_B = np.asarray(p_A, float), np.asarray(p_B, float)
    c_A, c_B = p_A.mean(axis=-2), p_B.mean(axis=-2)
    H = np.einsum("...ni,...nj->...ij", p_A - c_A[..., None, :],
                  p_B - c_B[..., None, :])
    U, _, Vt = np.linalg.svd(H)
    # A reflection (det -1) is turned into the nearest rotation.
    sign = np.sign(np.linalg.det(np.einsum("...ij,...jk->...ik", U, Vt)))
    D = np.zeros(H.shape)
    D[..., 0, 0] = D[..., 1, 1] = 1.0
    D[..., 2, 2] = np.where(sign == 0, 1.0, sign)
    R = np.einsum("...ji,...jk,...lk->...il", Vt, D, U)
    T = np.zeros(H.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = c_B - np.einsum("...ij,...j->...i", R, c_A)
    T[..., 3, 3] = 1.0
    return T


def transform_points(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """T p for (4, 4) T and (N, 3) p, without BLAS."""
    return np.einsum("ij,nj->ni", T[:3, :3], p) + T[:3, 3]


def _first_minima(rows, cols, approx, least, bound, exact) -> np.ndarray:
    """For the candidate entries (``rows``, ``cols``, ``approx``) of a
    matrix whose rows' least approximate values are ``least``: each row's
    first column of least exact value (``exact(rows, cols)``). The
    approximate values are within ``bound`` of the exact ones, so a row's
    least exact value is among its entries within ``2 bound`` of
    ``least``, and only those are computed exactly."""
    close = approx <= least[rows] + 2.0 * bound
    rows, cols = rows[close], cols[close]
    # Per row, the least exact value, ties to the first column.
    order = np.lexsort((cols, exact(rows, cols), rows))
    first = np.ones(len(order), bool)
    first[1:] = rows[order][1:] != rows[order][:-1]
    return cols[order][first]


@functools.cache
def _blas() -> ThreadpoolController:
    """The process's thread pools, found once (finding them takes
    milliseconds, as long as a small product)."""
    return ThreadpoolController()


# Rows of ``a`` per BLAS product in ``nearest_rows`` (a block and its
# distances stay in the CPU's cache).
_BLOCK_ROWS = 256


def nearest_rows(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each row of ``a``'s nearest row of ``b`` and each row of ``b``'s
    nearest row of ``a`` (squared Euclidean distance; ties to the first),
    exactly as ``argmin`` along each axis of the squared distances summed
    in fixed order, ``|a|^2 + |b|^2 - 2 a.b`` with ``einsum`` (no BLAS).

    BLAS products, a block of ``a``'s rows at a time, propose the nearest
    few, which is fast for descriptors in many dimensions (a k-d tree is
    not); the fixed-order sums decide among them, so the answer is bit for
    bit the same whatever BLAS, its kernels or its threads do.

    Args:
        a, b: (N, K) and (M, K) float arrays, N and M >= 1.

    Returns:
        ((N,) indices into ``b``, (M,) indices into ``a``).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or not len(a) or not len(b):
        raise ValueError(f"a and b must be non-empty (N, K) and (M, K) arrays, "
                         f"got {a.shape} and {b.shape}")
    norm_a, norm_b = np.einsum("nk,nk->n", a, a), np.einsum("mk,mk->m", b, b)
    # A K-term dot product summed in any order is within about K eps
    # |a||b| of the exact one (Higham 2002, Accuracy and Stability of
    # Numerical Algorithms, section 3.1), and |a||b| <= (|a|^2 + |b|^2) / 2;
    # the subtraction adds a few eps of the same scale: 8 (K + 4) eps is
    # a wide margin.
    bound = 8.0 * (a.shape[1] + 4) * np.finfo(float).eps * (norm_a.max() + norm_b.max())
    row_least = np.empty(len(a))
    col_least = np.full(len(b), np.inf)
    row_candidates, col_candidates = [], []
    # One thread: beside other work on a 2-core machine, OpenBLAS's two
    # threads made FPFH's registration twice as slow (README, Vision).
    with _blas().limit(limits=1, user_api="blas"):
        for start in range(0, len(a), _BLOCK_ROWS):
            block = slice(start, start + _BLOCK_ROWS)
            # -2 a: exact (a power of two), and one pass fewer than -2 (a b).
            approx = (-2.0 * a[block]) @ b.T
            approx += norm_b
            approx += norm_a[block, None]
            row_least[block] = least = approx.min(axis=1)
            # flatnonzero: np.nonzero of a 2-D mask is ten times slower.
            i, j = np.divmod(np.flatnonzero(approx <= least[:, None] + 2.0 * bound),
                             len(b))
            row_candidates.append((i + start, j, approx[i, j]))
            # Against the least so far, which only falls: what is dropped
            # here is beyond the final least too.
            col_least = np.minimum(col_least, approx.min(axis=0))
            i, j = np.divmod(np.flatnonzero(approx <= col_least + 2.0 * bound), len(b))
            col_candidates.append((j, i + start, approx[i, j]))

    def exact(i, j):
        return (norm_a[i] + norm_b[j]) - 2.0 * np.einsum("ik,ik->i", a[i], b[j])

    rows = [np.concatenate(c) for c in zip(*row_candidates)]
    cols = [np.concatenate(c) for c in zip(*col_candidates)]
    return (_first_minima(*rows, row_least, bound, exact),
            _first_minima(*cols, col_least, bound, lambda j, i: exact(i, j)))


def _squared_distances(T: np.ndarray, p_A: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """(H, N) |T[h] p_A[n] - p_B[n]|^2 for (H, 4, 4) T, element-wise: an
    ``einsum`` over the hypotheses took 70 ms for 2000 of them on 200
    points, this 11 ms. The terms are summed in the order that ``einsum``
    summed them ((x + z) + y), so the hypotheses' inliers are bit for bit
    what they were."""
    R, x = T[:, :3, :3], p_A.T
    moved = (R[:, :, 0, None] * x[0] + R[:, :, 2, None] * x[2]
             + R[:, :, 1, None] * x[1]) + T[:, :3, 3, None]
    moved -= p_B.T
    moved *= moved
    return (moved[:, 0] + moved[:, 1]) + moved[:, 2]


_EDGES = ((0, 1), (1, 2), (0, 2))


def _edge_lengths(p: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """(H, 3) lengths of the edges of each drawn triple of points, the
    squares summed in ``np.linalg.norm``'s order; looked up in the matrix
    of every pair's distance when it has fewer entries than the draws'
    edges (FPFH's 11-205 matches against 40,000 triples: five to ten
    times faster than the differences of the draws)."""
    if len(p) ** 2 <= len(_EDGES) * len(draws):
        x = p[:, None, :] - p[None, :, :]
        x *= x
        distance = np.sqrt((x[..., 0] + x[..., 1]) + x[..., 2])
        return np.stack([distance[draws[:, i], draws[:, j]] for i, j in _EDGES], axis=1)
    return np.stack([np.linalg.norm(p[draws[:, i]] - p[draws[:, j]], axis=1)
                     for i, j in _EDGES], axis=1)


def ransac_rigid(p_A: np.ndarray, p_B: np.ndarray, *, threshold: float,
                 iterations: int, rng: np.random.Generator,
                 edge_tolerance: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC over 3D-3D correspondences ``p_A[i] <-> p_B[i]``.

    Every hypothesis is a Kabsch fit of 3 distinct correspondences drawn
    from ``rng``; the best has the most inliers (distance < ``threshold``),
    ties broken by the smaller sum of the inliers' squared distances, then
    by the earlier draw.  The best is refit to its inliers once and kept if
    that does not lose inliers.

    With ``edge_tolerance``, as Open3D's edge-length checker (for
    correspondences with few inliers, such as FPFH's), 20 x ``iterations``
    triples are drawn and the first ``iterations`` whose three edge lengths
    agree between A and B within that fraction are the hypotheses (a rigid
    transform keeps lengths).

    Returns:
        (T_BA 4x4, sorted inlier indices); identity and no inliers when
        fewer than 3 correspondences are given.
    """
    n = len(p_A)
    if n < 3:
        return np.eye(4), np.zeros(0, int)
    draws = rng.integers(0, n, size=(iterations * (1 if edge_tolerance is None
                                                   else 20), 3))
    distinct = ((draws[:, 0] != draws[:, 1]) & (draws[:, 1] != draws[:, 2])
                & (draws[:, 0] != draws[:, 2]))
    draws = draws[distinct]
    if edge_tolerance is not None:
        length_A, length_B = _edge_lengths(p_A, draws), _edge_lengths(p_B, draws)
        agree = np.all(np.abs(length_A - length_B)
                       <= edge_tolerance * np.maximum(length_A, length_B), axis=1)
        draws = draws[agree][:iterations]
    if len(draws) == 0:
        return np.eye(4), np.zeros(0, int)
    T = kabsch(p_A[draws], p_B[draws])
    squared = _squared_distances(T, p_A, p_B)
    inlier = squared < threshold ** 2
    count = inlier.sum(axis=1)
    cost = np.where(inlier, squared, 0.0).sum(axis=1)
    # lexsort: the last key is the primary one; equal keys keep draw order.
    best = np.lexsort((np.arange(len(draws)), cost, -count))[0]
    T_best, inliers = T[best], np.flatnonzero(inlier[best])
    if len(inliers) < 3:  # a degenerate draw: nothing to refit
        return T_best, inliers
    refit = kabsch(p_A[inliers], p_B[inliers])
    refit_inliers = np.flatnonzero(
        np.sum((transform_points(refit, p_A) - p_B) ** 2, axis=1)
        < threshold ** 2)
    if len(refit_inliers) >= len(inliers):
        return refit, refit_inliers
    return T_best, inliers


def fit_plane(points: np.ndarray, *, threshold: float, iterations: int,
              rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """The dominant plane n . p + d = 0 of ``points`` (RANSAC on 3-point
    planes, most inliers, ties to the earlier draw), refit by least squares
    (SVD) to its inliers.

    Returns:
        (unit n, d, inlier mask of ``points`` after the refit).

    Raises:
        ValueError: fewer than 3 points.
    """
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ValueError(f"points must be (N >= 3, 3), got {points.shape}")
    draws = points[rng.integers(0, len(points), size=(iterations, 3))]
    normal = np.cross(draws[:, 1] - draws[:, 0], draws[:, 2] - draws[:, 0])
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-12
    normal, anchor = normal[ok] / norm[ok, None], draws[ok, 0]
    offset = -np.einsum("hi,hi->h", normal, anchor)
    count = np.array([np.count_nonzero(
        np.abs(np.einsum("ni,i->n", points, n) + d) < threshold)
        for n, d in zip(normal, offset)])
    best = int(np.argmax(count))
    inliers = np.abs(np.einsum("ni,i->n", points, normal[best])
                     + offset[best]) < threshold
    centre = points[inliers].mean(axis=0)
    _, _, vt = np.linalg.svd(points[inliers] - centre, full_matrices=False)
    n = vt[2] if vt[2] @ normal[best] > 0 else -vt[2]
    d = float(-n @ centre)
    return n, d, np.abs(np.einsum("ni,i->n", points, n) + d) < threshold


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """The mean point of every occupied voxel, in voxel index order."""
    key = np.floor(np.asarray(points, float) / voxel).astype(np.int64)
    if not len(key):
        return np.zeros((0, 3))
    low = key.min(axis=0)
    span = key.max(axis=0) - low + 1
    if np.prod(span.astype(float)) < 2.0 ** 62:
        # One integer per voxel, in the same (x, y, z) order: np.unique of
        # rows sorts seven times slower.
        key = ((key[:, 0] - low[0]) * span[1] + (key[:, 1] - low[1])) * span[2] \
            + (key[:, 2] - low[2])
        _, group, count = np.unique(key, return_inverse=True, return_counts=True)
    else:
        _, group, count = np.unique(key, axis=0, return_inverse=True,
                                    return_counts=True)
    group = group.ravel()
    total = np.zeros((len(count), 3))
    np.add.at(total, group, points)
    return total / count[:, None]


def point_to_plane_jacobian(q_A: np.ndarray, n_A: np.ndarray) -> np.ndarray:
    """(N, 6) derivative of the residuals n . (q - m) with respect to a
    perturbation [w; v] of the points' frame A, q -> q + w x q + v, of the
    points ``q_A`` with the planes' normals ``n_A`` (both in A)."""
    return np.column_stack([np.cross(q_A, n_A), n_A])


def icp_point_to_plane(scene_B: np.ndarray, T_BA: np.ndarray, tree: cKDTree,
                       points_A: np.ndarray, normals_A: np.ndarray, *,
                       threshold: float, max_iterations: int = 30,
                       tolerance: float = 1e-7):
    """Point-to-plane ICP of ``scene_B`` onto the surface (``points_A``,
    ``normals_A``, with ``tree`` over ``points_A``) from ``T_BA``: each
    iteration pairs every scene point with its nearest surface point within
    ``threshold`` and takes one Gauss-Newton step (a 6x6 solve) on the
    point-to-plane distances, until the step is below ``tolerance``.  The
    step leaves out the directions the surface does not constrain (a
    cylinder's turn about its axis; Zhang, Kaess and Singh 2016,
    "degeneracy-aware" solutions), where noise alone would move the pose.

    Returns:
        (T_BA 4x4, inlier RMS distance, fitness = the fraction of the scene
        points paired), or (None, nan, nan) when fewer than 6 points pair.
    """
    T = np.array(T_BA, float)
    scale = float(np.sqrt(np.mean(np.sum(
        (points_A - points_A.mean(axis=0)) ** 2, axis=1))))
    for _ in range(max_iterations):
        q_A = np.einsum("ji,nj->ni", T[:3, :3], scene_B - T[:3, 3])
        distance, index = tree.query(q_A, distance_upper_bound=threshold)
        paired = np.isfinite(distance)
        if paired.sum() < 6:
            return None, float("nan"), float("nan")
        q, m, n = q_A[paired], points_A[index[paired]], normals_A[index[paired]]
        r = np.einsum("ni,ni->n", n, q - m)
        x = _constrained_step(point_to_plane_jacobian(q, n), r, scale)
        step = np.eye(4)
        step[:3, :3] = cv2.Rodrigues(x[:3])[0]
        step[:3, 3] = x[3:]
        T = T @ step
        if np.linalg.norm(x) < tolerance:
            break
    q_A = np.einsum("ji,nj->ni", T[:3, :3], scene_B - T[:3, 3])
    distance, index = tree.query(q_A, distance_upper_bound=threshold)
    paired = np.isfinite(distance)
    if paired.sum() < 6:
        return None, float("nan"), float("nan")
    r = np.einsum("ni,ni->n", normals_A[index[paired]],
                  q_A[paired] - points_A[index[paired]])
    return T, float(np.sqrt(np.mean(r ** 2))), float(paired.mean())



def _constrained_step(J: np.ndarray, r: np.ndarray, scale: float) -> np.ndarray:
    """The least-squares step x of J x = r within the well-constrained
    directions: eigenvalues of J^T J (rotation scaled by the model's size
    ``scale``, so that both halves are in metres) below 1e-3 of the largest
    are left out.  Moving the scene by -x in A is moving A by +x."""
    s = np.array([scale] * 3 + [1.0] * 3)
    Js = J / s
    H = np.einsum("ni,nj->ij", Js, Js)
    g = np.einsum("ni,n->i", Js, r)
    values, vectors = np.linalg.eigh(H)
    keep = values > 1e-3 * values[-1]
    y = vectors[:, keep] @ ((vectors[:, keep].T @ g) / values[keep])
    return y / s
