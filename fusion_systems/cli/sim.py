"""``fusion-sim``: run the closed-loop grasp of a scenario, or sweep trials.

    fusion-sim run [--scenario_file F --scenario_name N] [--scenario_text YAML]
                   [--meshcat] [--duration S] --out DIR
    fusion-sim sweep [--scenario_file F --scenario_name N] --trials K --out DIR
                     [--scheduler ADDRESS] [--scenario_text YAML]

Without ``--scenario_file``/``--scenario_name`` both use the default
scenario (``scenarios/default.scenarios.yaml``, ``Default`` for run and
``Sweep`` for sweep): the paper's experiment. ``run`` writes
``DIR/summary.json``, ``DIR/timeseries.csv``, the plots, ``DIR/diagram.dot``
(and ``.png``) and ``DIR/recording.html``; ``--meshcat`` also prints the
Meshcat URL and keeps the server up until Enter is pressed. ``sweep`` runs
each seeded trial twice, fused and with the rectifier off (vision only),
through Dask (a local cluster of two worker processes, or the cluster at
``--scheduler``), appends each finished trial to ``DIR/trials.jsonl`` and
writes ``DIR/sweep.json``.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from fusion_systems.scenario import (DEFAULT_SCENARIO_FILE,
                                     DEFAULT_SCENARIO_NAME, load_scenario)

DEFAULT_SWEEP_NAME = "Sweep"


def _add_scenario_arguments(parser, default_name):
    parser.add_argument(
        "--scenario_file", default=None,
        help=f"scenarios file (default: {DEFAULT_SCENARIO_FILE})")
    parser.add_argument(
        "--scenario_name", default=None,
        help=f"scenario in the file (default: {default_name})")
    parser.add_argument(
        "--scenario_text", default="",
        help="YAML merged on top of the scenario, e.g. '{random_seed: 3}'")
    parser.add_argument("--out", required=True, type=Path,
                        help="output directory")


def _run(args) -> int:
    from fusion_systems.trial import run_trial, write_outputs

    name = args.scenario_name or DEFAULT_SCENARIO_NAME
    scenario = load_scenario(args.scenario_file, name, args.scenario_text)
    from pydrake.geometry import Meshcat, MeshcatParams

    # A headless Meshcat records the run for recording.html.
    meshcat = Meshcat(MeshcatParams(port=0) if not args.meshcat
                      else MeshcatParams())
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    result = run_trial(scenario, scenario_name=name, meshcat=meshcat,
                       duration=args.duration)
    written = write_outputs(result, args.out, scenario=scenario)
    print(json.dumps(result.summary, indent=2))
    print("wrote " + ", ".join(str(p) for p in written))
    if args.meshcat:
        input("Press Enter to close Meshcat.")
    return 0


def _trial_job(scenario_file, scenario_name, scenario_text, seed, fused):
    """One sweep trial (runs in a Dask worker): the scenario with this seed,
    the rectifier on (fused) or off (vision only)."""
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    from fusion_systems.trial import run_trial

    scenario = load_scenario(scenario_file, scenario_name, scenario_text)
    scenario.random_seed = int(seed)
    scenario.rectifier.enabled = bool(fused)
    try:
        return run_trial(scenario, scenario_name=scenario_name).summary
    except Exception as error:  # a trial that cannot run is a failed trial
        return {"scenario": scenario_name, "seed": int(seed), "success": False,
                "rectifier": {"enabled": bool(fused)}, "error": repr(error)}


def sweep_summary(trials: list[dict]) -> dict:
    """The sweep.json record from the trials' summaries."""
    fused = [t for t in trials if t["rectifier"]["enabled"]]
    vision = [t for t in trials if not t["rectifier"]["enabled"]]

    def rate(group):
        return (round(sum(t["success"] for t in group) / len(group), 3)
                if group else None)

    def median(group, key):
        values = [t[key]["add_s_mm"] for t in group if t.get(key)]
        return round(float(np.median(values)), 3) if values else None

    return {
        "trials": trials,
        "success_rate_fused": rate(fused),
        "success_rate_vision_only": rate(vision),
        "median_fused_add_s_mm": median(fused, "fused_error"),
        # The same quantity with the rectifier off; the fused trials'
        # vision estimate at placing is the same estimate.
        "median_vision_add_s_mm": median(fused, "vision_error"),
        "median_vision_only_trial_add_s_mm": median(vision, "fused_error"),
        "n_trials": len(fused),
    }


def _sweep(args) -> int:
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    name = args.scenario_name or DEFAULT_SWEEP_NAME
    # Fail early, here, on a bad scenario.
    load_scenario(args.scenario_file, name, args.scenario_text)
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    if args.scheduler:
        client = Client(args.scheduler)
        cluster = None
    else:
        cluster = LocalCluster(n_workers=2, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    args.out.mkdir(parents=True, exist_ok=True)
    # Each finished trial is appended here at once, so a long sweep can be
    # watched (and is not lost if interrupted).
    progress = args.out / "trials.jsonl"
    progress.write_text("")
    try:
        futures = [client.submit(_trial_job, args.scenario_file, name,
                                 args.scenario_text, args.first_seed + k,
                                 fused, pure=False)
                   for k in range(args.trials) for fused in (True, False)]
        trials = []
        for future in tqdm(as_completed(futures), total=len(futures),
                           desc="trials", unit="run"):
            trials.append(future.result())
            with progress.open("a") as f:
                f.write(json.dumps(trials[-1]) + "\n")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    trials.sort(key=lambda t: (t["seed"], not t["rectifier"]["enabled"]))
    record = sweep_summary(trials)
    (args.out / "sweep.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps({k: v for k, v in record.items() if k != "trials"},
                     indent=2))
    print(f"wrote {args.out / 'sweep.json'}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="fusion-sim", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run one trial and write results")
    _add_scenario_arguments(run, DEFAULT_SCENARIO_NAME)
    run.add_argument("--meshcat", action="store_true",
                     help="serve Meshcat on its usual port and wait at the end")
    run.add_argument("--duration", type=float, default=None,
                     help="simulated seconds (default: the scenario's)")
    run.set_defaults(handler=_run)
    sweep = commands.add_parser("sweep", help="run seeded trials via Dask")
    _add_scenario_arguments(sweep, DEFAULT_SWEEP_NAME)
    sweep.add_argument("--trials", type=int, required=True)
    sweep.add_argument("--first_seed", type=int, default=0)
    sweep.add_argument("--scheduler", default=None,
                       help="address of an existing Dask scheduler")
    sweep.set_defaults(handler=_sweep)
    args = parser.parse_args(argv)
    if getattr(args, "trials", 1) < 1:
        parser.error("--trials must be >= 1")
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
