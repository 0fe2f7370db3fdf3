"""Where a one-view model is wrong: each acquired sample's distance to the
true surface, split by whether the camera saw it, beside the error the
acquisition gives it (``ObjectModel.sigmas_O``).

Each catalogue object is acquired alone on the table at the default
acquisition pose, from the Kinect-like camera with its depth noise (as the
station acquires it, ``simulated_acquisition.acquire_object``). For
scoring only, each sample's distance to the true surface is measured
point-to-plane against 200,000 samples of the exact mesh through the
acquisition's true ``X_BO``. Per object: the share of samples some view
saw, the RMS distance of the seen and the unseen samples, the median sigma
of the seen ones and the RMS of distance / sigma (1 when the sigmas tell
the error).

With ``--normal-neighbours K`` (K >= 3) the normals scored are those the
fits use with ``rectifier: {normal_neighbours: K}``: re-estimated by PCA
over each sample's K nearest samples; the held-out objects' median of
their median angle error is what chose the rectifier's K.

The unseen samples' sigma (``AcquisitionConfig.unseen_sigma_m``) is the
median over the objects the sweeps do not simulate (those only in
``../shared/data``) of their unseen samples' RMS distance, so the objects
the sweeps grasp are not the ones it was measured on.

Usage:
    python benchmarks/acquisition_error.py [--objects A,B,...] [--views K]
        [--seed S] [--normal-neighbours K] [--json PATH]
"""

import argparse

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from fusion_systems.cli.arguments import check_json_path, object_names, report
from fusion_systems.objects import (OBJECT_NAMES, SIMULATED_OBJECT_NAMES,
                                    object_surface_points)
from fusion_systems.pose_fitting.model_index import estimate_normals
from fusion_systems.vision.camera import camera_X_WC, kinect_camera_config
from fusion_systems.vision.config import AcquisitionConfig
from fusion_systems.vision.simulated_acquisition import (
    DEFAULT_X_WB_ACQUISITION, acquire_object, acquisition_camera_poses)

TRUTH_SAMPLES = 200_000


def object_errors(name: str, views: int = 1, seed: int = 0,
                  normal_neighbours: int = 0) -> dict:
    """One object's row (module doc); lengths in mm."""
    X_WC = camera_X_WC(kinect_camera_config())
    # The robot believes its true camera poses: the model's own error alone.
    believed = acquisition_camera_poses(
        X_WC, DEFAULT_X_WB_ACQUISITION.translation(), views)
    model, _ = acquire_object(name, views=views, X_WC_believed=believed, seed=seed)
    X_OB = RigidTransform(np.array(model.metadata["X_BO"])).inverse()
    truth_B, truth_normals_B = object_surface_points(name, TRUTH_SAMPLES)
    truth_O = X_OB.multiply(truth_B.T).T
    truth_normals_O = truth_normals_B @ X_OB.rotation().matrix().T
    _, nearest = cKDTree(truth_O).query(model.points_O)
    distances = np.abs(np.sum((model.points_O - truth_O[nearest])
                              * truth_normals_O[nearest], axis=1))
    # The angle between each sample's normal and the true surface's there.
    normals_O = (model.normals_O if normal_neighbours == 0 else estimate_normals(
        model.points_O, normal_neighbours, like=model.normals_O))
    normal_errors = np.degrees(np.arccos(np.clip(np.sum(
        normals_O * truth_normals_O[nearest], axis=1), -1.0, 1.0)))
    sigmas = model.sigmas_O
    seen = sigmas < AcquisitionConfig().unseen_sigma_m

    def rms(x):
        return float(np.sqrt(np.mean(x**2))) if len(x) else None

    return {
        "held_out": name not in SIMULATED_OBJECT_NAMES,
        "samples": len(sigmas),
        "seen_fraction": round(float(seen.mean()), 3),
        "seen_rms_mm": round(1e3 * rms(distances[seen]), 3),
        "unseen_rms_mm": round(1e3 * rms(distances[~seen]), 3),
        "unseen_median_mm": round(1e3 * float(np.median(distances[~seen])), 3),
        "seen_median_sigma_mm": round(1e3 * float(np.median(sigmas[seen])), 3),
        "seen_rms_z": round(rms(distances[seen] / sigmas[seen]), 3),
        "normal_rms_deg": round(rms(normal_errors), 2),
        "normal_median_deg": round(float(np.median(normal_errors)), 2),
        "seen_normal_rms_deg": round(rms(normal_errors[seen]), 2),
        "unseen_normal_rms_deg": round(rms(normal_errors[~seen]), 2),
    }


