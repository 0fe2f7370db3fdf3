"""One simulated grasp-and-place trial, scored on the object's true pose.

``run_trial(scenario)`` builds the station, simulates until the controller
is done (or the scenario's duration), and returns a :class:`TrialResult`
whose ``summary`` is the JSON record of ``fusion-sim run``; ``write_outputs``
saves it with the time series (CSV), the plots (PNG), the Diagram's Graphviz
source (and PNG when ``dot`` is installed) and, when a Meshcat recorded the
run, the self-contained HTML replay.

The pose errors are scored over the whole hold (median and maximum over the
samples in the controller's holding phases, squeeze to place) and at the
moment of placing: when the controller latches the object's pose in the palm
to plan the placement (the start of its "transport" phase); if the trial
never got there, at the last sample with the object in the hand (two or
more contacts), else at its last sample.
"""

import dataclasses
import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.common import RandomGenerator
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from fusion_systems.grasping.phases import CARRIED, HOLDING, Phase, placing_phase
from fusion_systems.metrics import add, add_s, pose_errors, poses_from_rows
from fusion_systems.objects import object_surface_points
from fusion_systems.pose_fitting import model_index
from fusion_systems.scenario import Scenario
from fusion_systems.station import FusionStationHandles, MakeFusionStation
from fusion_systems.systems.pose_rectifier import NO_ESTIMATE
from fusion_systems.tracking.scoring import (disturbance_windows,
                                             in_hand_motion, tracking_scores)
from fusion_systems.vision.acquisition import chamfer_distance_mm
from fusion_systems.visualization.plots import (plot_contact_distances,
                                                plot_pose_errors,
                                                plot_tracking_errors)
from fusion_systems.visualization.timeseries import TrialLog

# Simulated time after the controller is done, for the object to settle.
SETTLE_TIME = 0.3
# Model points used for ADD-S.
ADD_S_POINTS = 2000
# ADD-S is scored at every this many logged samples (10 Hz at the logger's
# 100 Hz) and at the placing sample: its nearest-point query took about half
# of a Default trial's wall time at every sample.
ADD_S_STRIDE = 10


def tilt_deg(X_WO: RigidTransform) -> float:
    """The angle between the object's +z and the world's +z (deg)."""
    z = X_WO.rotation().col(2)
    return math.degrees(math.acos(float(np.clip(z[2], -1.0, 1.0))))


@dataclasses.dataclass
class TrialResult:
    """A finished trial.

    Attributes:
        summary: the ``summary.json`` record (the same for the same
            scenario and seed).
        timing: the ``timing.json`` record: wall and CPU seconds, the
            real-time factor, the rectifier's median solve time.
        log: the time series.
        errors: per-sample errors {"vision"|"fused": {key: (T,) array}}.
        handles: the station's handles.
        diagram: the station.
        html: the Meshcat recording as one HTML page (None without Meshcat).
    """

    summary: dict
    timing: dict
    log: TrialLog
    errors: dict
    handles: FusionStationHandles
    diagram: object
    html: str | None = None
    tracking_errors: dict | None = None


def _placing_index(log: TrialLog, placing: Phase) -> int | None:
    """The first sample of the ``placing`` phase (``placing_phase``);
    failing that, the last one with the object held (two or more contacts);
    failing that, the last."""
    for i, phase in enumerate(log.phase):
        if phase == placing:
            return i
    held = np.flatnonzero(log.valid.sum(axis=1) >= 2) if len(log.time) else []
    if len(held):
        return int(held[-1])
    return len(log.time) - 1 if len(log.time) else None


