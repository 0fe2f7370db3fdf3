"""Per-model work done once: the KD-trees, normals and scale of a model cloud.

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
_cache: collections.OrderedDict = collections.OrderedDict()


@dataclasses.dataclass(frozen=True, eq=False)
class ModelIndex:
    """A model cloud ready for nearest-point queries.

    Attributes:
        points_O: (N, 3) model points in O.
        normals_O: (N, 3) unit normals, outward (given, or estimated by
            Open3D and oriented away from the centroid).
        tree: cKDTree over ``points_O`` (the fast method's own queries use
            Open3D's search over the same points; see :meth:`nearest_rows`).
        radius: RMS distance of the points from their centroid (m): the
            length that makes rotations and translations comparable.
        spacing: Median distance between neighbouring samples (m).
        centre: The points' centroid in O.
    """

    points_O: np.ndarray
    normals_O: np.ndarray
    tree: cKDTree
    radius: float
    spacing: float
    centre: np.ndarray

    def __post_init__(self):
        # Points, normals and plane maps side by side: one gather per query.
        object.__setattr__(self, "_table", np.hstack(
            [self.points_O, self.normals_O,
             plane_maps(self.points_O, self.normals_O, self.radius).reshape(-1, 28)]))
        object.__setattr__(self, "_search", _NearestSearch(self.points_O))

    def nearest(self, p_O: np.ndarray):
        """Nearest model point of each row of ``p_O``: (indices, points,
        normals), one vectorised query."""
        _, index = self.tree.query(p_O)
        rows = self._table[index]
        return index, rows[:, :3], rows[:, 3:6]

    def nearest_rows(self, p_O: np.ndarray) -> np.ndarray:
        """(M, 34) rows [point (3), normal (3), plane map (7 x 4, row-major)]
        of the nearest sample of each row of ``p_O`` (finite, M >= 1; see
        :func:`plane_maps`): :meth:`nearest` at about half the cost, for the
        fast method's loop."""
        return self._table[self._search(p_O)]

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


class _NearestSearch:
    """Exact nearest neighbours by Open3D's KD-tree (nanoflann).

    It returns the same neighbours as ``cKDTree.query``, but for the handful
    of contacts of a grasp a query costs about half as much: cKDTree's cost
    there is its Python-level argument handling (~25 us a call on this
    machine), not the search (~1 us a point). Inputs are not checked (the
    fast method's are finite by construction).
    """

    def __init__(self, points: np.ndarray):
        import open3d as o3d  # imported here: it takes a second or so

        self._points = points
        self._from_numpy = o3d.core.Tensor.from_numpy
        self._search = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(points))
        if not self._search.knn_index():
            raise RuntimeError("Open3D could not build the nearest-neighbour index")

    def __reduce__(self):
        # Open3D's index does not pickle (a ModelIndex sent to a worker
        # process): rebuild it there from the points.
        return (_NearestSearch, (self._points,))

    def __call__(self, p: np.ndarray) -> np.ndarray:
        query = self._from_numpy(np.ascontiguousarray(p, dtype=np.float64))
        return self._search.knn_search(query, 1)[0].numpy()[:, 0]


def plane_distances(p, s, m, spacing: float) -> np.ndarray:
    """Point-to-tangent-plane distances of ``p`` to samples ``s`` with normals
    ``m``, adding the tangential offset beyond three ``spacing`` (random
    samples leave gaps of a few spacings)."""
    d = p - s
    normal = (d * m).sum(1)
    tangential = np.sqrt(np.maximum((d * d).sum(1) - normal**2, 0.0))
    return np.hypot(normal, np.maximum(tangential - 3.0 * spacing, 0.0))


def _fingerprint(array: np.ndarray | None):
    if array is None or array.ndim != 2 or len(array) == 0:
        return None  # not cached: validation will say what is wrong
    step = max(1, len(array) // _CHECKSUM_ROWS)
    sample = np.ascontiguousarray(array[::step])
    return (id(array), array.shape, array.dtype.str,
            array.__array_interface__["data"][0],
            zlib.crc32(sample.tobytes()), zlib.crc32(array[-1].tobytes()))


def estimate_normals(points_O: np.ndarray) -> np.ndarray:
    """Unit normals by Open3D's PCA of the nearest neighbours, oriented away
    from the centroid (right for the convex-ish objects a hand grasps)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_O))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(_NORMAL_NEIGHBOURS))
    normals = np.asarray(cloud.normals).copy()
    outward = np.einsum("ij,ij->i", normals, points_O - points_O.mean(axis=0))
    normals[outward < 0] *= -1
    return normals


def model_index(model_points_O, normals_O=None) -> ModelIndex:
    """The (cached) :class:`ModelIndex` of a model.

    Args:
        model_points_O: (N, 3) model points in O.
        normals_O: Optional (N, 3) unit outward normals; estimated when None.

    Raises:
        ValueError: for an empty, non-finite or degenerate model, or bad
            normals.
    """
    cacheable = isinstance(model_points_O, np.ndarray) and (
        normals_O is None or isinstance(normals_O, np.ndarray))
    key = (_fingerprint(model_points_O), _fingerprint(normals_O)) if cacheable else (None,)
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
    index = ModelIndex(
        points_O=points, normals_O=normals, tree=tree,
        radius=float(np.sqrt(np.mean(np.sum((points - points.mean(0))**2, 1)))),
        spacing=float(np.median(gaps[:, 1])), centre=points.mean(axis=0))
    if key[0] is not None:
        # Keep the caller's arrays alive with the entry so their ids stay theirs.
        _cache[key] = (index, model_points_O, normals_O)
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return index
