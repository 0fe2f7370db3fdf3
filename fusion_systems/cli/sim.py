"""``fusion-sim``: run the closed-loop grasp of a scenario, or sweep trials.

    fusion-sim run [--scenario_file F --scenario_name N] [--scenario_text YAML]
                   [--meshcat] [--duration S] --out DIR
    fusion-sim sweep [--scenario_file F --scenario_name N] --trials K --out DIR
                     [--objects A,B,...] [--scheduler ADDRESS] [--workers W]
                     [--scenario_text YAML]
    fusion-sim sweep --resume DIR [--scheduler ADDRESS] [--workers W]

Without ``--scenario_file``/``--scenario_name`` both use the default
scenario (``scenarios/default.scenarios.yaml``, ``Default`` for run and
``Sweep`` for sweep): the paper's experiment. ``sweep`` takes its objects
round-robin over the seeds (seed s grasps the (s mod n)-th of ``--objects``,
default every simulated catalogue object). ``run`` writes
``DIR/summary.json``, ``DIR/timeseries.csv``, the plots, ``DIR/diagram.dot``
(and ``.png``) and ``DIR/recording.html``; ``--meshcat`` also prints the
Meshcat URL and keeps the server up until Enter is pressed. ``sweep`` runs
each seeded trial twice, fused and with the rectifier off (vision only),
through Dask (a local cluster of ``--workers`` processes, or the cluster at
``--scheduler``, e.g. ``tcp://10.0.0.5:8786`` from ``dask scheduler``),
records its settings in ``DIR/sweep_config.json``, appends each finished run
to ``DIR/trials.jsonl`` and writes ``DIR/sweep.json``; ``--resume DIR`` runs
only the runs ``DIR/trials.jsonl`` lacks (see :mod:`fusion_systems.sweep`).

Bad input (an unknown scenario, a YAML error, an unwritable ``--out``) and
an interrupt (Ctrl-C, or SIGTERM) end with one line on stderr and a non-zero
status; what was already written stays.
"""

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path

import yaml

from fusion_systems.cli.arguments import yaml_message
from fusion_systems.paths import SCENARIOS_DIR

# fusion_systems.scenario (and so pydrake, ~400 MB) is imported only where a
# command needs it: a local Dask cluster's workers re-import this module (it
# is __main__; multiprocessing spawns) and run each trial in a process of its
# own, so they need no pydrake. These mirror its defaults.
DEFAULT_SCENARIO_FILE = SCENARIOS_DIR / "default.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "Default"
DEFAULT_SWEEP_NAME = "Sweep"
# Exit statuses: bad input, and interrupted (128 + SIGINT, as shells do).
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class _Interrupted(Exception):
    """Ctrl-C, with what the user should know about the output kept."""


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


def _check_writable(out: Path) -> None:
    """Creates ``out`` and writes a scratch file in it, so that an
    unwritable ``--out`` fails before the simulation, not after."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as error:
        raise OSError(f"--out {out} is not a writable directory: "
                      f"{error.strerror or error}") from None


def _run(args) -> int:
    from fusion_systems.scenario import load_scenario

    name = args.scenario_name or DEFAULT_SCENARIO_NAME
    scenario = load_scenario(args.scenario_file, name, args.scenario_text)
    _check_writable(args.out)
    from pydrake.geometry import Meshcat, MeshcatParams

    from fusion_systems.trial import run_trial, write_outputs

    # A headless Meshcat records the run for recording.html.
    meshcat = Meshcat(MeshcatParams(port=0) if not args.meshcat
                      else MeshcatParams())
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    print(f"running {name} (seed {scenario.random_seed}) ...", file=sys.stderr,
          flush=True)
    try:
        result = run_trial(scenario, scenario_name=name, meshcat=meshcat,
                           duration=args.duration)
    except KeyboardInterrupt:
        raise _Interrupted(f"the run was cut short; nothing written to "
                           f"{args.out}") from None
    written = write_outputs(result, args.out, scenario=scenario)
    print(json.dumps(result.summary, indent=2))
    print("wrote " + ", ".join(str(p) for p in written))
    if args.meshcat:
        input("Press Enter to close Meshcat.")
    return 0


def _sweep_config(args):
    """The sweep's settings: from the flags, or from the resumed DIR."""
    from fusion_systems.sweep import CONFIG_FILE, SweepConfig

    if args.resume is None:
        if args.trials is None:
            raise ValueError("--trials is required (or --resume DIR)")
        return SweepConfig(
            scenario_file=args.scenario_file,
            scenario_name=args.scenario_name or DEFAULT_SWEEP_NAME,
            scenario_text=args.scenario_text, trials=args.trials,
            first_seed=args.first_seed, objects=_objects(args.objects))
    given = [flag for flag, value in (
        ("--trials", args.trials), ("--objects", args.objects),
        ("--scenario_file", args.scenario_file),
        ("--scenario_name", args.scenario_name),
        ("--scenario_text", args.scenario_text)) if value]
    if given:
        raise ValueError(f"--resume takes the sweep's settings from "
                         f"{args.resume / CONFIG_FILE}; drop {given}")
    path = args.resume / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"--resume {args.resume}: no {CONFIG_FILE}, "
                                "not a sweep directory")
    return SweepConfig(**json.loads(path.read_text()))


