"""How well the robot self-filter finds the robot's own pixels in a trial.

Runs a scenario's station (default ``Push``) and, once a second, masks the
robot's pixels in the camera's depth image the way the tracker does
(``vision.self_filter``: the robot's visual model at the encoders' angles
through its own kinematic model and its believed camera pose, registered
on the depth, the registration carried from frame to frame), in the
tracker's window around the object, and scores the mask against the
simulator's label image (used here for scoring only). Beside it, the same
mask without the registration (the believed camera pose taken as it is).

Usage:
    python benchmarks/self_filter.py [--scenario_name Push]
        [--scenario_text YAML] [--json PATH]
"""

import argparse
import json

import numpy as np
from pydrake.systems.analysis import Simulator

from fusion_systems.scenario import load_scenario
from fusion_systems.station import MakeFusionStation, MakeRobotKinematics
from fusion_systems.tracking.tracker import (TrackingModel, fit_table_plane,
                                             prediction_window)
from fusion_systems.vision.camera import CameraIntrinsics
from fusion_systems.vision.self_filter import RobotSurface, robot_pixels


def _score(mask, truth, window):
    inside = np.zeros(truth.shape, bool)
    inside[window] = True
    robot, other = truth & inside, ~truth & inside
    return {"robot_pixels": int(robot.sum()),
            "found": int((mask & robot).sum()),
            "missed": int((robot & ~mask).sum()),
            "others_taken": int((mask & other).sum()),
            "others": int(other.sum())}


def run(scenario_name: str, scenario_text: str = "", *, times=None) -> dict:
    scenario = load_scenario(scenario_name=scenario_name,
                             scenario_text=scenario_text)
    if not scenario.tracking.enabled:
        raise ValueError(f"{scenario_name}: the self-filter runs with "
                         "tracking on (tracking: {enabled: true})")
    diagram, handles = MakeFusionStation(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    camera = scenario.cameras[scenario.vision.camera]
    intrinsics = CameraIntrinsics.from_config(camera)
    kinematics = MakeRobotKinematics(scenario)
    config = scenario.tracking.self_filter
    surface = RobotSurface.of(kinematics.plant, kinematics.scene_graph,
                              kinematics.model, spacing=config.spacing)
    model = TrackingModel.of(handles.vision_model.points_O,
                             handles.vision_model.normals_O)
    plant = handles.hardware.plant
    robot_labels = [int(plant.get_body(b).index())
                    for b in plant.GetBodyIndices(handles.hardware.hand_arm)]
    X_WC = handles.X_WC_believed
    # The object's true pose in the model's frame O places the window.
    X_BO = handles.X_BO
    frames, T, plane = [], None, None
    times = np.arange(1.0, scenario.simulation_duration, 1.0) if times is None else times
    for t in times:
        simulator.AdvanceTo(float(t))
        if diagram.GetOutputPort("controller.done").Eval(context)[0] > 0.5:
            break
        depth = diagram.GetOutputPort(f"{camera.name}.depth_image").Eval(
            context).data[:, :, 0].astype(float)
        label = diagram.GetOutputPort(f"{camera.name}.label_image").Eval(
            context).data[:, :, 0]
        q = diagram.GetOutputPort("hand_arm.measured_state").Eval(
            context)[:kinematics.plant.num_positions()]
        kinematics.plant.SetPositions(kinematics.context, q)
        p_WR, n_WR = surface.in_world(kinematics.plant, kinematics.context)
        plant_context = plant.GetMyContextFromRoot(context)
        X_WO = plant.EvalBodyPoseInWorld(
            plant_context, handles.hardware.object_body) @ X_BO
        window = prediction_window(intrinsics, X_WC, model, X_WO,
                                   scenario.tracking.tracker.margin)
        if plane is None:
            plane = fit_table_plane(depth, intrinsics,
                                    threshold=scenario.tracking.tracker.plane_threshold)
        truth = np.isin(label, robot_labels)
        mask, T, paired = robot_pixels(depth, intrinsics, X_WC, p_WR, n_WR,
                                       window, T_init=T, table_plane_C=plane,
                                       config=config)
        unregistered, _, _ = robot_pixels(depth, intrinsics, X_WC, p_WR, n_WR,
                                          window, register=False, config=config)
        frames.append({
            "time_s": float(t),
            "phase": str(diagram.GetOutputPort("controller.phase").Eval(context)),
            "registered": _score(mask, truth, window),
            "unregistered": _score(unregistered, truth, window),
            "paired": paired,
            "registration_translation_mm": (None if T is None else
                                            float(np.linalg.norm(T[:3, 3]) * 1e3))})
    with_robot = [f for f in frames if f["registered"]["robot_pixels"]]

    def share(key, part, whole):
        return [f[key][part] / max(f[key][whole], 1) for f in with_robot]

    return {"scenario": scenario_name, "frames": frames,
            "frames_with_robot": len(with_robot),
            "found_share_min": {k: min(share(k, "found", "robot_pixels"), default=None)
                                for k in ("registered", "unregistered")},
            "found_share_median": {
                k: float(np.median(share(k, "found", "robot_pixels")))
                if with_robot else None for k in ("registered", "unregistered")},
            "others_taken_share_max": {
                k: max(share(k, "others_taken", "others"), default=None)
                for k in ("registered", "unregistered")}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario_name", default="Push")
    parser.add_argument("--scenario_text", default="")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    result = run(args.scenario_name, args.scenario_text)
    print(f"{'t (s)':>6} {'phase':>10} {'robot px':>9} {'found':>6} "
          f"{'taken':>6} {'found unreg.':>13}")
    for f in result["frames"]:
        r, u = f["registered"], f["unregistered"]
        print(f"{f['time_s']:6.1f} {f['phase']:>10} {r['robot_pixels']:9d} "
              f"{r['found']:6d} {r['others_taken']:6d} {u['found']:13d}")
    print(json.dumps({k: v for k, v in result.items() if k != "frames"}))
    if args.json:
        with open(args.json, "w") as out:
            json.dump(result, out, indent=2)


if __name__ == "__main__":
    main()
