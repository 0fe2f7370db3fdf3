"""What each of a trial's rectifier fits did: where it started, how far it
moved and why it stopped.

Runs one run of a sweep (the scenario, seed and object as
``fusion-sim sweep`` would run them, fused) and records every
``rectify_pose`` call the station's PoseRectifier makes, in order: whether
it is a grasp's first fit or a refit (whose prior is centred on that first
fit), the contacts, the hypotheses tried, the status, the fit's motion from
its start (rotation about and across the model's z, translation, in O) and
the prior's standard deviations. The model's z is the axis of the
catalogue's cylinders, so "about z" is the turn side contacts cannot see.

Usage:
    python benchmarks/fit_trace.py --object 005_tomato_soup_can --seed 2
        [--scenario_name Sweep] [--scenario_text YAML] [--json PATH]
"""

import argparse
import json
import os

import numpy as np

import fusion_systems.systems.pose_rectifier as pose_rectifier
from fusion_systems.paths import SCENARIOS_DIR
from fusion_systems.pose_fitting.prior import pose_error
from fusion_systems.sweep import trial_scenario
from fusion_systems.trial import run_trial


def run_scenario(scenario_name: str, scenario_text: str, seed: int,
                 object_name: str | None):
    """The fused run's scenario, as ``fusion-sim sweep`` makes it."""
    return trial_scenario(str(SCENARIOS_DIR / "default.scenarios.yaml"),
                          scenario_name, scenario_text, seed, True,
                          object_name)


def traced_trial(scenario, scenario_name: str, duration: float | None = None
                 ) -> tuple[dict, list[dict]]:
    """(the run's summary, one record per fit); ``duration``: simulated
    seconds (default: the scenario's)."""
    fits = []
    fit_pose = pose_rectifier.rectify_pose

    def traced(points_O, p_PC, X_PO_start, **kwargs):
        fit = fit_pose(points_O, p_PC, X_PO_start, **kwargs)
        xi = pose_error(X_PO_start, fit.X_PO)
        prior = kwargs.get("prior_covariance")
        fits.append({
            "refit": kwargs.get("X_PO_prior") is not None,
            "contacts": len(p_PC),
            "hypotheses": fit.hypotheses,
            "status": fit.status,
            "turn_about_z_deg": round(float(np.degrees(xi[2])), 3),
            "tilt_deg": round(float(np.degrees(np.hypot(xi[0], xi[1]))), 3),
            "translation_mm": round(float(1e3 * np.linalg.norm(xi[3:])), 3),
            "prior_sigma_deg": None if prior is None else np.round(
                np.degrees(np.sqrt(np.diag(prior)[:3])), 3).tolist(),
            "prior_sigma_mm": None if prior is None else np.round(
                1e3 * np.sqrt(np.diag(prior)[3:]), 3).tolist()})
        return fit

    pose_rectifier.rectify_pose = traced
    try:
        result = run_trial(scenario, scenario_name=scenario_name,
                           duration=duration)
    finally:
        pose_rectifier.rectify_pose = fit_pose
    return result.summary, fits


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario_name", default="Sweep")
    parser.add_argument("--scenario_text", default="")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--object", default=None,
                        help="catalogue object (default: the scenario's)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    if args.json and not os.path.isdir(os.path.dirname(args.json) or "."):
        parser.error(f"--json {args.json}: its folder does not exist")
    try:
        scenario = run_scenario(args.scenario_name, args.scenario_text,
                                args.seed, args.object)
    except (ValueError, FileNotFoundError) as error:
        parser.error(str(error))
    summary, fits = traced_trial(scenario, args.scenario_name)
    hold = summary["hold"]
    print(f"{summary['object']} seed {args.seed}: {summary['controller_status']}; "
          f"over the hold vision {hold['vision']['median_rotation_deg']}°, "
          f"fused {hold['fused']['median_rotation_deg']}°" if hold["fused"]
          else summary["controller_status"])
    print("| fit | kind | contacts | hypotheses | turn about z (deg) "
          "| tilt (deg) | translation (mm) | prior sigma about z (deg) |")
    print("|---|---|---|---|---|---|---|---|")
    for k, fit in enumerate(fits):
        if fit["refit"] and fit["hypotheses"] == 1 and abs(fit["turn_about_z_deg"]) < 1:
            continue  # the quiet refits
        sigma = fit["prior_sigma_deg"][2] if fit["prior_sigma_deg"] else "–"
        print(f"| {k} | {'refit' if fit['refit'] else 'first'} | "
              f"{fit['contacts']} | "
              f"{fit['hypotheses']} | {fit['turn_about_z_deg']} | "
              f"{fit['tilt_deg']} | {fit['translation_mm']} | {sigma} |")
    print(f"({len(fits)} fits; refits with one start that turned less than 1° "
          "left out)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary, "fits": fits}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
