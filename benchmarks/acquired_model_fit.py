"""One fit on the model the camera acquired, with and without each
sample's own error (``rectify_pose(model_sigmas_O=...)``): the open-loop
tier of the sweep's ``rectifier.model_errors``.

Per object, the model is acquired from one view (as the station does,
``simulated_acquisition.acquire_object``, the robot believing its true
camera pose, so only the model's own error is left). Each seeded trial
places a grasp's four contacts on the TRUE surface (the thumb on one side
at half height, three fingers opposite at three heights, a random azimuth),
in the acquired model's frame O through the acquisition's true ``X_BO``,
adds 0.27 mm of Gaussian noise per axis (the paper's sensor RMS), and
starts the fit from a pose drawn from the prior it is given (2 cm and 2
degrees per axis: the station's vision covariance from its calibration
error, ``vision.calibration_sigma_*``). The true pose is the identity.
Per object and method: median translation and rotation error of the fit,
and the share of trials whose rotation error is worse than the start's
by more than 1 degree.

Methods: ``exact_samples`` and ``model_errors`` fit the contacts alone (no
contact normals), without and with each sample's own error. ``normals``
adds the contact normals the station's sensing chain gives (the true
surface normal there, off by the chain's 2.4 degrees RMS,
``benchmarks/contact_localisation.py``) with the model's normals taken as
the surface's (``normal_weight`` 0.01: the station's default);
``normals_model_normal_errors`` the same with the acquired model's normal
error (``rectifier.model_normal_errors``: ``RectifierOptions
.model_normal_sigma`` = ``AcquisitionConfig.normal_sigma_deg``);
``normals_both_model_errors`` with each sample's own error as well (both
switches on); ``normals_80_neighbours`` is ``normals`` with the model's
normals re-estimated over 80 samples (``rectifier: {normal_neighbours:
80}``), for the tangent planes and the normal term.

Usage:
    python benchmarks/acquired_model_fit.py [--objects A,B,...]
        [--trials N] [--seed S] [--json PATH]
"""

import argparse
import math

import numpy as np
from pydrake.math import RigidTransform

from fusion_systems.cli.arguments import check_json_path, object_names, report
from fusion_systems.objects import SIMULATED_OBJECT_NAMES, object_surface_points
from scipy.spatial import cKDTree

from fusion_systems.pose_fitting import (RectifierOptions, error_transform, pose_error,
                                         rectify_pose)
from fusion_systems.pose_fitting.model_index import estimate_normals
from fusion_systems.vision.camera import camera_X_WC, kinect_camera_config
from fusion_systems.vision.config import AcquisitionConfig
from fusion_systems.vision.simulated_acquisition import acquire_object

CONTACT_SIGMA_M = 2.7e-4
# [w; v] in O, whose z is the table's normal.
PRIOR = np.diag(np.square([math.radians(0.5), math.radians(0.5), math.radians(2.0),
                           0.02, 0.02, 5e-4]))
# The realistic sensing chain's contact normals: 2.4 deg RMS in all
# (`benchmarks/contact_localisation.py`, the pad model with every error
# source), drawn as two tangent components.
CONTACT_NORMAL_SIGMA_RAD = math.radians(2.4) / math.sqrt(2.0)
# (uses contact normals, the model's own position errors, its normal error,
# the neighbours its normals are re-estimated over: 0, the model's own)
METHODS = {"exact_samples": (False, False, False, 0),
           "model_errors": (False, True, False, 0),
           "normals": (True, False, False, 0),
           "normals_model_normal_errors": (True, False, True, 0),
           "normals_both_model_errors": (True, True, True, 0),
           "normals_80_neighbours": (True, False, False, 80)}


def grasp_contacts_O(truth_O: np.ndarray, rng) -> np.ndarray:
    """Four contacts of a thumb-and-three-fingers grasp on the true surface
    (in O): the surface sample nearest each contact's azimuth about the
    footprint's centre, at its height."""
    centre = truth_O[:, :2].mean(axis=0)
    low, high = truth_O[:, 2].min(), truth_O[:, 2].max()
    mid, span = 0.5 * (low + high), 0.2 * (high - low)
    a0 = rng.uniform(0.0, 2.0 * np.pi)
    contacts = []
    for azimuth, dz in ((a0 + np.pi, 0.0), (a0 - 0.4, -span), (a0, 0.0),
                        (a0 + 0.4, span)):
        band = truth_O[np.abs(truth_O[:, 2] - (mid + dz)) < 2e-3]
        angle = np.arctan2(*(band[:, :2] - centre).T[::-1])
        contacts.append(band[np.argmin(np.abs(np.angle(np.exp(1j * (angle - azimuth)))))])
    return np.array(contacts)


