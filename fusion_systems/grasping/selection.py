"""Grasps chosen for what touch can tell (no Systems).

A candidate grasp is scored by the contacts it is predicted to make on the
robot's own object model (the hull of the model the camera acquired, never
the exact mesh): each fingertip sphere is swept along its closing path (the
hand's kinematic model, in the palm frame P) until it first meets the hull,
where it touches the hull's face with that face's normal. Those contacts'
point-to-plane rows, with the table as a support (the rectifier stands the
object upright on it: height and tilt are known), make the rectifier's
Gauss-Newton information matrix (``pose_fitting.observability``); its
near-null eigenvectors are the motions the grasp leaves free. A grasp that
leaves fewer directions free is better; among equals, the nominal one
(``GraspSequencer.choose``).

Twists are [w, v] in the model frame O (upright: +z up), rotations scaled by
the model's RMS radius L, as in ``pose_fitting.observability``.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import ConvexHull

from fusion_systems.grasping.poses import (MIN_GRASP_HEIGHT, ObjectShape,
                                           SideGrasp, plan_side_grasp)
from fusion_systems.pose_fitting.observability import (contact_rows, eigh,
                                                       free_from_eigen,
                                                       scaled_hessian)

# An eigenvalue below this fraction of the largest is a free direction: the
# rectifier's own default (RectifierOptions.unobservable_threshold).
FREE_THRESHOLD = 1e-4
# The support's information per constrained direction (height, two tilts),
# in the scaled units where one contact's row has unit norm: as much as one
# contact each.
SUPPORT_WEIGHT = 1.0
# A free twist is named after one axis of O when it lies within this angle
# of it (deg).
AXIS_NAME_DEG = 20.0
# A probe is worth its time where it frees a direction the grasp leaves
# free, or raises the information along the grasp's weakest constrained
# direction this many times (a faceted hull's pinch of a cylinder sees its
# slide along the approach at under 1 % of one contact's information).
PROBE_GAIN = 10.0
# Candidate grasps: the pinch line moved along the approach (m; + deeper
# into the object, wrapping the fingers behind its centre) and the pinch
# height as fractions of the object's height. A pinch line nearer the palm
# than the centre squeezes the object out of the hand: in the 5-object
# sweep one such grasp (-12 mm) lost the potted-meat can on the lift.
PINCH_OFFSETS = (0.0, 0.012)
HEIGHT_FRACTIONS = (0.5, 0.35, 0.65)


@functools.lru_cache(maxsize=32)
def _planes(hull_key: bytes, shape_rows: int) -> np.ndarray:
    hull_O = np.frombuffer(hull_key).reshape(shape_rows, 3)
    return ConvexHull(hull_O).equations  # n . p + d <= 0 inside, |n| = 1


def hull_planes(shape: ObjectShape) -> np.ndarray:
    """(F, 4) [n, d] of the hull's faces in O: n . p + d <= 0 inside."""
    hull = np.ascontiguousarray(shape.hull_O, float)
    return _planes(hull.tobytes(), len(hull))


def shape_radius(shape: ObjectShape) -> float:
    """The RMS distance of the hull's vertices from their centroid (m), the
    scale L of rotations (the rectifier uses its model's points alike)."""
    hull = shape.hull_O
    return float(np.sqrt(np.mean(np.sum((hull - hull.mean(0)) ** 2, 1))))


@dataclasses.dataclass(frozen=True)
class PredictedContacts:
    """Where each fingertip first meets the hull as the hand closes.

    Attributes:
        found: (n,) whether each finger meets the hull before its sweep ends.
        p_O: (n, 3) the contact points on the hull, in O (NaN where not found).
        m_O: (n, 3) the hull's outward normals there (NaN where not found).
        closure: (n,) the closure (fraction of the open-to-closed sweep) at
            first touch (NaN where not found).
    """

    found: np.ndarray
    p_O: np.ndarray
    m_O: np.ndarray
    closure: np.ndarray


def predict_contacts(shape: ObjectShape, X_PO: RigidTransform,
                     closures: np.ndarray, p_PT: np.ndarray,
                     tip_radius: float) -> PredictedContacts:
    """Sweeps each fingertip sphere (centres ``p_PT``, (N, n, 3) in P at the
    N ``closures``) until it meets the hull of ``shape`` posed at ``X_PO``.

    The distance of a tip centre to the hull is taken as the largest signed
    distance to the hull's face planes (exact on a face, short of the true
    distance near an edge, so edges touch a little early)."""
    planes = hull_planes(shape)
    N, n, _ = p_PT.shape
    c_O = X_PO.inverse().multiply(p_PT.reshape(-1, 3).T).T       # (N n, 3)
    signed = c_O @ planes[:, :3].T + planes[:, 3]                  # (N n, F)
    face = np.argmax(signed, axis=1)
    distance = signed[np.arange(len(face)), face].reshape(N, n)
    touching = distance < tip_radius
    found = touching.any(axis=0)
    first = np.argmax(touching, axis=0)
    p_O = np.full((n, 3), np.nan)
    m_O = np.full((n, 3), np.nan)
    closure = np.full(n, np.nan)
    for k in np.flatnonzero(found):
        i = first[k] * n + k
        m = planes[face[i], :3]
        p_O[k] = c_O[i] - distance[first[k], k] * m
        m_O[k] = m
        closure[k] = closures[first[k]]
    return PredictedContacts(found=found, p_O=p_O, m_O=m_O, closure=closure)


