"""The vision configs: plain mutable dataclasses that validate themselves.

``yaml_load_typed`` sets fields one by one after construction, so their
users validate a copy, ``dataclasses.replace(config)``, before use (which
also keeps a later change of the caller's object from reaching them).

No ``from __future__ import annotations`` here: ``yaml_load_typed`` needs the
annotations as real types.  Lengths in metres, angles in radians unless a
field's name says otherwise.
"""

import dataclasses
import math


def _positive(config, *names):
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, (int, float)) and value > 0):
            raise ValueError(f"{type(config).__name__}.{name} must be > 0, "
                             f"got {value!r}")


def _non_negative(config, *names):
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, (int, float)) and value >= 0):
            raise ValueError(f"{type(config).__name__}.{name} must be >= 0, "
                             f"got {value!r}")


@dataclasses.dataclass
class DepthNoiseConfig:
    """Kinect-v1 depth noise, Khoshelham & Oude Elberink (2012)."""

    # k in sigma(z) = k z^2, 1/m (1.6 mm at 1 m in the paper); 0 disables.
    axial_sigma_coefficient: float = 1.6e-3
    # Projector-camera baseline b (Kinect v1: 7.5 cm).
    baseline: float = 0.075
    # Disparity quantisation step, pixels (Kinect v1: 1/8); 0 disables.
    disparity_step: float = 0.125
    # A neighbour this much nearer or farther makes a pixel a silhouette edge.
    edge_jump: float = 0.02
    # Pixels around an edge that may lose their depth.
    edge_width: int = 2
    # Probability that such a pixel loses it; 0 disables.
    edge_dropout_probability: float = 0.8

    def __post_init__(self):
        _non_negative(self, "axial_sigma_coefficient", "disparity_step",
                      "edge_jump")
        _positive(self, "baseline")
        if not (isinstance(self.edge_width, int) and self.edge_width >= 0):
            raise ValueError("DepthNoiseConfig.edge_width must be an int >= 0, "
                             f"got {self.edge_width!r}")
        if not 0.0 <= self.edge_dropout_probability <= 1.0:
            raise ValueError("DepthNoiseConfig.edge_dropout_probability must "
                             f"be in [0, 1], got {self.edge_dropout_probability}")


@dataclasses.dataclass
class ColourNoiseConfig:
    """A webcam-class colour sensor's noise and softness (``colour_noise``).

    The Kinect v1's colour camera is a webcam-class system-on-chip CMOS
    sensor; for the figure, such a sensor's datasheet (onsemi MT9M114, a
    1/6-inch SOC, Rev. 11, Table 1) gives SNR_MAX = 37 dB, the
    signal-to-noise ratio at full well, where shot noise dominates:
    sigma = 255 / 10^(37/20) = 3.6 levels at full scale, falling as the
    square root of the signal (photon shot noise).
    The optics and the Bayer demosaicing blur: a Gaussian of 0.6 px (an
    MTF50 of 0.3 cycles/pixel, typical of Bayer consumer cameras, not a
    datasheet figure).
    """

    # SNR at full scale, dB (MT9M114 datasheet: 37 dB); None disables noise.
    snr_max_db: float | None = 37.0
    # Noise floor (read noise) in grey levels, added in quadrature.
    read_noise_levels: float = 0.5
    # Gaussian blur standard deviation, pixels; 0 disables.
    blur_sigma_px: float = 0.6

    def __post_init__(self):
        if self.snr_max_db is not None:
            _positive(self, "snr_max_db")
        _non_negative(self, "read_noise_levels", "blur_sigma_px")