def object_rows(name: str, trials: int, seed: int) -> dict:
    X_WC = camera_X_WC(kinect_camera_config())
    model, _ = acquire_object(name, X_WC_believed=[X_WC], seed=seed)
    X_OB = RigidTransform(np.array(model.metadata["X_BO"])).inverse()
    truth_B, truth_normals_B = object_surface_points(name, 200_000)
    truth_O = X_OB.multiply(truth_B.T).T
    truth_normals_O = truth_normals_B @ X_OB.rotation().matrix().T
    nearest = cKDTree(truth_O)
    rng = np.random.default_rng([seed, SIMULATED_OBJECT_NAMES.index(name)])
    # The normals' noise has its own stream: the other methods' draws are
    # those they had before the normals were added.
    normal_rng = np.random.default_rng([seed, SIMULATED_OBJECT_NAMES.index(name), 1])
    options = {with_sigma: RectifierOptions(model_normal_sigma=math.radians(
        AcquisitionConfig().normal_sigma_deg) if with_sigma else 0.0)
        for with_sigma in (False, True)}
    model_normals = {k: model.normals_O if k == 0 else estimate_normals(
        model.points_O, k, like=model.normals_O)
        for k in {method[3] for method in METHODS.values()}}
    errors = {method: [] for method in METHODS}
    start_rotation = []
    for _ in range(trials):
        p_OC = grasp_contacts_O(truth_O, rng)
        # Out of the tip into the object: against the surface's normal.
        n_OC = -truth_normals_O[nearest.query(p_OC)[1]] + normal_rng.normal(
            0.0, CONTACT_NORMAL_SIGMA_RAD, p_OC.shape)
        n_OC /= np.linalg.norm(n_OC, axis=1)[:, None]
        p_OC = p_OC + rng.normal(0.0, CONTACT_SIGMA_M, p_OC.shape)
        X_init = error_transform(rng.multivariate_normal(np.zeros(6), PRIOR))
        start_rotation.append(np.linalg.norm(pose_error(RigidTransform(), X_init)[:3]))
        for method, (normals, own_errors, normal_sigma, neighbours) in METHODS.items():
            fit = rectify_pose(model.points_O, p_OC, X_init,
                               normals_O=model_normals[neighbours],
                               n_PC=n_OC if normals else None,
                               options=options[normal_sigma] if normals else None,
                               prior_covariance=PRIOR, model_sigmas_O=(
                                   model.sigmas_O if own_errors else None))
            xi = pose_error(RigidTransform(), fit.X_PO)
            errors[method].append((np.linalg.norm(xi[:3]), np.linalg.norm(xi[3:])))
    start = np.degrees(start_rotation)
    rows = {}
    for method, values in errors.items():
        rotation, translation = np.degrees([v[0] for v in values]), [v[1] for v in values]
        rows[method] = {
            "median_translation_mm": round(1e3 * float(np.median(translation)), 3),
            "median_rotation_deg": round(float(np.median(rotation)), 3),
            "rotation_worse_rate": round(float(np.mean(rotation > start + 1.0)), 3)}
    rows["start"] = {"median_rotation_deg": round(float(np.median(start)), 3)}
    return rows


def run(objects: list[str], trials: int, seed: int) -> dict:
    return {"trials": trials, "seed": seed,
            "objects": {name: object_rows(name, trials, seed) for name in objects}}


def table(result: dict) -> str:
    names = " / ".join(METHODS)
    lines = [f"| object | translation (mm), {names} | rotation (deg), {names} | "
             "rotation worse than the start's by > 1° | start rotation (deg) |",
             "|---|---|---|---|---|"]
    for name, r in result["objects"].items():
        def cells(key, fmt):
            return " / ".join(fmt(r[method][key]) for method in METHODS)
        lines.append(f"| {name} | {cells('median_translation_mm', '{:.2f}'.format)} | "
                     f"{cells('median_rotation_deg', '{:.2f}'.format)} | "
                     f"{cells('rotation_worse_rate', lambda x: f'{100 * x:.0f} %')} | "
                     f"{r['start']['median_rotation_deg']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=",".join(SIMULATED_OBJECT_NAMES),
                        help="comma-separated simulated objects (default: all)")
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    objects = object_names(parser, args.objects, SIMULATED_OBJECT_NAMES, "simulated objects")
    if args.trials < 1:
        parser.error(f"--trials must be >= 1, got {args.trials}")
    check_json_path(parser, args.json)
    result = run(objects, args.trials, args.seed)
    report(table(result), result, args.json)


if __name__ == "__main__":
    main()