def _errors(log: TrialLog, points_O, X_BO, surface, *, placing: Phase,
            in_palm: bool = False) -> dict:
    """Per-sample errors in W (or, ``in_palm``, of the object's pose in the
    palm frame: the estimate through the palm pose the robot believes, the
    truth through the true one); NaN before the first estimate, and ADD and
    ADD-S NaN between their scored samples (every ``ADD_S_STRIDE``-th and
    the ``placing`` phase's first)."""
    estimated = np.array([status != NO_ESTIMATE for status in log.status],
                         dtype=bool)
    if in_palm:
        estimated &= np.all(np.isfinite(log.X_WP_believed), axis=1)
    add_s_scored = estimated & (np.arange(len(estimated)) % ADD_S_STRIDE == 0)
    i = _placing_index(log, placing)
    if i is not None:
        add_s_scored[i] = estimated[i]
    errors = {}
    for name, rows in (("vision", log.X_WO_vision), ("fused", log.X_WO_fused)):
        values = {key: np.full(len(estimated), np.nan) for key in
                  ("translation_mm", "rotation_deg", "add_mm", "add_s_mm")}
        if estimated.any():
            X_true = poses_from_rows(log.X_WO_true[estimated]) @ X_BO.GetAsMatrix4()
            X_est = poses_from_rows(rows[estimated])
            if in_palm:
                X_true = np.linalg.inv(poses_from_rows(
                    log.X_WP_true[estimated])) @ X_true
                X_est = np.linalg.inv(poses_from_rows(
                    log.X_WP_believed[estimated])) @ X_est
            for key, value in pose_errors(X_est, X_true).items():
                values[key][estimated] = value
            scored = add_s_scored[estimated]
            values["add_mm"][add_s_scored] = add(
                points_O, X_est[scored], X_true[scored])
            values["add_s_mm"][add_s_scored] = add_s(
                points_O, X_est[scored], X_true[scored], surface)
        errors[name] = values
    return errors


def MakeSimulator(diagram, scenario: Scenario) -> Simulator:
    """A Simulator of the station ``diagram`` with the scenario's simulator
    config and its random context drawn from the scenario's seed (as every
    trial runs)."""
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    diagram.SetRandomContext(simulator.get_mutable_context(),
                             RandomGenerator(scenario.random_seed))
    return simulator


def _simulate(diagram, scenario: Scenario, meshcat, duration) -> tuple:
    """Runs the station until ``SETTLE_TIME`` after the controller is done
    (or ``duration``); returns (context, timing, recording HTML)."""
    simulator = MakeSimulator(diagram, scenario)
    context = simulator.get_mutable_context()
    done_port = diagram.GetOutputPort("controller.done")
    if meshcat is not None:
        meshcat.StartRecording()
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    simulator.Initialize()
    t_done = None
    while context.get_time() < duration - 1e-9:
        simulator.AdvanceTo(min(duration, context.get_time() + 0.25))
        if t_done is None and done_port.Eval(context)[0] > 0.5:
            t_done = context.get_time()
            duration = min(duration, t_done + SETTLE_TIME)
    wall = time.perf_counter() - wall_start
    timing = {
        "wall_seconds": round(wall, 2),
        # This process's CPU time for the simulation: the wall time less
        # what other processes on the machine took.
        "cpu_seconds": round(time.process_time() - cpu_start, 2),
        "real_time_factor": round(float(context.get_time()) / wall, 3),
    }
    html = None
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        html = meshcat.StaticHtml()
    return context, timing, html


def _over_hold(errors: dict, held: np.ndarray) -> dict | None:
    """Median and maximum of each error over the held samples."""
    if not held.any():
        return None
    summary = {}
    for key, values in errors.items():
        values = values[held & np.isfinite(values)]
        if len(values):
            summary[f"median_{key}"] = round(float(np.median(values)), 3)
            summary[f"max_{key}"] = round(float(np.max(values)), 3)
    return summary


def _placement(handles, context, scenario) -> dict:
    """Where the object ended, scored on its true pose."""
    plant = handles.plant
    X_WO_final = plant.EvalBodyPoseInWorld(
        plant.GetMyContextFromRoot(context), handles.object_body) @ handles.X_BO
    target = handles.p_W_target
    error = float(np.linalg.norm(X_WO_final.translation()[:2] - target[:2]))
    on_table = abs(X_WO_final.translation()[2] - target[2]) < 0.005
    return {"error_m": error, "on_table": on_table,
            "tilt_deg": tilt_deg(X_WO_final)}


def _without_probe(record: dict | None) -> dict | None:
    return None if record is None else {k: v for k, v in record.items()
                                        if k != "probe"}