def _objects(text: str | None) -> list[str]:
    """The --objects list (default: every simulated catalogue object)."""
    from fusion_systems.objects import SIMULATED_OBJECT_NAMES

    if text is None:
        return list(SIMULATED_OBJECT_NAMES)
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in SIMULATED_OBJECT_NAMES]
    if not names or unknown:
        raise ValueError(f"--objects must be a comma-separated list of "
                         f"{', '.join(SIMULATED_OBJECT_NAMES)}; got {text!r}")
    return names


def _sweep(args) -> int:
    from dask.distributed import Client, LocalCluster
    from tqdm import tqdm

    from fusion_systems.scenario import load_scenario
    from fusion_systems.sweep import (SUMMARY_FILE, TRIALS_FILE, read_trials,
                                      run_sweep)

    config = _sweep_config(args)
    out = args.resume or args.out
    # Fail early, here, on a bad scenario or output directory.
    load_scenario(config.scenario_file, config.scenario_name,
                  config.scenario_text)
    _check_writable(out)
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    cluster = None
    if args.scheduler is None:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1,
                               processes=True, dashboard_address=None)
    bar = None
    try:
        client = Client(args.scheduler or cluster)
        bar = tqdm(desc="runs", unit="run", total=2 * config.trials,
                   initial=len(read_trials(out / TRIALS_FILE)))
        summary = run_sweep(out, config, client=client,
                            resume=args.resume is not None,
                            on_run=lambda record: bar.update())
        client.close()
    except KeyboardInterrupt:
        raise _Interrupted(
            f"{len(read_trials(out / TRIALS_FILE))} finished runs kept in "
            f"{out / TRIALS_FILE}; continue with: fusion-sim sweep --resume "
            f"{out}") from None
    finally:
        if bar is not None:
            bar.close()
        if cluster is not None:
            cluster.close()
    print(json.dumps({k: v for k, v in summary.items() if k != "trials"},
                     indent=2))
    print(f"wrote {out / SUMMARY_FILE}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fusion-sim", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run one trial and write results")
    _add_scenario_arguments(run, DEFAULT_SCENARIO_NAME)
    run.add_argument("--out", required=True, type=Path,
                     help="output directory")
    run.add_argument("--meshcat", action="store_true",
                     help="serve Meshcat on its usual port and wait at the end")
    run.add_argument("--duration", type=float, default=None,
                     help="simulated seconds (default: the scenario's)")
    run.set_defaults(handler=_run)
    sweep = commands.add_parser("sweep", help="run seeded trials via Dask")
    _add_scenario_arguments(sweep, DEFAULT_SWEEP_NAME)
    sweep.add_argument("--out", type=Path, help="output directory (new)")
    sweep.add_argument("--resume", type=Path, default=None, metavar="DIR",
                       help="continue the sweep in DIR with its settings")
    sweep.add_argument("--trials", type=int, default=None)
    sweep.add_argument("--first_seed", type=int, default=0)
    sweep.add_argument(
        "--objects", default=None, metavar="A,B,...",
        help="catalogue objects the seeds take round-robin (default: every "
             "simulated one)")
    sweep.add_argument("--scheduler", default=None,
                       help="address of an existing Dask scheduler")
    sweep.add_argument("--workers", type=int, default=2,
                       help="worker processes of the local cluster")
    sweep.set_defaults(handler=_sweep)
    return parser


def _terminate(signum, frame):
    """SIGTERM (kill, a batch scheduler's stop) ends a command as Ctrl-C."""
    raise KeyboardInterrupt


def main(argv=None) -> int:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "sweep":
        if (args.out is None) == (args.resume is None):
            parser.error("give --out DIR for a new sweep or --resume DIR")
        if args.trials is not None and args.trials < 1:
            parser.error("--trials must be >= 1")
        if args.workers < 1:
            parser.error("--workers must be >= 1")
    try:
        return args.handler(args)
    except yaml.YAMLError as error:
        message, status = yaml_message(error), EXIT_BAD_INPUT
    except (ValueError, OSError) as error:
        message, status = str(error), EXIT_BAD_INPUT
    except _Interrupted as error:
        message, status = f"interrupted: {error}", EXIT_INTERRUPTED
    except KeyboardInterrupt:
        message, status = "interrupted", EXIT_INTERRUPTED
    print("fusion-sim: error: " + " ".join(message.split()), file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main())
