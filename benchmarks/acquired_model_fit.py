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
from fusion_systems.pose_fitting import error_transform, pose_error, rectify_pose
from fusion_systems.vision.camera import camera_X_WC, kinect_camera_config
from fusion_systems.vision.simulated_acquisition import acquire_object

CONTACT_SIGMA_M = 2.7e-4
# [w; v] in O, whose z is the table's normal.
PRIOR = np.diag(np.square([math.radians(0.5), math.radians(0.5), math.radians(2.0),
                           0.02, 0.02, 5e-4]))
METHODS = ("exact_samples", "model_errors")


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
    truth_O = X_OB.multiply(object_surface_points(name, 200_000)[0].T).T
    rng = np.random.default_rng([seed, SIMULATED_OBJECT_NAMES.index(name)])
    errors = {method: [] for method in METHODS}
    start_rotation = []
    for _ in range(trials):
        p_OC = grasp_contacts_O(truth_O, rng)
        p_OC = p_OC + rng.normal(0.0, CONTACT_SIGMA_M, p_OC.shape)
        X_init = error_transform(rng.multivariate_normal(np.zeros(6), PRIOR))
        start_rotation.append(np.linalg.norm(pose_error(RigidTransform(), X_init)[:3]))
        for method in METHODS:
            fit = rectify_pose(model.points_O, p_OC, X_init, normals_O=model.normals_O,
                               prior_covariance=PRIOR, model_sigmas_O=(
                                   model.sigmas_O if method == "model_errors" else None))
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
    lines = ["| object | translation (mm), exact samples / own errors | "
             "rotation (deg), exact samples / own errors | rotation worse than "
             "the start's by > 1° | start rotation (deg) |", "|---|---|---|---|---|"]
    for name, r in result["objects"].items():
        a, b = r["exact_samples"], r["model_errors"]
        lines.append(f"| {name} | {a['median_translation_mm']:.2f} / "
                     f"{b['median_translation_mm']:.2f} | {a['median_rotation_deg']:.2f} / "
                     f"{b['median_rotation_deg']:.2f} | "
                     f"{100 * a['rotation_worse_rate']:.0f} % / "
                     f"{100 * b['rotation_worse_rate']:.0f} % | "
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
