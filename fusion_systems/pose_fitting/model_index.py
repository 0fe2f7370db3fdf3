"""Per-model work done once: the KD-trees, normals, curvature and scale of a
model cloud.

:func:`model_index` caches its result (a small LRU of the last few models)
keyed on the arrays' identity, shape, data pointer and a checksum of a strided
subsample of rows. The cache holds a reference to the arrays, so an id cannot
be recycled while its entry lives; an array edited in place in rows the
subsample skips would still hit the stale entry: pass a fresh array after
editing a model.
"""

from __future__ import annotations

import collections
import dataclasses
import zlib

import numpy as np
from scipy.spatial import cKDTree

from fusion_systems.pose_fitting.validation import check_model, check_normals

_CACHE_SIZE = 8
_CHECKSUM_ROWS = 64
_NORMAL_NEIGHBOURS = 20
_CURVATURE_NEIGHBOURS = 16
# Neighbours whose normals differ by more than this lie across a crease (a
# box's edge, a can's rim): they are left out of the curvature fit, so a
# crease reads as the faces either side of it, not as a huge curvature.
_CREASE_COSINE = np.cos(np.radians(30.0))
# Principal curvatures are capped at 1 / (this many sample spacings): the
# first-order normal then turns by at most about half a radian across the
# gap to the next sample (scans' facets otherwise read as curvatures of
# thousands per metre).
_CURVATURE_CAP_SPACINGS = 3.0
_cache: collections.OrderedDict = collections.OrderedDict()


@dataclasses.dataclass(frozen=True, eq=False)
class ModelIndex:
    """A model cloud ready for nearest-point queries.

    Attributes:
        points_O: (N, 3) model points in O.
        normals_O: (N, 3) unit normals, outward (given, or estimated by
            Open3D and oriented away from the centroid).
        shape_operators_O: (N, 3, 3) the surface's shape operator (Weingarten
            map) S at each sample, symmetric, S m = 0: a displacement dp along
            the surface turns the normal by dm = S dp (see
            :func:`shape_operators`). Zero on planes; 1/r across a cylinder
            of radius r.
        plane_variances_O: (N,) how well the model itself knows the surface
            at each sample (m^2): the mean squared residual of the sample on
            its neighbours' tangent planes (the neighbours its normals are
            estimated from). A fit uses the nearest sample's plane; its
            neighbours' planes predict otherwise by about this much: zero on
            a plane, tiny on a smooth densely sampled surface, the facets'
            normal noise times their distance on a scan, and the distance
            to the crease near an edge; plus the sample's own error
            squared when the model gives one (``model_index``'s
            ``sigmas_O``: an acquired model's, from how the camera saw it).
        normal_variances_O: (N,) the same for the normals (rad^2 per tangent
            axis): half the mean |m_k - m|^2 over the neighbours; large near
            a crease, where which face a contact lies on is not known.
        tree: cKDTree over ``points_O``.
        radius: RMS distance of the points from their centroid (m): the
            length that makes rotations and translations comparable.
        spacing: Median distance between neighbouring samples (m).
        centre: The points' centroid in O.
    """

    points_O: np.ndarray
    normals_O: np.ndarray
    shape_operators_O: np.ndarray
    plane_variances_O: np.ndarray
    normal_variances_O: np.ndarray
    tree: cKDTree
    radius: float
    spacing: float
    centre: np.ndarray

    def __post_init__(self):
        # Points, normals, plane and normal maps side by side: one gather per query.
        object.__setattr__(self, "_table", np.hstack(
            [self.points_O, self.normals_O,
             plane_maps(self.points_O, self.normals_O, self.radius).reshape(-1, 28),
             normal_maps(self.points_O, self.normals_O,
                         self.shape_operators_O).reshape(-1, 12),
             self.plane_variances_O[:, None], self.normal_variances_O[:, None]]))

    def nearest(self, p_O: np.ndarray):
        """Nearest model point of each row of ``p_O``: (indices, points,
        normals), one vectorised query."""
        _, index = self.tree.query(p_O)
        rows = self._table[index]
        return index, rows[:, :3], rows[:, 3:6]

    def nearest_rows(self, p_O: np.ndarray) -> np.ndarray:
        """(M, 48) rows [point (3), normal (3), plane map (7 x 4, row-major),
        normal map (3 x 4, row-major), plane variance, normal variance] of
        the nearest sample of each row of
        ``p_O`` (finite, M >= 1; see :func:`plane_maps`, :func:`normal_maps`),
        for the fast method's loop."""
        return self._table[self.tree.query(p_O)[1]]

    def surface_distances(self, p_O: np.ndarray) -> np.ndarray:
        """Distances (m) of ``p_O`` to the surface the samples describe: to
        the nearest sample's tangent plane, plus any tangential offset beyond
        three sample spacings (so far points are not measured as on-plane)."""
        _, s, m = self.nearest(p_O)
        return plane_distances(p_O, s, m, self.spacing)