def grasp_information(p_O: np.ndarray, m_O: np.ndarray, radius: float, *,
                      support: bool = True) -> np.ndarray:
    """The scaled (L w, v) information matrix of contacts at ``p_O`` with
    surface normals ``m_O`` (point-to-plane rows), plus the table's support
    of the upright object (its height and its tilts about x and y of O)."""
    H = scaled_hessian(contact_rows(np.asarray(p_O, float),
                                    np.asarray(m_O, float)), radius)
    if support:
        H = H + SUPPORT_WEIGHT * np.diag([1.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    return H


_AXES = ("x", "y", "z")


def _axis_words(direction: np.ndarray) -> str:
    unit = direction / np.linalg.norm(direction)
    k = int(np.argmax(np.abs(unit)))
    if abs(unit[k]) >= np.cos(np.radians(AXIS_NAME_DEG)):
        return f"the object's {_AXES[k]}"
    return "[" + ", ".join(f"{c:.2f}" for c in unit) + "] in the object's frame"


def name_twist(twist: np.ndarray, radius: float) -> str:
    """Words for a free twist [w, v] in O, e.g. "rotation about the
    object's z" or "translation along the object's x"."""
    w, v = np.asarray(twist[:3], float) * radius, np.asarray(twist[3:], float)
    nw, nv = np.linalg.norm(w), np.linalg.norm(v)
    if nw >= 3 * nv:
        return f"rotation about {_axis_words(w)}"
    if nv >= 3 * nw:
        return f"translation along {_axis_words(v)}"
    return f"rotation about {_axis_words(w)} with translation along {_axis_words(v)}"


@dataclasses.dataclass(frozen=True)
class GraspScore:
    """What a candidate grasp's predicted contacts tell.

    Attributes:
        contacts: the predicted contacts.
        free_twists: (k, 6) twists [w, v] in O the grasp and the table leave
            free.
        free_directions: their names (:func:`name_twist`).
        weakest: the smallest eigenvalue of the scaled information matrix
            among the constrained directions (larger is better).
        feasible: the thumb and at least one finger are predicted to touch
            (what the controller needs to squeeze).
    """

    contacts: PredictedContacts
    free_twists: np.ndarray
    free_directions: tuple[str, ...]
    weakest: float
    feasible: bool


def score_grasp(shape: ObjectShape, X_PO: RigidTransform, closures, p_PT,
                tip_radius: float, *, thumb: int = 0) -> GraspScore:
    """Scores the grasp whose closing fingertips sweep ``p_PT`` (P) over an
    object estimated at ``X_PO``."""
    contacts = predict_contacts(shape, X_PO, np.asarray(closures, float),
                                np.asarray(p_PT, float), tip_radius)
    found = contacts.found
    free, names, weakest = _free_and_weakest(contacts.p_O[found],
                                             contacts.m_O[found], shape)
    return GraspScore(
        contacts=contacts, free_twists=free, free_directions=names,
        weakest=weakest, feasible=bool(found[thumb] and found.sum() >= 2))


def _free_and_weakest(p_O, m_O, shape: ObjectShape):
    """The twists contacts at ``p_O`` with normals ``m_O`` (and the table)
    leave free, their names, and the smallest constrained eigenvalue of
    their scaled information matrix."""
    radius = shape_radius(shape)
    eigenvalues, vectors = eigh(grasp_information(p_O, m_O, radius))
    free = free_from_eigen(eigenvalues, vectors, radius, FREE_THRESHOLD)
    constrained = eigenvalues[eigenvalues > FREE_THRESHOLD * eigenvalues[-1]]
    return (free, tuple(name_twist(t, radius) for t in free),
            float(constrained.min()) if len(constrained) else 0.0)


def predict_probe(shape: ObjectShape, X_PO: RigidTransform,
                  p_PT_probe: np.ndarray, tip_radius: float,
                  travel: float, steps: int = 141) -> PredictedContacts:
    """Where a probing fingertip first meets the hull (active touch).

    The palm starts ``travel`` (m) back along -x_P from the grasp pose P
    (the object at ``X_PO`` in it) and advances along +x_P to it, one
    finger curled so that its tip centre is at ``p_PT_probe`` in P. The
    result's ``closure`` is the advance (m) at first touch."""
    advance = np.linspace(0.0, travel, steps)
    p_PT = (np.asarray(p_PT_probe, float)[None, None, :]
            + (advance - travel)[:, None, None] * np.array([1.0, 0.0, 0.0]))
    return predict_contacts(shape, X_PO, advance, p_PT, tip_radius)


def probe_information(score: GraspScore, probe: PredictedContacts,
                      shape: ObjectShape) -> tuple[tuple[str, ...], float]:
    """What a grasp's predicted contacts together with a probe's (both with
    the table's support) leave free, and their weakest constrained
    information (as in :class:`GraspScore`)."""
    contacts = score.contacts
    _, names, weakest = _free_and_weakest(
        np.vstack([contacts.p_O[contacts.found], probe.p_O[probe.found]]),
        np.vstack([contacts.m_O[contacts.found], probe.m_O[probe.found]]),
        shape)
    return names, weakest


def candidate_grasps(X_WO: RigidTransform, shape: ObjectShape, *, p_WBase,
                     pregrasp_distance: float) -> list[tuple[dict, SideGrasp]]:
    """Side grasps of the object at ``X_WO``: the nominal one first, then the
    pinch line moved along the approach (PINCH_OFFSETS) and up or down
    (HEIGHT_FRACTIONS); each with its parameters. Heights the hand cannot
    pinch at are left out."""
    candidates, seen = [], set()
    for fraction in HEIGHT_FRACTIONS:
        height = max(fraction * shape.height, MIN_GRASP_HEIGHT)
        if height > shape.height - 0.01:
            continue
        for offset in PINCH_OFFSETS:
            key = (round(height, 4), offset)
            if key in seen:
                continue
            seen.add(key)
            grasp = plan_side_grasp(X_WO, shape, p_WBase=p_WBase,
                                    pregrasp_distance=pregrasp_distance,
                                    grasp_height=height, pinch_offset=offset)
            candidates.append(({"grasp_height_m": round(height, 4),
                                "pinch_offset_m": offset}, grasp))
    return candidates


def hull_distance(shape: ObjectShape, p_O: np.ndarray) -> np.ndarray:
    """The signed distance (m) of points in O to the hull, as the largest
    signed distance to its face planes (see :func:`predict_contacts`)."""
    planes = hull_planes(shape)
    return np.max(np.asarray(p_O, float) @ planes[:, :3].T + planes[:, 3], axis=1)


# The shifts searched for the object along the pinch axis after a failed
# close (m), and their step.
FELT_SEARCH = 0.05
FELT_STEP = 0.0005


def felt_shift(shape: ObjectShape, X_PO: RigidTransform, closures, p_PT,
               tip_radius: float, felt_closure: np.ndarray,
               direction_P: np.ndarray, *, swept_to: float = 1.0
               ) -> float | None:
    """How far (m) to move the object estimate ``X_PO`` along ``direction_P``
    (a unit vector in P) so that it agrees with a failed close: each finger
    that touched (``felt_closure`` finite, the closure at first touch) has
    the hull's surface at its tip there, and each that did not swept its
    path up to ``swept_to`` without meeting the hull.

    Returns the shift of least squared surface distance over a search of
    +-FELT_SEARCH, None when nothing touched or no shift clears the fingers
    that touched nothing."""
    felt_closure = np.asarray(felt_closure, float)
    touched = np.isfinite(felt_closure)
    if not touched.any():
        return None
    closures = np.asarray(closures, float)
    p_PT = np.asarray(p_PT, float)
    X_OP = X_PO.inverse()
    # The felt tips' centres, interpolated along each one's sweep.
    felt_P = np.array([[np.interp(felt_closure[k], closures, p_PT[:, k, j])
                        for j in range(3)] for k in np.flatnonzero(touched)])
    free_P = p_PT[closures <= swept_to][:, ~touched].reshape(-1, 3)
    direction_O = X_OP.rotation().multiply(np.asarray(direction_P, float))
    best, best_cost = None, np.inf
    for s in np.arange(-FELT_SEARCH, FELT_SEARCH + 1e-12, FELT_STEP):
        # The object moved by s along direction: the tips move by -s in O.
        shift_O = -s * direction_O
        felt_O = X_OP.multiply(felt_P.T).T + shift_O
        cost = float(np.sum((hull_distance(shape, felt_O) - tip_radius) ** 2))
        if len(free_P):
            free_O = X_OP.multiply(free_P.T).T + shift_O
            if hull_distance(shape, free_O).min() < tip_radius:
                continue
        if cost < best_cost - 1e-15:
            best, best_cost = float(s), cost
    return best
