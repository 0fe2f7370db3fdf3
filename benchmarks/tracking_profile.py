"""Where a trial's time goes with the camera processed throughout.

Runs one trial of a scenario (default ``Push``: Default's realistic station
with tracking on) with every system's event handler timed in CPU seconds
(``time.process_time``: on a shared machine wall time mostly measures the
other processes), exclusive of the timed handlers it calls, and prints and
writes the shares: render (the
colour and depth images the camera gate passes on), vision (SIFT
recognition and its depth noise), tracker (ICP and the robot self-filter,
both trackers), rectifier, filter (both), the
sensors (F/T and encoders), the touch chain and controller, logging, and
the rest (the plant's steps and the framework), with the real-time factor
(wall) and the CPU real-time factor (simulated seconds per CPU second, what
the trial would run at alone on one core). Machine-dependent: the numbers are
for this machine under its load at the time.

Usage:
    python benchmarks/tracking_profile.py [--scenario_name Push]
        [--scenario_text YAML] [--duration S] [--json PATH] [--out DIR]
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import time
from pathlib import Path

from fusion_systems.scenario import load_scenario
from fusion_systems.systems.camera_gate import CameraGate
from fusion_systems.systems.contact_localiser import ContactLocaliser
from fusion_systems.systems.fingertip_sensors import FingertipForceSensors
from fusion_systems.systems.grasp_controller import GraspController
from fusion_systems.systems.joint_encoders import JointEncoders
from fusion_systems.systems.pose_filter import PoseTrackingFilter
from fusion_systems.systems.pose_rectifier import PoseRectifier
from fusion_systems.systems.tracking_logger import TrackingLogger
from fusion_systems.systems.vision_estimator import VisionPoseEstimator
from fusion_systems.systems.vision_tracker import VisionTracker
from fusion_systems.systems.wrench_compensator import WrenchCompensator
from fusion_systems.visualization.timeseries import TrialLogger

# (class, method, component): the handlers timed. The classes' methods are
# replaced before the station is built (systems bind them when declared).
HANDLERS = (
    (CameraGate, "_pass", "render"),
    (VisionTracker, "_robot_pixels", "render"),
    (VisionPoseEstimator, "_update", "vision"),
    (VisionTracker, "_update", "tracker"),
    (PoseRectifier, "_update", "rectifier"),
    (PoseTrackingFilter, "_update", "filter"),
    (FingertipForceSensors, "_sample", "sensors"),
    (JointEncoders, "_sample", "sensors"),
    (WrenchCompensator, "_calc_wrenches", "touch chain and controller"),
    (ContactLocaliser, "_update", "touch chain and controller"),
    (GraspController, "_update", "touch chain and controller"),
    (TrialLogger, "_sample", "logging"),
    (TrackingLogger, "_sample", "logging"),
)


def instrument() -> dict:
    """Wraps the handlers; returns the exclusive CPU seconds per component."""
    totals = collections.defaultdict(float)
    stack = []

    def timed(function, component):
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            stack.append(0.0)
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = time.process_time() - start
                nested = stack.pop()
                totals[component] += elapsed - nested
                if stack:
                    stack[-1] += elapsed
        return wrapper

    for cls, name, component in HANDLERS:
        setattr(cls, name, timed(getattr(cls, name), component))
    return totals


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario_name", default="Push")
    parser.add_argument("--scenario_text", default="")
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=None,
                        help="also write the trial's outputs (summary.json, "
                             "the plots) here")
    args = parser.parse_args(argv)
    totals = instrument()
    # After the handlers are wrapped: the timed ones are what it builds.
    from fusion_systems.trial import run_trial, write_outputs
    scenario = load_scenario(scenario_name=args.scenario_name,
                             scenario_text=args.scenario_text)
    result = run_trial(scenario, scenario_name=args.scenario_name,
                       duration=args.duration)
    cpu = result.timing["cpu_seconds"]
    shares = dict(sorted(totals.items(), key=lambda kv: -kv[1]))
    shares["plant and framework (the rest)"] = cpu - sum(totals.values())
    sim = result.summary["sim_seconds"]
    report = {
        "scenario": args.scenario_name,
        "sim_seconds": sim,
        "wall_seconds": result.timing["wall_seconds"],
        "cpu_seconds": cpu,
        "real_time_factor": result.timing["real_time_factor"],
        "cpu_real_time_factor": round(sim / cpu, 3),
        "camera_frames_processed": result.summary.get("camera_frames_processed"),
        "cpu_seconds_by_part": {k: round(v, 2) for k, v in shares.items()},
        "cpu_seconds_per_simulated_second": {
            k: round(v / sim, 3) for k, v in shares.items()},
    }
    print(json.dumps(report, indent=2))
    if args.out is not None:
        write_outputs(result, args.out, scenario=scenario)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