def _probe_record(memory, log: TrialLog) -> dict | None:
    """The probe's record, with how far the object truly moved while the
    probe was out (scoring: the simulator's truth)."""
    if memory.probe is None:
        return (memory.grasp_choice or {}).get("probe")
    probing = np.array([p == Phase.PROBE for p in log.phase], dtype=bool)
    p_W = log.X_WO_true[probing, :3]
    moved = (np.linalg.norm(p_W - p_W[0], axis=1).max() if len(p_W)
             else float("nan"))
    return {**memory.probe, "object_moved_mm": round(1e3 * float(moved), 3)}


def _model_error(handles, name: str) -> dict:
    """The estimators' model of the object ``name`` against its true
    surface (scoring: the exact mesh, through the acquisition's true X_BO):
    Chamfer distance, and how many views an acquired model was built from
    (the first and those registered; None for other models)."""
    model = handles.vision_model
    truth_B, _ = object_surface_points(name, 20000)
    points_B = handles.X_BO.multiply(model.points_O.T).T
    return {"chamfer_mm": round(chamfer_distance_mm(points_B, truth_B), 3),
            "views_used": model.metadata.get("views_used")}


def _summary(scenario: Scenario, scenario_name: str, diagram, context,
             handles, log: TrialLog, errors: dict, errors_in_palm: dict) -> dict:
    i = _placing_index(log, placing_phase(scenario.controller))
    phase = diagram.GetOutputPort("controller.phase").Eval(context)
    placed = _placement(handles, context, scenario)
    success = bool(phase == Phase.DONE and placed["on_table"]
                   and placed["tilt_deg"] <= scenario.success.max_tilt_deg
                   and placed["error_m"] <= scenario.success.max_distance_m)
    estimate = handles.rectifier.estimate(
        handles.rectifier.GetMyContextFromRoot(context))
    held = np.array([p in HOLDING for p in log.phase], dtype=bool)

    def at_placing(name):
        if i is None or not np.isfinite(errors[name]["add_s_mm"][i]):
            return None
        return {k: round(float(v[i]), 3) for k, v in errors[name].items()}

    distances = log.distances[i] if i is not None else np.array([np.nan])
    memory = handles.controller.memory(
        handles.controller.GetMyContextFromRoot(context))
    translation_m, rotation_rad = scenario.sample_calibration_error()
    recognised = np.flatnonzero(log.vision_valid > 0.5)
    summary = {
        "scenario": scenario_name,
        "seed": scenario.random_seed,
        "object": scenario.object.name,
        "vision_model": handles.vision_model_description,
        "vision_model_error": _model_error(handles, scenario.object.name),
        "success": success,
        "placement_error_mm": round(1e3 * placed["error_m"], 2),
        "vision_error": at_placing("vision"),
        "fused_error": at_placing("fused"),
        "hold": {name: _over_hold(errors[name], held)
                 for name in ("vision", "fused")},
        # The same in the palm frame P, where the fit works: what touch can
        # correct, without the arm's kinematic error in W.
        "hold_in_palm": {name: _over_hold(errors_in_palm[name], held)
                         for name in ("vision", "fused")},
        "mean_contact_distance_mm": (
            round(1e3 * float(np.nanmean(distances)), 3)
            if np.isfinite(distances).any() else None),
        "rectifier": {"enabled": scenario.rectifier.enabled,
                      "solves": int(estimate.solves)},
        "sim_seconds": round(float(context.get_time()), 3),
        "t_placing": round(float(log.time[i]), 3) if i is not None else None,
        "final_phase": phase,
        "controller_status":
            diagram.GetOutputPort("controller.status").Eval(context),
        # Which estimate the set-down was planned from (phases.PLACE_PLANS;
        # null: the trial never began transport).
        "placement_plan": memory.place_plan or None,
        # Why vision did or did not recognise the object (its latest
        # update's status) and when it first did (None: never).
        "vision_status": diagram.GetOutputPort("vision.status").Eval(context),
        "vision_first_estimate_s": (round(float(log.time[recognised[0]]), 3)
                                    if len(recognised) else None),
        # The grasp last planned, chosen on the robot's model for what its
        # predicted contacts (with the table) constrain, and the directions
        # they leave free.
        "grasp": _without_probe(memory.grasp_choice),
        # Active touch: what the probe planned and felt (the last plan's
        # when it did not probe); None without a probe finger.
        "probe": _probe_record(memory, log),
        "final_tilt_deg": round(placed["tilt_deg"], 2),
        "calibration": {
            "checkerboard_error_mm": round(
                1e3 * handles.calibration.translation_error_m, 2),
            "injected_translation_mm": round(1e3 * translation_m, 2),
            "injected_rotation_deg": round(math.degrees(rotation_rad), 3),
        },
    }
    if handles.arm_calibration is not None:
        # The joint zeros the robot fitted before the trial; the palm errors
        # (the model's against the real arm's) are for scoring only.
        summary["arm_calibration"] = handles.arm_calibration.summary()
    return summary


