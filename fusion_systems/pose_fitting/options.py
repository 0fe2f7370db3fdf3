"""The rectifier's options: a plain mutable dataclass that
``pydrake.common.yaml.yaml_load_typed`` loads directly (no postponed
annotations in this module, on purpose). Metres and radians throughout."""

import dataclasses
import math
import numbers

ROBUST_LOSSES = ["cauchy", "huber", "none"]

_POSITIVE = ["tolerance", "initial_region_radius", "finite_difference_step",
             "initial_lambda", "robust_scale", "unobservable_threshold",
             "step_tolerance", "posterior_step_tolerance", "residual_tolerance", "contact_sigma"]
_NON_NEGATIVE = ["model_sigma", "model_normal_sigma", "normal_weight", "obstacle_radius", "obstacle_weight",
                 "prior_weight", "hypothesis_chi2_quantile"]
_POSITIVE_INTEGERS = ["max_iterations", "min_region_points", "hypotheses"]


@dataclasses.dataclass(kw_only=True)
class RectifierOptions:
    # The paper's stopping distance: "paper" stops once every contact is this
    # close to its region; both methods report converged only when the
    # largest final distance is below it.
    tolerance: float = 2.5e-3
    # Iteration cap of either method (per start for "fast").
    max_iterations: int = 100
    # "paper": each region S^(m) of eq. 2 holds at least this many model
    # points (the paper: about 150).
    min_region_points: int = 150
    # "paper": the first epsilon of eq. 2 (the paper's Fig. 2 uses 15 mm).
    initial_region_radius: float = 15e-3
    # "paper": factor by which epsilon grows until every region is large enough.
    region_growth: float = 1.25
    # "paper": h of eq. 6 (the finite-difference step is h |x|).
    finite_difference_step: float = 1e-3
    # Levenberg-Marquardt damping at the start ("paper": lambda of eq. 8;
    # "fast": the same Marquardt factor, in the Gauss-Newton eigenbasis).
    initial_lambda: float = 1e-3
    # "fast": "cauchy", "huber" or "none" on the point-to-plane residuals.
    robust_loss: str = "cauchy"
    # "fast": the smallest scale (m) of the robust loss, which starts at the
    # largest residual and shrinks to max(robust_scale, 1.5 median |r|).
    robust_scale: float = 1e-3
    # "fast": metres per unit of the contact-normal residual |m x n| (0.01:
    # a 0.1 rad misalignment weighs like 1 mm of distance).
    normal_weight: float = 0.01
    # "fast": radius (m) of the obstacle spheres (fingertips not in contact).
    obstacle_radius: float = 0.0
    # "fast": weight of the one-sided penetration residual.
    obstacle_weight: float = 1.0
    # "fast", without prior_covariance only: weight of an isotropic prior on
    # the contacts' motion [L w, v] (m) from the start, about (contact noise
    # / initial uncertainty)^2. Off by default; prior_covariance supersedes it.
    prior_weight: float = 0.0
    # The contact noise the fit assumes (m, standard deviation along the
    # surface normal, taken as the sensor's RMS location error): the paper's
    # intrinsic contact sensing, 266 um RMS (Bimbo et al. Section III-B,
    # after Liu et al. 2012). It weighs the contacts against prior_covariance
    # and scales PoseFit.covariance.
    contact_sigma: float = 266e-6
    # "fast" with prior_covariance: the model's own error (m, standard
    # deviation along the normal) beyond what its samples show (each
    # contact's variance adds its sample's ModelIndex.plane_variances_O): the
    # acquisition error of a model scanned or seen by a camera, e.g. a few mm
    # for a Kinect-built model at 1 m (Khoshelham & Elberink 2012). Zero: the
    # samples are of the true surface (a CAD model, or the simulator's mesh).
    model_sigma: float = 0.0
    # "fast": the model's own normal error (rad, RMS angle to the true
    # surface's normal), added to the contact-normal term's variance beside
    # the sensor's (contact_sigma / normal_weight: 1.5 deg, where the
    # realistic sensing chain's normals are 2.4 deg RMS,
    # `benchmarks/contact_localisation.py`). A model acquired by a camera
    # has normals some 10-60 deg off (`benchmarks/acquisition_error.py`,
    # AcquisitionConfig.normal_sigma_deg); zero: the normals are the true
    # surface's (a CAD model, or the simulator's mesh).
    model_normal_sigma: float = 0.0
    # "fast" with prior_covariance: leave the turn about the model's axis of
    # revolution, when it has one (symmetry.revolution_twist: the can), to
    # the prior. Contacts on a body of revolution cannot see that turn, but
    # on a one-view model, whose normals are 10-60 deg off, the fit claims
    # it; True: the fit's contacts are made blind to it
    # (prior.without_direction), so the fit keeps vision's turn and its
    # variance.
    revolution_turn_from_prior: bool = False
    # An eigenvalue of the scaled Gauss-Newton matrix of the contacts below
    # this fraction of the largest marks an unobservable direction.
    unobservable_threshold: float = 1e-4
    # "fast": stop when a step moves the contacts less than this (m).
    step_tolerance: float = 1e-5
    # "fast" with prior_covariance: stop when the Gauss-Newton step is
    # shorter than this many posterior standard deviations (its Mahalanobis
    # length under PoseFit.covariance). Stopping that close adds
    # at most 0.25^2 = 6 % to the error's variance (3 % to its standard
    # deviation); finer steps chase the jumps of the cost as contacts pass
    # from one sample's plane to the next (about 0.2 standard deviations on
    # the can), and along what only the prior holds (a can's axial turn) the
    # step tolerance in metres would have it creep on for a dozen iterations.
    posterior_step_tolerance: float = 0.25
    # "fast": stop when every point-to-plane residual is below this (m; a
    # fifth of the sensor noise). Not used with prior_covariance.
    residual_tolerance: float = 5e-5
    # "fast" with prior_covariance: at most this many starts (the vision
    # pose, then draws from the prior) when a fit is poor, besides one from
    # the vision pose turned by each near-symmetry of the model. A budget:
    # only poor fits pay for it; from 5 cm / 20 degrees off (the benchmark's
    # large_error) 8 starts left about 8 % of the fits in a wrong minimum, 16
    # about 4 %.
    hypotheses: int = 16
    # "fast" with prior_covariance: a fit is poor when a contact ends beyond
    # robust_scale or twice its final cost (contacts in units of their
    # standard deviations, the model's error included, plus the Mahalanobis
    # term) exceeds this quantile of chi-square with as many dof as contacts.
    hypothesis_chi2_quantile: float = 0.999
    # "fast": seed of the hypotheses' draws (the same inputs and seed give
    # the same fit).
    hypothesis_seed: int = 0
    # "fast" with n_PC: a pressing contact's normal (out of the fingertip,
    # into the object) points against the model's outward normal where it
    # touches; within 90 degrees of it, the tip would be inside the object.
    # The contact-normal term |m x n| is blind to that sign, so a fit can
    # settle with the object on the far side of its contacts (a thumbless
    # close on a can, `Sweep` seed 40). True: such a contact fails as one
    # off the surface does (the retries and hypotheses follow), the start
    # with the fewest is kept (then by score, or posterior), and a fit left
    # with one is not converged and its status names them.
    contact_side_check: bool = False

    def __post_init__(self):
        for name in _POSITIVE:
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                raise ValueError(f"RectifierOptions.{name} must be positive, got {value!r}")
        for name in _NON_NEGATIVE:
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0):
                raise ValueError(f"RectifierOptions.{name} must be >= 0, got {value!r}")
        for name in _POSITIVE_INTEGERS:
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"RectifierOptions.{name} must be a positive "
                                 f"integer, got {value!r}")
        if not self.region_growth > 1:
            raise ValueError("RectifierOptions.region_growth must be > 1, got "
                             f"{self.region_growth!r}")
        if self.robust_loss not in ROBUST_LOSSES:
            raise ValueError(f"RectifierOptions.robust_loss must be one of "
                             f"{ROBUST_LOSSES}, got {self.robust_loss!r}")
        if not self.hypothesis_chi2_quantile < 1:
            raise ValueError("RectifierOptions.hypothesis_chi2_quantile must be "
                             f"in [0, 1), got {self.hypothesis_chi2_quantile!r}")
        if isinstance(self.hypothesis_seed, bool) or int(self.hypothesis_seed) != self.hypothesis_seed \
                or self.hypothesis_seed < 0:
            raise ValueError("RectifierOptions.hypothesis_seed must be a "
                             f"non-negative integer, got {self.hypothesis_seed!r}")