@dataclasses.dataclass
class FpfhOptions:
    """Tuning of ``geometric_recognition.recognise_geometric``: FPFH
    features (Rusu et al. 2009) of the depth cloud matched to the model's,
    a seeded correspondence RANSAC, point-to-plane ICP."""

    # Voxel of the scene and model clouds (FPFH works on a few hundred
    # points per object).
    voxel_m: float = 0.005
    # Normal estimation radius (2 voxels) and FPFH radius (5 voxels: Rusu's
    # rule of thumb, larger than the normals').
    normal_radius_m: float = 0.01
    feature_radius_m: float = 0.025
    # Points closer than this belong to one cluster (object segmentation).
    cluster_distance_m: float = 0.01
    # Clusters with fewer points (after the voxel) are ignored.
    min_cluster_points: int = 40
    # How many of the largest clusters are tried.
    max_clusters: int = 4
    # Inlier distance of the correspondence RANSAC (1.5 voxels).
    ransac_threshold_m: float = 0.0075
    # Hypotheses per (cluster, model) pair.
    ransac_iterations: int = 2000
    # A drawn triple whose edge lengths differ by more than this fraction
    # between scene and model is no hypothesis (Open3D's usual 0.9 ratio).
    edge_tolerance: float = 0.1
    # Keep only mutual nearest neighbours in feature space.
    mutual_filter: bool = True
    # ICP correspondence distance.
    icp_threshold_m: float = 0.008
    # A pose must explain this share of its cluster's points...
    min_fitness: float = 0.5
    # ... and the depth image must agree with it (``depth_consistency``).
    min_depth_fitness: float = 0.8
    # Check the shape's pose against texture: the image's SIFT matches to
    # the model choose among the poses the shape allows (its half turns,
    # its turns of revolution), and the pose is refit to the agreeing
    # matches and the depth (the SIFT pipeline's geometric rescue, with its
    # thresholds). Off: the shape's pose, which may be a box upside down.
    texture_check: bool = False
    # A match agrees with a candidate pose within this distance (the
    # candidates' turns are 30 deg apart: 9 mm at a soup can's label).
    texture_check_radius_m: float = 0.02

    def __post_init__(self):
        _positive(self, "voxel_m", "normal_radius_m", "feature_radius_m",
                  "cluster_distance_m", "ransac_threshold_m",
                  "ransac_iterations", "icp_threshold_m", "edge_tolerance",
                  "texture_check_radius_m")
        for name in ("min_cluster_points", "max_clusters"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"FpfhOptions.{name} must be an int >= 1, "
                                 f"got {getattr(self, name)!r}")
        for name in ("min_fitness", "min_depth_fitness"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"FpfhOptions.{name} must be in [0, 1], got "
                                 f"{getattr(self, name)!r}")


RECOGNITION_METHODS = ("sift", "fpfh", "combined")