def run(objects: list[str], views: int = 1, seed: int = 0,
        normal_neighbours: int = 0) -> dict:
    rows = {name: object_errors(name, views, seed, normal_neighbours)
            for name in objects}
    held_out = [r for r in rows.values() if r["held_out"]]

    def held_out_median(key):
        return (round(float(np.median([r[key] for r in held_out])), 3)
                if held_out else None)

    return {"views": views, "seed": seed,
            "normal_neighbours": normal_neighbours, "objects": rows,
            "held_out_unseen_rms_median_mm": held_out_median("unseen_rms_mm"),
            "held_out_normal_rms_median_deg": held_out_median("normal_rms_deg"),
            "held_out_normal_median_median_deg": held_out_median("normal_median_deg"),
            "unseen_sigma_mm_in_use": 1e3 * AcquisitionConfig().unseen_sigma_m}


def table(result: dict) -> str:
    lines = ["| object | held out | seen share | seen RMS (mm) | seen sigma (mm) "
             "| seen RMS / sigma | unseen RMS (mm) | unseen median (mm) "
             "| normal RMS, all / seen / unseen (deg) | normal median (deg) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in result["objects"].items():
        lines.append(f"| {name} | {'yes' if r['held_out'] else 'no'} | "
                     f"{r['seen_fraction']:.2f} | {r['seen_rms_mm']:.2f} | "
                     f"{r['seen_median_sigma_mm']:.2f} | {r['seen_rms_z']:.2f} | "
                     f"{r['unseen_rms_mm']:.2f} | {r['unseen_median_mm']:.2f} | "
                     f"{r['normal_rms_deg']:.1f} / {r['seen_normal_rms_deg']:.1f} / "
                     f"{r['unseen_normal_rms_deg']:.1f} | "
                     f"{r['normal_median_deg']:.1f} |")
    k = result["normal_neighbours"]
    normals = f"PCA over {k} neighbours" if k else "the model's own"
    lines.append(f"\nheld-out objects' median unseen RMS: "
                 f"{result['held_out_unseen_rms_median_mm']} mm; their median "
                 f"normal RMS: {result['held_out_normal_rms_median_deg']} deg, "
                 f"median: {result['held_out_normal_median_median_deg']} deg "
                 f"(normals: {normals}); "
                 f"unseen_sigma_m in use: {result['unseen_sigma_mm_in_use']:.2f} mm")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=",".join(OBJECT_NAMES),
                        help="comma-separated catalogue objects (default: all)")
    parser.add_argument("--views", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--normal-neighbours", type=int, default=0,
                        help="score normals re-estimated over K neighbours "
                             "(K >= 3; default 0: the model's own)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    objects = object_names(parser, args.objects, OBJECT_NAMES, "catalogue objects")
    if args.views < 1:
        parser.error(f"--views must be >= 1, got {args.views}")
    if args.normal_neighbours != 0 and args.normal_neighbours < 3:
        parser.error("--normal-neighbours must be 0 or >= 3, got "
                     f"{args.normal_neighbours}")
    check_json_path(parser, args.json)
    result = run(objects, args.views, args.seed, args.normal_neighbours)
    report(table(result), result, args.json)


if __name__ == "__main__":
    main()
