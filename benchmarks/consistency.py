"""Whether the estimators' covariances cover their errors (NEES).

A covariance is what a user fuses an estimate with, and what the filter
gates measurements by, so an estimator whose errors lie far outside it
claims more than it knows. This runs a scenario and scores, against the
simulator's true pose (for scoring only), every estimate each stream
published with the covariance it published beside it:

- ``vision``: each successful recognition of the vision estimator, its
  ``X_WO`` through the believed camera pose with its ``covariance``
  (registration and camera calibration);
- with tracking on, ``recognised_frames`` and ``tracked_frames``: the
  vision tracker's frames that started from a new recognition and from
  the filter's estimate, with the covariance the filter takes them with
  (the tracker's registration covariance, the filter's vision floor and
  the camera calibration's, ``vision.uncertainty.calibration_covariance``);
- with tracking on, ``fused_filter`` and ``vision_only_filter``: every tick
  of each tracking filter that changed its belief, in W (while the object
  is held, its covariance on X_PO plus the palm pose's: the filter's own
  ``palm_sigma``, or with ``palm_error_state`` its palm state's) and,
  while held, ``..._in_palm``: its X_PO against the
  object's true pose in the true palm frame, with its X_PO covariance.

For each stream: ``metrics.covariance_consistency`` (median NEES and the
share inside the 99 % ellipsoid, whole and for the rotation and the
translation), and on a model with an axis of revolution
(``pose_fitting.symmetry``, the 330 ml can) the turn about it: the median
of its error and of its claimed standard deviation, and the share of
samples within the turn's own 99 % interval; and how long its
translation errors last (``metrics.error_correlation_time``, the
``tracking.vision_correlation_s`` a user sets from the vision streams').

Usage:
    python benchmarks/consistency.py [--scenario_name Push]
        [--scenario_text YAML] [--until SECONDS] [--json PATH]
"""

import numpy as np
from pydrake.systems.framework import EventStatus
from scipy.stats import chi2

from fusion_systems import hand
from fusion_systems.cli.arguments import report, scenario_benchmark
from fusion_systems.metrics import (CONSISTENCY_LEVEL, covariance_consistency,
                                    error_correlation_time)
from fusion_systems.pose_fitting.model_index import model_index
from fusion_systems.pose_fitting.prior import pose_error, turn_coordinate
from fusion_systems.pose_fitting.symmetry import model_revolution_twist
from fusion_systems.station import MakeFusionStation
from fusion_systems.trial import MakeSimulator
from fusion_systems.tracking.filter import adjoint
from fusion_systems.vision.uncertainty import calibration_covariance


def _diagonal(sigma_rad: float, sigma_m: float) -> np.ndarray:
    return np.diag([sigma_rad ** 2] * 3 + [sigma_m ** 2] * 3)


class _Recorder:
    """Collects (stream, error, covariance) samples during a simulation."""

    def __init__(self, scenario, handles, context):
        self.samples = {}
        self._handles = handles
        self._plant_context = handles.plant.GetMyContextFromRoot(context)
        self._vision_context = handles.vision.GetMyContextFromRoot(context)
        self._palm = handles.plant.GetBodyByName(hand.PALM_BODY,
                                                 handles.hardware.hand_arm)
        vision = scenario.vision
        self._calibration = (vision.calibration_sigma_m,
                             vision.calibration_sigma_rad)
        config = scenario.tracking
        self._floor = _diagonal(config.vision_floor_sigma_rad,
                                config.vision_floor_sigma_m)
        self._palm_covariance = _diagonal(config.palm_sigma_rad,
                                          config.palm_sigma_m)
        self._last = {}
        tracking = handles.tracking
        self._filters = [] if tracking is None else [
            ("fused_filter", tracking.filter),
            ("vision_only_filter", tracking.vision_filter)]
        self._trackers = [] if tracking is None else [
            (tracking.tracker, tracking.tracker.GetMyContextFromRoot(context))]
        self._filter_contexts = {
            name: system.GetMyContextFromRoot(context)
            for name, system in self._filters}

    def _add(self, stream, X_est, X_true, covariance):
        errors, covariances, times = self.samples.setdefault(stream,
                                                             ([], [], []))
        errors.append(pose_error(X_est, X_true))
        covariances.append(np.asarray(covariance, float))
        times.append(self._time)

    def _changed(self, key, value) -> bool:
        if self._last.get(key) is value:
            return False
        self._last[key] = value
        return True

    def __call__(self, root_context):
        self._time = root_context.get_time()
        h = self._handles
        X_WB = h.plant.EvalBodyPoseInWorld(self._plant_context, h.object_body)
        X_WO_true = X_WB @ h.X_BO
        result = h.vision.get_result_output_port().Eval(self._vision_context)
        if self._changed("vision", result) and result.success:
            self._add("vision", result.X_WO, X_WO_true,
                      h.vision.get_covariance_output_port().Eval(
                          self._vision_context))
        for tracker, context in self._trackers:
            state = tracker.tracker_state(context)
            if self._changed("tracker", state) and state.valid:
                X_CO = h.X_WC_believed.inverse() @ state.X_WO
                covariance = (state.covariance + self._floor
                              + calibration_covariance(X_CO, *self._calibration))
                stream = ("recognised_frames" if state.recognised
                          else "tracked_frames")
                self._add(stream, state.X_WO, X_WO_true, covariance)
        X_WP_true = h.plant.EvalBodyPoseInWorld(self._plant_context, self._palm)
        for name, system in self._filters:
            memory = system.memory(self._filter_contexts[name])
            belief = memory.belief
            if not self._changed(name, memory) or belief.X_FO is None:
                continue
            covariance = belief.pose_covariance
            if belief.frame == "P":
                self._add(f"{name}_in_palm", belief.X_FO,
                          X_WP_true.inverse() @ X_WO_true, covariance)
                A = adjoint(belief.X_FO.inverse())
                if len(belief.covariance) == 18:
                    # The palm state's own (posterior) covariance and its
                    # correlation with the pose: xi_W = xi + Ad(X_OP) eps.
                    T = np.hstack([np.eye(6), np.zeros((6, 6)), A])
                    covariance = T @ belief.covariance @ T.T
                else:
                    covariance = covariance + A @ self._palm_covariance @ A.T
            self._add(name, memory.X_WO, X_WO_true, covariance)
        return EventStatus.Succeeded()