@dataclasses.dataclass
class RecognitionOptions:
    """Tuning of ``recognition.recognise`` (stages in its module doc) and
    of its geometric peer."""

    # Which recogniser: "sift" (``recognition.recognise``, texture),
    # "fpfh" (``geometric_recognition.recognise_geometric``, shape) or
    # "combined" (SIFT, falling back on FPFH when texture fails).
    method: str = "sift"
    # Lowe's ratio test threshold.
    ratio: float = 0.85
    # Model keypoints nearer than this are one 3D point for the ratio test.
    distinct_point_distance: float = 0.01
    # Fewer ratio-test matches with the best model: failure.
    min_matches: int = 6
    # Fewer RANSAC inliers: failure (or a rescue, see ``rescue``).
    min_inliers: int = 6
    # Inlier distance of the feature RANSAC.
    ransac_threshold: float = 0.008
    # Hypotheses of the feature RANSAC per model.
    ransac_iterations: int = 1000
    # Inlier distance of the table plane (region of interest).
    plane_threshold: float = 0.006
    # Pixels at least this far above the table are searched.
    above_plane: float = 0.008
    # Refine with point-to-plane ICP of the object's depth points.
    icp: bool = True
    # ICP correspondence distance.
    icp_threshold: float = 0.008
    # ICP's pose is dropped if it moves more than [metres, radians] from the
    # feature pose (it must not turn a symmetric model about its axis).
    icp_max_change: list[float] = dataclasses.field(
        default_factory=lambda: [0.01, math.radians(5.0)])
    # A pose whose depth consistency is below this fails.
    min_depth_fitness: float = 0.8
    # A region of interest smaller than this (pixels) is upsampled 2x.
    upsample_below: int = 200
    # Depth agreement tolerance of the depth check.
    depth_tolerance: float = 0.008
    # Give a failed feature pose a second chance by geometry.
    rescue: bool = True
    # The fewest RANSAC inliers (and agreeing matches) a rescue accepts.
    rescue_min_inliers: int = 3
    # Correspondence distances of the rescue's coarse-to-fine joint fit.
    rescue_fit_thresholds: list[float] = dataclasses.field(
        default_factory=lambda: [0.02, 0.008])
    # A match agrees with the rescued pose within this distance.
    rescue_inlier_threshold: float = 0.003
    # The (stricter) depth consistency a rescued pose needs.
    rescue_min_depth_fitness: float = 0.9
    # The share of nearby depth points the rescued model must explain.
    rescue_min_fitness: float = 0.6
    # Depth agreement tolerance of the rescue's checks.
    rescue_tolerance: float = 0.004
    # SIFT keypoint localisation noise, pixels (sub-pixel refinement, Lowe
    # 2004, Sec. 4; half a pixel is a conservative figure).
    keypoint_sigma_px: float = 0.5
    # Depth noise the covariance assumes: sigma(z) = k z^2 (Khoshelham &
    # Oude Elberink 2012: k = 1.6e-3 / m).
    depth_sigma_coefficient: float = 1.6e-3
    # Whether the covariance's depth points are blind to the turn about the
    # model's axis of revolution, when it has one (the can), so that only
    # the features speak to that turn. Off: on a one-view can the depth
    # points alone claim that turn to a degree or less
    # (tests/test_vision_uncertainty.py) where Default's recognitions are
    # 20 deg off (README, "Recognitions' turn left to the features").
    revolution_turn_from_features: bool = False
    # Whether the ICP refinement leaves that turn where the features' least
    # squares put it: its change along the turn is taken out, so that the
    # pose's turn, like the covariance's with revolution_turn_from_features,
    # is the features'. Off: ICP of the one-view can on the depth points an
    # occluder leaves visible turns the pose (2.8 deg behind a post in
    # tests/test_recognition.py), beside a covariance that says only the
    # features saw it (README, "The turn the depth cannot see").
    icp_keeps_feature_turn: bool = False
    # SIFT on the brightness-equalised image (``features.equalise_brightness``:
    # the region's mean to mid-grey, then CLAHE), for images lit otherwise
    # than the model's; only models acquired so can be matched. Off: the
    # raw grey image, as the paper.
    equalise_brightness: bool = False
    # The geometric recogniser's tuning.
    fpfh: FpfhOptions = dataclasses.field(default_factory=FpfhOptions)
    # Seed of the RANSACs (the table plane's and the features').
    seed: int = 0

    def __post_init__(self):
        if self.method not in RECOGNITION_METHODS:
            raise ValueError(f"RecognitionOptions.method must be one of "
                             f"{RECOGNITION_METHODS}, got {self.method!r}")
        if not isinstance(self.fpfh, FpfhOptions):
            raise ValueError("RecognitionOptions.fpfh must be an FpfhOptions, "
                             f"got {self.fpfh!r}")
        self.fpfh = dataclasses.replace(self.fpfh)
        _positive(self, "ratio", "distinct_point_distance", "ransac_threshold",
                  "ransac_iterations", "plane_threshold", "icp_threshold",
                  "depth_tolerance", "rescue_inlier_threshold",
                  "rescue_tolerance", "keypoint_sigma_px",
                  "depth_sigma_coefficient")
        _non_negative(self, "above_plane", "upsample_below")
        for name in ("min_matches", "min_inliers", "rescue_min_inliers"):
            if not (isinstance(getattr(self, name), int)
                    and getattr(self, name) >= 3):
                raise ValueError(f"RecognitionOptions.{name} must be an int "
                                 f">= 3, got {getattr(self, name)!r}")
        if len(self.icp_max_change) != 2 or min(self.icp_max_change) <= 0:
            raise ValueError("RecognitionOptions.icp_max_change must be "
                             "[metres > 0, radians > 0], got "
                             f"{self.icp_max_change!r}")
        if not self.rescue_fit_thresholds or min(self.rescue_fit_thresholds) <= 0:
            raise ValueError("RecognitionOptions.rescue_fit_thresholds must be "
                             "a non-empty list of distances > 0, got "
                             f"{self.rescue_fit_thresholds!r}")
        for name in ("min_depth_fitness", "rescue_min_depth_fitness",
                     "rescue_min_fitness"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"RecognitionOptions.{name} must be in "
                                 f"[0, 1], got {getattr(self, name)!r}")