def plane_maps(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """(N, 7, 4) per sample s with normal m the affine map K taking a point p
    (homogeneous, [p, 1]) to [p x m / L, m, m . (p - s)], L = ``radius``: the
    point-to-plane residual of p on the sample's tangent plane and its
    Jacobian row in the twist (L w, v) of p (see observability.contact_rows).
    Stored per model, so that a solver iteration gets all its contacts' rows
    in one batched product instead of a dozen small ones."""
    K = np.zeros((len(points), 7, 4))
    mx, my, mz = (normals / radius).T
    # p x m = -[m]x p.
    K[:, 0, 1], K[:, 0, 2] = mz, -my
    K[:, 1, 0], K[:, 1, 2] = -mz, mx
    K[:, 2, 0], K[:, 2, 1] = my, -mx
    K[:, 3:6, 3] = normals
    K[:, 6, :3] = normals
    K[:, 6, 3] = -np.einsum("ij,ij->i", normals, points)
    return K


def normal_maps(points: np.ndarray, normals: np.ndarray,
                shape_operators: np.ndarray) -> np.ndarray:
    """(N, 3, 4) per sample s with normal m and shape operator S the affine
    map [S | m - S s] taking a point p (homogeneous) to the surface normal
    interpolated to first order at p, m + S (p - s): the contact-normal
    residual then varies smoothly as a contact slides past samples, as its
    curvature-aware Jacobian says it does."""
    maps = np.empty((len(points), 3, 4))
    maps[:, :, :3] = shape_operators
    maps[:, :, 3] = normals - np.einsum("nij,nj->ni", shape_operators, points)
    return maps


def shape_operators(points: np.ndarray, normals: np.ndarray, tree: cKDTree, *,
                    spacing: float, k: int = _CURVATURE_NEIGHBOURS) -> np.ndarray:
    """(N, 3, 3) shape operators S (dm = S dp for tangent dp) of a sampled
    surface, vectorised over all samples.

    At each sample, in a basis (u, v) of its tangent plane, the symmetric
    2 x 2 S minimising sum_j |S dp_j - dm_j|^2 over its ``k`` nearest
    neighbours j (dp, dm their position and normal differences, projected on
    the plane), lifted back to 3 x 3 (so S m = 0). Neighbours across a crease
    (normals more than 30 degrees apart) are left out; a small ridge, relative
    to ``spacing``^2, makes samples with too few neighbours read as flat; the
    principal curvatures are capped at 1 / (3 ``spacing``).
    """
    _, neighbours = tree.query(points, k=k + 1)
    neighbours = neighbours[:, 1:]
    neighbour_normals = normals[neighbours]  # (N, k, 3)
    same_side = (neighbour_normals @ normals[:, :, None])[:, :, 0] >= _CREASE_COSINE
    # A tangent basis: u perpendicular to m and to the axis m is least along.
    axis = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    u = np.cross(normals, axis)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    basis = np.stack([u, np.cross(normals, u)], axis=2)  # (N, 3, 2)
    # Position and normal differences in the tangent basis (the normal's
    # own component drops out), zero for neighbours across a crease.
    keep = same_side[:, :, None]
    x = ((points[neighbours] - points[:, None, :]) @ basis) * keep
    y = ((neighbour_normals - normals[:, None, :]) @ basis) * keep
    # Unknowns (s11, s12, s22): y1 = s11 x1 + s12 x2, y2 = s12 x1 + s22 x2.
    x1, x2 = x[..., 0], x[..., 1]
    a11 = np.einsum("nk,nk->n", x1, x1)
    a22 = np.einsum("nk,nk->n", x2, x2)
    a12 = np.einsum("nk,nk->n", x1, x2)
    normal_matrix = np.zeros((len(points), 3, 3))
    normal_matrix[:, 0, 0], normal_matrix[:, 0, 1] = a11, a12
    normal_matrix[:, 1, 0], normal_matrix[:, 1, 1] = a12, a11 + a22
    normal_matrix[:, 1, 2] = normal_matrix[:, 2, 1] = a12
    normal_matrix[:, 2, 2] = a22
    normal_matrix[:, [0, 1, 2], [0, 1, 2]] += 1e-3 * k * spacing**2
    rhs = np.stack([np.einsum("nk,nk->n", x1, y[..., 0]),
                    np.einsum("nk,nk->n", x2, y[..., 0]) + np.einsum("nk,nk->n", x1, y[..., 1]),
                    np.einsum("nk,nk->n", x2, y[..., 1])], axis=1)
    s11, s12, s22 = np.linalg.solve(normal_matrix, rhs[:, :, None])[:, :, 0].T
    curvatures, axes = np.linalg.eigh(
        np.stack([np.stack([s11, s12], 1), np.stack([s12, s22], 1)], axis=1))
    cap = 1.0 / (_CURVATURE_CAP_SPACINGS * spacing)
    principal = basis @ axes  # (N, 3, 2): the principal directions in O
    return np.einsum("nad,nd,nbd->nab", principal, np.clip(curvatures, -cap, cap),
                     principal)


def local_variances(points: np.ndarray, normals: np.ndarray, tree: cKDTree,
                    k: int = _NORMAL_NEIGHBOURS):
    """The ``plane_variances_O`` and ``normal_variances_O`` of a
    :class:`ModelIndex`, vectorised over all samples."""
    _, neighbours = tree.query(points, k=k + 1)
    neighbours = neighbours[:, 1:]
    m = normals[neighbours]  # (N, k, 3)
    r = np.einsum("nkj,nkj->nk", m, points[:, None, :] - points[neighbours])
    d = m - normals[:, None, :]
    return np.mean(r * r, axis=1), 0.5 * np.mean(np.einsum("nkj,nkj->nk", d, d), axis=1)


def plane_distances(p, s, m, spacing: float) -> np.ndarray:
    """Point-to-tangent-plane distances of ``p`` to samples ``s`` with normals
    ``m``, adding the tangential offset beyond three ``spacing`` (random
    samples leave gaps of a few spacings)."""
    d = p - s
    normal = (d * m).sum(1)
    tangential = np.sqrt(np.maximum((d * d).sum(1) - normal**2, 0.0))
    return np.hypot(normal, np.maximum(tangential - 3.0 * spacing, 0.0))


def _fingerprint(array: np.ndarray | None):
    if array is None or array.ndim not in (1, 2) or len(array) == 0:
        return None  # not cached: validation will say what is wrong
    step = max(1, len(array) // _CHECKSUM_ROWS)
    sample = np.ascontiguousarray(array[::step])
    return (id(array), array.shape, array.dtype.str,
            array.__array_interface__["data"][0],
            zlib.crc32(sample.tobytes()), zlib.crc32(array[-1].tobytes()))


def estimate_normals(points_O: np.ndarray, neighbours: int = _NORMAL_NEIGHBOURS,
                     like: np.ndarray | None = None) -> np.ndarray:
    """Unit normals by Open3D's PCA of each point's ``neighbours`` nearest
    points, oriented like ``like`` (normals already oriented, e.g. the
    model's own) or, without it, away from the centroid (right for the
    convex-ish objects a hand grasps).

    Raises:
        ValueError: ``neighbours`` not an int >= 3 (a plane needs three), or
            ``like`` not one unit normal per point.
    """
    import open3d as o3d

    if isinstance(neighbours, bool) or not isinstance(neighbours, int) or neighbours < 3:
        raise ValueError(f"neighbours must be an int >= 3, got {neighbours!r}")
    points_O = check_model(points_O)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_O))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbours))
    normals = np.asarray(cloud.normals).copy()
    reference = (points_O - points_O.mean(axis=0) if like is None
                 else check_normals(like, "like", len(points_O)))
    normals[np.einsum("ij,ij->i", normals, reference) < 0] *= -1
    return normals