def record(scenario, until: float | None = None):
    """A run of ``scenario`` up to ``until`` simulated seconds (default:
    its duration): ({stream: ((K, 6) errors, (K, 6, 6) covariances, (K,)
    times)}, the vision model's twist of revolution or None)."""
    diagram, handles = MakeFusionStation(scenario)
    simulator = MakeSimulator(diagram, scenario)
    context = simulator.get_mutable_context()
    recorder = _Recorder(scenario, handles, context)
    simulator.set_monitor(recorder)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.simulation_duration if until is None
                        else until)
    model = handles.vision_model
    twist = model_revolution_twist(model_index(model.points_O,
                                               model.normals_O))
    samples = {stream: tuple(map(np.array, columns))
               for stream, columns in recorder.samples.items()}
    return samples, twist


def turn_consistency(errors: np.ndarray, covariances: np.ndarray,
                     twist: np.ndarray) -> dict:
    """The turn about the axis of revolution of ``twist`` (u = [a; c x a],
    its coordinate a.w / |a|^2 of an error [w; v]): the median of its
    absolute error and of its standard deviation (deg), and the share of
    samples within the turn's 99 % interval."""
    u = turn_coordinate(twist)
    turn = errors @ u
    variance = np.einsum("i,tij,j->t", u, covariances, u)
    return {"median_abs_error_deg": round(float(np.degrees(
                np.median(np.abs(turn)))), 2),
            "median_sigma_deg": round(float(np.degrees(
                np.median(np.sqrt(variance)))), 2),
            "within_99_percent": round(float(np.mean(
                turn ** 2 / variance <= chi2.ppf(CONSISTENCY_LEVEL, 1))), 3)}


def summarise(samples: dict, twist) -> dict:
    """Each stream's consistency (see the module doc)."""
    out = {}
    for stream, (errors, covariances, times) in samples.items():
        scores = covariance_consistency(errors, covariances)
        if scores is None:
            continue
        correlation = error_correlation_time(errors, times)
        scores["correlation_s"] = (None if correlation is None
                                   else round(correlation, 3))
        if twist is not None:
            finite = (np.isfinite(errors).all(axis=1)
                      & np.isfinite(covariances).all(axis=(1, 2)))
            scores["turn_about_axis"] = turn_consistency(
                errors[finite], covariances[finite], twist)
        out[stream] = scores
    return out


def _cell_s(seconds) -> str:
    return "longer than the run" if seconds is None else f"{seconds:g} s"


def _table(summary: dict) -> str:
    lines = ["| stream | samples | median NEES (consistent 5.35) | within 99 % "
             "| rotation: median NEES, within | translation: median NEES, "
             "within | turn about the axis: median error, sigma, within "
             "| translation error's correlation time |",
             "|---|---|---|---|---|---|---|---|"]
    for stream, s in summary.items():
        turn = s.get("turn_about_axis")
        lines.append(
            f"| {stream} | {s['samples']} | {s['median_nees']:.3g} | "
            f"{s['within_99_percent']:.0%} | {s['rotation']['median_nees']:.3g}, "
            f"{s['rotation']['within_99_percent']:.0%} | "
            f"{s['translation']['median_nees']:.3g}, "
            f"{s['translation']['within_99_percent']:.0%} | "
            + ("" if turn is None else
               f"{turn['median_abs_error_deg']}°, {turn['median_sigma_deg']}°, "
               f"{turn['within_99_percent']:.0%}")
            + f" | {_cell_s(s['correlation_s'])} |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    _, args, scenario = scenario_benchmark(
        __doc__.split("\n\n")[0], "write the summary here", argv)
    summary = {"scenario_name": args.scenario_name,
               "scenario_text": args.scenario_text,
               "vision_model": scenario.vision.model.source,
               "streams": summarise(*record(scenario, args.until))}
    report(_table(summary["streams"]), summary, args.json)
    return summary


if __name__ == "__main__":
    main()