def run_trial(scenario: Scenario, *, scenario_name: str = "",
              meshcat: Meshcat | None = None,
              duration: float | None = None) -> TrialResult:
    """Simulates one trial and scores it.

    Args:
        scenario: the scenario.
        scenario_name: recorded in the summary.
        meshcat: visualise (and record) the run in it.
        duration: simulated seconds (default: the scenario's); the run ends
            earlier, ``SETTLE_TIME`` after the controller is done or failed.
    """
    start = time.perf_counter()
    diagram, handles = MakeFusionStation(scenario, meshcat)
    build_seconds = time.perf_counter() - start
    context, timing, html = _simulate(
        diagram, scenario, meshcat,
        scenario.simulation_duration if duration is None else duration)
    log = handles.logger.log()
    model = handles.vision_model
    stride = max(1, len(model.points_O) // ADD_S_POINTS)
    surface = model_index(model.points_O, model.normals_O)
    placing = placing_phase(scenario.controller)
    errors = _errors(log, model.points_O[::stride], handles.X_BO, surface,
                     placing=placing)
    errors_in_palm = _errors(log, model.points_O[::stride], handles.X_BO,
                             surface, placing=placing, in_palm=True)
    summary = _summary(scenario, scenario_name, diagram, context, handles,
                       log, errors, errors_in_palm)
    solve_times = log.solve_time[log.solve_time > 0]
    # Machine-dependent numbers are kept apart, so that summary.json is the
    # same for the same scenario and seed whatever the load.
    timing.update({
        "build_seconds": round(build_seconds, 2),
        "rectifier_median_time_ms": (
            round(1e3 * float(np.median(solve_times)), 3)
            if len(solve_times) else None),
    })
    tracking_errors = None
    if handles.tracking is not None:
        tracking, tracking_errors = _tracking(handles, log, context)
        summary.update(tracking)
    return TrialResult(summary=summary, timing=timing, log=log, errors=errors,
                       handles=handles, diagram=diagram, html=html,
                       tracking_errors=tracking_errors)


_ESTIMATES = ("fused", "vision_only", "touch_only")


def _tracking(handles: FusionStationHandles, log: TrialLog, context):
    """The summary's tracking scores (in W; also in the palm frame) and the
    true in-hand motion, and the per-sample errors for the plot."""
    track = handles.tracking.logger.log()
    if len(track.time) != len(log.time) or not np.allclose(track.time, log.time):
        raise RuntimeError("the tracking logger and the trial logger sampled "
                           "at different times")
    t = log.time
    X_true = poses_from_rows(log.X_WO_true) @ handles.X_BO.GetAsMatrix4()
    X_WP_true = poses_from_rows(log.X_WP_true)
    X_PO_true = np.linalg.inv(X_WP_true) @ X_true
    phases = np.array([str(p) for p in log.phase])
    held = np.isin(phases, [p.value for p in HOLDING])
    carried = np.isin(phases, [p.value for p in CARRIED])
    estimates = {
        "fused": (track.X_WO_filter, track.filter_valid),
        "vision_only": (track.X_WO_vision, track.vision_valid),
        "touch_only": (poses_from_rows(log.X_WO_fused),
                       np.array([s != NO_ESTIMATE for s in log.status])),
    }
    windows = disturbance_windows(t, track.pushing, X_PO_true, carried)
    memory = handles.tracking.filter.memory(
        handles.tracking.filter.GetMyContextFromRoot(context))
    X_WP_believed = poses_from_rows(np.nan_to_num(log.X_WP_believed))
    scores, in_palm, per_sample = {}, {}, {}
    for name, (X_est, estimated) in estimates.items():
        scores[name] = tracking_scores(t, X_true, X_est, estimated, held, windows)
        in_palm[name] = tracking_scores(
            t, X_PO_true, np.linalg.inv(X_WP_believed) @ X_est, estimated,
            held, windows)
        values = pose_errors(X_est, X_true)
        per_sample[name] = {k: np.where(estimated, values[k], np.nan)
                            for k in ("translation_mm", "rotation_deg")}
    summary = {
        "tracking": scores,
        "tracking_in_palm": in_palm,
        "in_hand_motion": in_hand_motion(t, X_PO_true, carried),
        "disturbances": [[round(a, 3), round(b, 3)] for a, b in windows],
        "camera_frames_processed": int(
            handles.tracking.tracker.tracker_state(
                handles.tracking.tracker.GetMyContextFromRoot(context)).frames),
        "slip_detections": int(np.sum(np.diff(track.slipping.astype(int)) == 1)),
        # Tactile samples with each kind of evidence (the fused filter's).
        "slip_evidence_samples": dict(zip(
            ("friction_cone_edge", "contacts_sliding", "fit_moved"),
            memory.evidence_counts)),
        # Times each filter took in recognitions it had rejected, once
        # enough of them in a row agreed that its estimate was wrong.
        "re_anchors": {
            "fused": memory.re_anchors,
            "vision_only": handles.tracking.vision_filter.memory(
                handles.tracking.vision_filter.GetMyContextFromRoot(
                    context)).re_anchors},
    }
    per_sample["_held"] = held
    per_sample["_windows"] = windows
    per_sample["_slipping"] = track.slipping
    return summary, per_sample


def write_outputs(result: TrialResult, out_dir, *, scenario: Scenario
                  ) -> list[Path]:
    """Writes summary.json, timing.json, timeseries.csv, scenario.yaml, pose_errors.png,
    contact_distances.png (when the rectifier fitted), diagram.dot,
    diagram.png (when ``dot`` is installed) and recording.html (when the run
    was recorded) into ``out_dir``; returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def path(name):
        written.append(out / name)
        return out / name

    path("summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    path("timing.json").write_text(json.dumps(result.timing, indent=2) + "\n")
    path("scenario.yaml").write_text(yaml_dump_typed(scenario))
    log, errors = result.log, result.errors
    finger_names = result.handles.finger_names
    extra = {f"{name}_{key}": values
             for name in ("vision", "fused")
             for key, values in errors[name].items()}
    log.write_csv(path("timeseries.csv"), finger_names=finger_names,
                  extra_columns=extra)
    t_placing = result.summary["t_placing"]
    plot_pose_errors(path("pose_errors.png"), time=log.time,
                     vision_errors=errors["vision"],
                     fused_errors=errors["fused"],
                     grasped=log.valid.sum(axis=1) >= 2 if len(log.time) else None,
                     t_place=t_placing)
    if result.tracking_errors is not None:
        e = result.tracking_errors
        plot_tracking_errors(path("tracking_errors.png"), time=log.time,
                             errors={k: e[k] for k in _ESTIMATES},
                             held=e["_held"], disturbances=e["_windows"],
                             slipping=e["_slipping"])
    if log.fits:
        _, fit, fingers = log.fits[0]
        plot_contact_distances(
            path("contact_distances.png"), history=fit.history,
            finger_names=[finger_names[k] for k in fingers],
            tolerance=scenario.rectifier.options.tolerance)
    dot = result.diagram.GetGraphvizString(max_depth=2)
    path("diagram.dot").write_text(dot)
    if shutil.which("dot"):
        subprocess.run(["dot", "-Tpng", str(out / "diagram.dot"), "-o",
                        str(path("diagram.png"))], check=True)
    if result.html is not None:
        path("recording.html").write_text(result.html)
    return written