def model_index(model_points_O, normals_O=None, sigmas_O=None) -> ModelIndex:
    """The (cached) :class:`ModelIndex` of a model.

    Args:
        model_points_O: (N, 3) model points in O.
        normals_O: Optional (N, 3) unit outward normals; estimated when None.
        sigmas_O: Optional (N,) standard deviation (m) of each sample's own
            error along its normal (``ObjectModel.sigmas_O``), added to its
            ``plane_variances_O``; None: the samples are of the surface.

    Raises:
        ValueError: for an empty, non-finite or degenerate model, bad
            normals, or sigmas that are not N finite values >= 0.
    """
    cacheable = isinstance(model_points_O, np.ndarray) and all(
        a is None or isinstance(a, np.ndarray) for a in (normals_O, sigmas_O))
    key = ((_fingerprint(model_points_O), _fingerprint(normals_O),
            _fingerprint(sigmas_O))
           if cacheable else (None,))
    if key[0] is not None and key in _cache:
        _cache.move_to_end(key)
        return _cache[key][0]
    points = check_model(model_points_O)
    if normals_O is None:
        normals = estimate_normals(points)
    else:
        normals = check_normals(normals_O, "normals_O", len(points))
    tree = cKDTree(points)
    gaps, _ = tree.query(points[:: max(1, len(points) // 2000)], k=2)
    spacing = float(np.median(gaps[:, 1]))
    plane_variances, normal_variances = local_variances(points, normals, tree)
    if sigmas_O is not None:
        sigmas = np.asarray(sigmas_O, dtype=float)
        if sigmas.shape != (len(points),) or not np.all(np.isfinite(sigmas) & (sigmas >= 0)):
            raise ValueError(f"sigmas_O must be {len(points)} finite standard "
                             f"deviations >= 0 (one per model point), got shape "
                             f"{sigmas.shape}")
        plane_variances = plane_variances + sigmas**2
    index = ModelIndex(
        points_O=points, normals_O=normals,
        shape_operators_O=shape_operators(points, normals, tree, spacing=spacing),
        plane_variances_O=plane_variances, normal_variances_O=normal_variances,
        tree=tree,
        radius=float(np.sqrt(np.mean(np.sum((points - points.mean(0))**2, 1)))),
        spacing=spacing, centre=points.mean(axis=0))
    if key[0] is not None:
        # Keep the caller's arrays alive with the entry so their ids stay theirs.
        _cache[key] = (index, model_points_O, normals_O, sigmas_O)
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return index
