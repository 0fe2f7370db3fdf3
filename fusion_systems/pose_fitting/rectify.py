"""The rectifier's entry point: :func:`rectify_pose`."""

from __future__ import annotations

import time

from pydrake.math import RigidTransform

from fusion_systems.pose_fitting.fast import fit_fast
from fusion_systems.pose_fitting.model_index import model_index
from fusion_systems.pose_fitting.paper_lm import fit_paper
from fusion_systems.pose_fitting.result import PoseFit, RectifierOptions
from fusion_systems.pose_fitting.validation import (
    check_contacts, check_normals, check_obstacles, check_pose, check_prior_covariance)

METHODS = ("fast", "paper")
# One instance, never handed out, serves every call without options
# (building one validates all its fields: tens of microseconds).
_DEFAULT_OPTIONS = RectifierOptions()


def rectify_pose(model_points_O, p_PC, X_PO_init: RigidTransform, *,
                 method: str = "fast", n_PC=None, normals_O=None,
                 options: RectifierOptions | None = None,
                 obstacles_P=None, prior_covariance=None,
                 X_PO_prior: RigidTransform | None = None,
                 model_sigmas_O=None) -> PoseFit:
    """Rectifies the pose of a grasped object so its surface meets the contacts.

    Args:
        model_points_O: (N, 3) model points in the object frame O (m).
        p_PC: (M, 3) contact locations in the palm frame P (m), M >= 2.
        X_PO_init: The initial (vision) estimate of the object's pose in P.
        method: "paper" (Section IV of Bimbo et al., faithfully) or "fast"
            (ours: robust point-to-plane LM on SE(3); see ``fast.py``).
        n_PC: Optional (M, 3) unit contact normals in P, out of the fingertip
            into the object ("fast" only; ignored by "paper").
        normals_O: Optional (N, 3) unit outward model normals; estimated (and
            cached with the model's KD-tree) when absent.
        options: :class:`RectifierOptions`; defaults when None.
        obstacles_P: Optional (K, 3) centres in P of spheres of radius
            ``options.obstacle_radius`` that the object must not penetrate
            (fingertips not in contact; "fast" only).
        prior_covariance: Optional (6, 6) covariance Sigma of the initial
            estimate's error xi = [w; v] (rad, m), X_PO_true = X_PO_init
            RigidTransform(RotationMatrix(w as a rotation vector), v), a
            perturbation in O. "fast" then minimises the robust contact cost
            (in units of ``options.contact_sigma``) plus the Mahalanobis
            distance xi^T Sigma^-1 xi: a MAP estimate that keeps what vision
            knows along the directions the contacts leave weak, with starts
            drawn from the prior when the fit is poor. "paper" ignores it.
        X_PO_prior: Optional mean of that prior (default ``X_PO_init``),
            for a fit that starts elsewhere: a tracking fit starts from the
            last one and keeps the grasp's first fit as the prior's mean, so
            the directions touch cannot see do not random-walk.
        model_sigmas_O: Optional (N,) standard deviation (m) of each model
            point's own error along its normal (an acquired model's
            ``ObjectModel.sigmas_O``): with a prior ("fast"), a contact
            whose nearest sample the camera never saw pulls less.

    Returns:
        A :class:`PoseFit`; its ``covariance`` includes the prior ("fast").

    Raises:
        ValueError: naming the argument, for fewer than 2 contacts, NaN or
            inf, an empty or degenerate model, mismatched shapes, normals that
            are not unit length, an unknown method, or a prior_covariance
            that is not a symmetric positive definite 6 x 6.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if options is None:
        options = _DEFAULT_OPTIONS
    elif not isinstance(options, RectifierOptions):
        raise ValueError("options must be a RectifierOptions, got "
                         f"{type(options).__name__}")
    contacts = check_contacts(p_PC)
    check_pose(X_PO_init)
    contact_normals = (None if n_PC is None
                       else check_normals(n_PC, "n_PC", len(contacts)))
    obstacles = check_obstacles(obstacles_P)
    prior = check_prior_covariance(prior_covariance)
    if X_PO_prior is not None:
        check_pose(X_PO_prior, "X_PO_prior")
    start = time.perf_counter()
    index = model_index(model_points_O, normals_O, model_sigmas_O)
    time_lookup = time.perf_counter() - start
    if method == "paper":
        return fit_paper(index, contacts, X_PO_init, options=options)
    return fit_fast(index, contacts, X_PO_init, n_PC=contact_normals,
                    obstacles_P=obstacles, options=options,
                    time_lookup_s=time_lookup, prior_covariance=prior,
                    X_PO_prior=X_PO_prior)
