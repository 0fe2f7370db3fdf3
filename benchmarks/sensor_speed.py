"""Cost of the FingertipForceSensors update in a realistic closed loop.

The hand-arm (four F/T fingertips) holds its home pose beside the can on the
table, a discrete 1 ms plant; the sensors sample at 1 kHz (Nano17 noise) from
the plant's reaction forces, body poses, accelerations and velocities.
Prints the time per sample, both in isolation (the periodic update called
repeatedly on the simulated context, inputs cached) and in the loop (the
extra wall time with the sensors, per sample: this includes evaluating the
plant's output ports and cold caches after each plant step), and the wall
time per simulated second with and without the sensors. Each simulation is
timed ``--trials`` times and the fastest kept (the machine is shared).

Usage:
    python benchmarks/sensor_speed.py [--tiny] [--sim-time S] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from fusion_systems import hand, objects
from fusion_systems.contact_sensing import FingertipSensorConfig
from fusion_systems.systems.fingertip_sensors import (ConnectFingertipSensors,
                                                       FingertipForceSensors)

TIME_STEP = 1e-3


def build(*, with_sensor: bool):
    """The hand-arm, table and can, the hand-arm's desired state exported
    as the diagram's input 0; the sensors if ``with_sensor``.

    Returns:
        (diagram, plant, sensors or None, the desired state to hold).
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, TIME_STEP)
    model = hand.AddHandArm(plant)
    objects.AddTable(plant)
    can = objects.AddObject(plant, "can")
    plant.Finalize()
    plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName(objects.OBJECT_BODY_NAME, can),
                                         RigidTransform([0.5, 0.0, 0.0005]))
    q = hand.positions_vector(plant, model, hand.HOME_POSITIONS)
    for name, angle in hand.HOME_POSITIONS.items():
        plant.GetJointByName(name, model).set_default_angle(angle)
    builder.ExportInput(plant.get_desired_state_input_port(model), "desired_state")
    sensors = None
    if with_sensor:
        sensors = builder.AddSystem(FingertipForceSensors(
            plant, hand.fingertip_infos(), config=FingertipSensorConfig(), model_instance=model))
        ConnectFingertipSensors(builder, plant, sensors)
    return builder.Build(), plant, sensors, np.r_[q, 0 * q]


def wall_per_sim_second(with_sensor: bool, sim_time: float, trials: int):
    """The fastest of ``trials`` runs of ``sim_time`` simulated seconds.

    Returns:
        (wall s per simulated s, sensors or None, the last root context).
    """
    diagram, plant, sensors, x_desired = build(with_sensor=with_sensor)
    best = np.inf
    for _ in range(trials):
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.get_input_port(0).FixValue(context, x_desired)
        simulator.AdvanceTo(0.01)  # warm-up: first-step allocations
        start = time.perf_counter()
        simulator.AdvanceTo(0.01 + sim_time)
        best = min(best, (time.perf_counter() - start) / sim_time)
    return best, sensors, context


def ms_per_sample(sensors, context, repeats: int) -> float:
    """The periodic update's time on the simulated context (best of 5)."""
    sensor_context = sensors.GetMyContextFromRoot(context)
    state = sensor_context.get_discrete_state().Clone()
    # The update's callback, as the simulator calls it (pydrake does not
    # bind the event dispatch; its own cost is ~0.01 ms).
    sensors._sample(sensor_context, state)  # warm caches
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            sensors._sample(sensor_context, state)
        best = min(best, (time.perf_counter() - start) / repeats)
    return best * 1e3


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="0.02 s, one trial, few repeats")
    parser.add_argument("--sim-time", type=float, default=0.2, help="simulated seconds")
    parser.add_argument("--trials", type=int, default=3, help="timed runs per variant")
    parser.add_argument("--repeats", type=int, default=500, help="samples per timing")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    sim_time, trials, repeats = ((0.02, 1, 20) if args.tiny
                                 else (args.sim_time, args.trials, args.repeats))

    without, _, _ = wall_per_sim_second(False, sim_time, trials)
    with_, sensors, context = wall_per_sim_second(True, sim_time, trials)
    isolated = ms_per_sample(sensors, context, repeats)
    in_loop = (with_ - without) * sensors.config.period * 1e3
    results = {"ms_per_sample": {"isolated": isolated, "in_loop": in_loop},
               "sample_period_ms": sensors.config.period * 1e3,
               "wall_s_per_sim_s": {"plant_only": without, "with_sensors": with_},
               "sim_time": sim_time, "trials": trials, "fingertips": len(sensors.fingertips)}
    rows = (("ms per sample, isolated", f"{isolated:.4f}"),
            ("ms per sample, in the loop", f"{in_loop:.4f}"),
            ("wall s / sim s, plant only", f"{without:.3f}"),
            ("wall s / sim s, + sensors", f"{with_:.3f}"))
    for label, value in rows:
        print(f"{label:30s}{value:>10s}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