@dataclasses.dataclass
class AcquisitionConfig:
    """Options of ``acquisition.acquire_model`` (stages in its module doc)."""

    # Edge of the carving voxels (the model's resolution): about one Kinect
    # pixel's footprint at the acquisition distance (0.6 m / 525 px = 1.1
    # mm), twice the depth noise there (1.6e-3 z^2 = 0.6 mm); measured here,
    # halving it from 2.5 mm took the can's Chamfer error from 1.33 to 0.94
    # mm and every scanned YCB object's down too.
    voxel_size_m: float = 0.00125
    # RANSAC inlier distance of the table plane.
    plane_distance_m: float = 0.004
    # RANSAC hypotheses of the table plane.
    plane_iterations: int = 300
    # Points sub-sampled (seeded) for the plane RANSAC.
    plane_sample_points: int = 20000
    # The table normal must lie within this of +z of W; None: any plane.
    max_table_tilt_deg: float | None = 30.0
    # Points higher than this above the table are object candidates.
    min_height_m: float = 0.006
    # Candidates higher than this are ignored.
    max_height_m: float = 0.5
    # DBSCAN neighbourhood radius.
    cluster_eps_m: float = 0.01
    # DBSCAN core-point neighbour count.
    cluster_min_points: int = 10
    # The chosen cluster must have this many points.
    min_object_points: int = 200
    # [u, v] pixel on or near the object in the first view; None: the
    # largest cluster.
    seed_px: list[int] | None = None
    # Refine the silhouette with grabCut.
    colour_refinement: bool = True
    # Band around the depth silhouette where grabCut may change pixels.
    refine_band_px: int = 6
    # grabCut iterations.
    grabcut_iterations: int = 3
    # ``cv2.inpaint`` neighbourhood radius.
    inpaint_radius_px: int = 3
    # A measured depth off the cluster is kept if within this of the
    # inpainted one.
    depth_agreement_m: float = 0.01
    # Median filter aperture (0, 1, 3 or 5) on the silhouette's depth.
    median_filter_px: int = 5
    # A voxel is free only this far in front of the depth; None: 1.5 voxels.
    carve_tolerance_m: float | None = None
    # SIFT keypoints are taken this far inside the silhouette.
    keypoint_erosion_px: int = 2
    # SIFT on the brightness-equalised image (``features.equalise_brightness``);
    # recognition must use the same (``RecognitionOptions.equalise_brightness``).
    equalise_brightness: bool = False
    # SIFT on the crop around the silhouette, enlarged 2x when its longer
    # side is below this many pixels, as recognition computes its features
    # (``features.detect_features``, ``RecognitionOptions.upsample_below``:
    # 200); 0: on the full image unenlarged (the can's one-view model: 38
    # keypoints, against 84 so).
    upsample_below: int = 0
    # Multi-view: correspondence distance of the view-to-view ICP.
    registration_threshold_m: float = 0.01
    # Multi-view: a view's ICP correction is kept only below these (a larger
    # one is a wrong registration, not a calibration error).
    registration_max_correction: list[float] = dataclasses.field(
        default_factory=lambda: [0.03, math.radians(5.0)])
    # Multi-view: the least share of a view's points ICP must pair.
    registration_min_fitness: float = 0.4
    # Multi-view: the most a registered view may contradict the views
    # registered before it (the larger of the share of its object points
    # that one of them shows to be free space, and the share of theirs that
    # it shows free, beyond 5 mm): a guard against the registrations that
    # would carve the object away, not a measure of a registration's
    # millimetres. Measured on the vision benchmark's four-view models (the
    # eight objects upright; the box, the tuna can and the drill in each
    # resting pose) and on the can under several camera errors: views
    # registered within 6 mm of the truth contradicted at most 40 % (lying
    # objects, whose silhouettes and inpainted depth disagree at the limbs);
    # of 17 registrations 20-105 mm off (a camera's centimetres of error in
    # each view's own frame), 14 contradicted 52-100 %. Carving with every
    # registration ICP kept (this at 1.0) left one such can 1,242 of its
    # one-view model's 18,013 points.
    registration_max_contradiction: float = 0.5
    # Seed of the plane RANSAC's sub-sampling and hypotheses.
    seed: int = 0
    # Each model sample's own error (ObjectModel.sigmas_O). Where a view saw
    # it, the sensor's depth noise at its range, sigma = k z^2 (Khoshelham &
    # Oude Elberink 2012: k = 1.6e-3 / m for the Kinect; the voxels' own
    # spread is in the fit's local variance already).
    depth_sigma_coefficient: float = 1.6e-3
    # Where no view saw it (the extrusion's and carving's guess): the RMS
    # distance of such samples to the true surface in one view at 0.6 m,
    # measured on the catalogue objects the sweeps do not simulate
    # (`benchmarks/acquisition_error.py`, point-to-plane: the master chef
    # can 1.6 mm, the tuna can 1.8 mm, the drill 5.2 mm, median 1.84; first
    # measured point-to-point, median 1.86, which set this value).
    unseen_sigma_m: float = 1.9e-3
    # The RMS angle between the model's normals and the true surface's, seen
    # and unseen samples together, measured as unseen_sigma_m was, on the
    # objects the sweeps do not simulate (`benchmarks/acquisition_error.py`:
    # the master chef can 17.2, the tuna can 21.3, the drill 36.9 deg,
    # median 21.3): the normals of noisy voxels and of the extrusion's guess.
    normal_sigma_deg: float = 21.3

    def __post_init__(self):
        if self.median_filter_px not in (0, 1, 3, 5):
            raise ValueError("AcquisitionConfig.median_filter_px must be 0, "
                             f"1, 3 or 5, got {self.median_filter_px!r}")
        _positive(self, "voxel_size_m", "plane_distance_m", "cluster_eps_m",
                  "max_height_m", "depth_agreement_m", "plane_iterations",
                  "registration_threshold_m")
        _non_negative(self, "depth_sigma_coefficient", "unseen_sigma_m",
                      "normal_sigma_deg", "upsample_below")
        if self.seed_px is not None and len(self.seed_px) != 2:
            raise ValueError("AcquisitionConfig.seed_px must be [u, v] or "
                             f"None, got {self.seed_px!r}")
        if (len(self.registration_max_correction) != 2
                or min(self.registration_max_correction) <= 0):
            raise ValueError("AcquisitionConfig.registration_max_correction "
                             "must be [metres > 0, radians > 0], got "
                             f"{self.registration_max_correction!r}")
        if not 0.0 <= self.registration_min_fitness <= 1.0:
            raise ValueError("AcquisitionConfig.registration_min_fitness must "
                             f"be in [0, 1], got {self.registration_min_fitness}")
        if not 0.0 <= self.registration_max_contradiction <= 1.0:
            raise ValueError("AcquisitionConfig.registration_max_contradiction "
                             "must be in [0, 1], got "
                             f"{self.registration_max_contradiction}")


@dataclasses.dataclass
class VisionPoseEstimatorConfig:
    """The ``VisionPoseEstimator``'s rate, recognition and uncertainty."""

    # Update period, s (10 Hz).
    period: float = 0.1
    # The recognition's tuning.
    options: RecognitionOptions = dataclasses.field(
        default_factory=RecognitionOptions)
    # Noise added to the incoming depth (for a noiseless rendered camera);
    # None for a real camera.
    depth_noise: DepthNoiseConfig | None = None
    # Colour sensor noise and blur added to the incoming colour image (for
    # a rendered camera); None for a real camera.
    colour_noise: ColourNoiseConfig | None = None
    # Seed of the noises; each update draws from (seed, time).
    seed: int = 0
    # How well the camera's calibration is known: the standard deviation of
    # its error per axis, in metres and radians.  Bimbo et al. (2016, Sec.
    # VI) report an initial vision error of 4.9 cm from calibration on the
    # real robot, "in the range of centimetres": 2 cm and 2 deg per axis.
    calibration_sigma_m: float = 0.02
    calibration_sigma_rad: float = math.radians(2.0)

    def __post_init__(self):
        _positive(self, "period")
        _non_negative(self, "calibration_sigma_m", "calibration_sigma_rad")
        if not isinstance(self.options, RecognitionOptions):
            raise ValueError("VisionPoseEstimatorConfig.options must be a "
                             f"RecognitionOptions, got {self.options!r}")
        if not (self.depth_noise is None
                or isinstance(self.depth_noise, DepthNoiseConfig)):
            raise ValueError("VisionPoseEstimatorConfig.depth_noise must be a "
                             f"DepthNoiseConfig or None, got {self.depth_noise!r}")
        if not (self.colour_noise is None
                or isinstance(self.colour_noise, ColourNoiseConfig)):
            raise ValueError("VisionPoseEstimatorConfig.colour_noise must be a "
                             f"ColourNoiseConfig or None, got {self.colour_noise!r}")
        # Copies validate what yaml_load_typed set field by field.
        self.options = dataclasses.replace(self.options)
        if self.colour_noise is not None:
            self.colour_noise = dataclasses.replace(self.colour_noise)
        if self.depth_noise is not None:
            self.depth_noise = dataclasses.replace(self.depth_noise)
