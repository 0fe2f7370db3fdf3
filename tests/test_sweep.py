"""Durable sweeps: atomic lines, resume, failed runs, a killed worker.

Most tests inject a tiny fake trial function, so they take seconds; the
function is shipped to the workers by value (cloudpickle), as the workers
cannot import this test module.
"""

import json
import os
import signal
import sys
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from dask.distributed import Client, LocalCluster

from fusion_systems.sweep import (CONFIG_FILE, SUMMARY_FILE, TRIALS_FILE,
                                  SweepConfig, append_trial,
                                  per_object_summary, read_trials, run_key,
                                  run_sweep, sweep_summary, trial_scenario)

cloudpickle.register_pickle_by_value(sys.modules[__name__])


def fake_trial(scenario_file, scenario_name, scenario_text, seed, fused,
               object_name=None):
    """A run that succeeds fused, fails vision only, in no time."""
    record = {"scenario": scenario_name, "seed": seed, "success": fused,
              "rectifier": {"enabled": fused},
              "fused_error": {"add_s_mm": 1.0 + seed},
              "vision_error": {"add_s_mm": 10.0 + seed}, "pid": os.getpid()}
    if object_name is not None:
        record["object"] = object_name
    return record


def raising_trial(scenario_file, scenario_name, scenario_text, seed, fused,
                  object_name=None):
    if seed == 1:
        raise RuntimeError(f"seed {seed} exploded")
    return fake_trial(scenario_file, scenario_name, scenario_text, seed, fused,
                      object_name)


def make_killing_trial(marker: Path):
    def killing_trial(scenario_file, scenario_name, scenario_text, seed,
                      fused, object_name=None):
        """The first attempt of (1, fused) kills its worker, as kill -9."""
        if seed == 1 and fused and not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return fake_trial(scenario_file, scenario_name, scenario_text, seed,
                          fused)
    return killing_trial


@pytest.fixture
def threads_client():
    with Client(processes=False, n_workers=1, threads_per_worker=2,
                dashboard_address=":0") as client:
        yield client


def interrupt_after(count: int, written: list):
    """An on_run callback that keeps each record in ``written`` and, as a
    Ctrl-C landing in the client, interrupts after ``count`` runs."""
    def on_run(record):
        written.append(record)
        if len(written) == count:
            raise KeyboardInterrupt
    return on_run


def _keys(path):
    return sorted(run_key(t) for t in read_trials(path))


def test_each_run_is_one_line_and_the_summary_comes_from_them(
        tmp_path, threads_client):
    summary = run_sweep(tmp_path, SweepConfig(trials=3), client=threads_client,
                        trial_function=fake_trial)
    lines = (tmp_path / TRIALS_FILE).read_text().splitlines()
    assert len(lines) == 6 and all(json.loads(line) for line in lines)
    assert summary["n_trials"] == 3 and summary["n_runs"] == 6
    assert summary["success_rate_fused"] == 1.0
    assert summary["success_rate_vision_only"] == 0.0
    assert summary["median_fused_add_s_mm"] == 2.0
    assert [run_key(t) for t in summary["trials"]] == \
        SweepConfig(trials=3).runs()
    assert json.loads((tmp_path / SUMMARY_FILE).read_text()) == summary
    config = json.loads((tmp_path / CONFIG_FILE).read_text())
    assert config["trials"] == 3 and config["scenario_name"] == "Sweep"


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(
        tmp_path, threads_client):
    summary = run_sweep(tmp_path, SweepConfig(trials=3), client=threads_client,
                        trial_function=raising_trial)
    assert summary["n_runs"] == 6 and summary["n_errors"] == 2
    failed = [t for t in summary["trials"] if "error" in t]
    assert {run_key(t) for t in failed} == {(1, True), (1, False)}
    assert all("seed 1 exploded" in t["error"] and not t["success"]
               for t in failed)


def test_a_torn_last_line_is_ignored_and_trimmed(tmp_path, threads_client):
    config = SweepConfig(trials=2)
    run_sweep(tmp_path, config, client=threads_client,
              trial_function=fake_trial)
    path = tmp_path / TRIALS_FILE
    lines = path.read_text().splitlines(keepends=True)
    # The last write cut off mid-line, as a crash leaves it.
    path.write_text("".join(lines[:2]) + lines[2][:15])
    assert len(read_trials(path)) == 2
    run_sweep(tmp_path, client=threads_client, resume=True,
              trial_function=fake_trial)
    assert _keys(path) == sorted(config.runs())
    assert len(path.read_text().splitlines()) == 4


def test_resume_runs_only_the_missing_runs(tmp_path, threads_client):
    config = SweepConfig(trials=4)
    written = []
    with pytest.raises(KeyboardInterrupt):
        run_sweep(tmp_path, config, client=threads_client,
                  trial_function=fake_trial,
                  on_run=interrupt_after(3, written))
    path = tmp_path / TRIALS_FILE
    before = read_trials(path)
    assert before == written
    summary = run_sweep(tmp_path, client=threads_client, resume=True,
                        trial_function=fake_trial)
    # The runs written before the interrupt are kept, not run again.
    assert read_trials(path)[:3] == before
    assert _keys(path) == sorted(config.runs())
    assert len(path.read_text().splitlines()) == 8
    assert summary["n_runs"] == 8


def test_a_stopped_sweep_is_tabled_from_its_finished_seeds(tmp_path,
                                                           threads_client):
    """benchmarks/results_tables.py tables a sweep stopped before its end
    from the seeds with both runs written, and says how many those are."""
    from conftest import load_module
    from fusion_systems.paths import PROJECT_ROOT

    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    written = []
    with pytest.raises(KeyboardInterrupt):
        run_sweep(tmp_path, SweepConfig(trials=4), client=threads_client,
                  trial_function=fake_trial,
                  on_run=interrupt_after(3, written))
    assert not (tmp_path / SUMMARY_FILE).exists()
    keys = {run_key(r) for r in written}
    done = {s for s, _ in keys if {(s, True), (s, False)} <= keys}
    record, note = tables.sweep_record(tmp_path)
    assert note == f"unfinished: {len(done)} of its 4 seeds"
    assert record["n_trials"] == len(done)
    assert {int(r["seed"]) for r in record["trials"]} == done


def test_a_killed_worker_s_run_is_retried_and_counted_once(tmp_path):
    marker = tmp_path / "killed"
    out = tmp_path / "sweep"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        summary = run_sweep(out, SweepConfig(trials=3), client=client,
                            trial_function=make_killing_trial(marker))
    assert marker.exists()  # a worker did die
    assert summary["n_errors"] == 0
    assert _keys(out / TRIALS_FILE) == sorted(SweepConfig(trials=3).runs())
    assert len((out / TRIALS_FILE).read_text().splitlines()) == 6
    retried = next(t for t in summary["trials"] if run_key(t) == (1, True))
    assert retried["pid"] != int(marker.read_text())


def test_read_trials_keeps_the_first_of_a_duplicate(tmp_path):
    path = tmp_path / TRIALS_FILE
    for value in (1, 2):
        append_trial(path, {"seed": 0, "rectifier": {"enabled": True},
                            "value": value})
    assert [t["value"] for t in read_trials(path)] == [1]


def test_a_broken_middle_line_is_an_error(tmp_path):
    path = tmp_path / TRIALS_FILE
    path.write_text('{"seed": 0, "rectifier": {"enabled": true}}\nnot json\n')
    with pytest.raises(ValueError, match=f"{TRIALS_FILE}:2"):
        read_trials(path)


def test_a_sweep_does_not_overwrite_another(tmp_path, threads_client):
    run_sweep(tmp_path, SweepConfig(trials=1), client=threads_client,
              trial_function=fake_trial)
    with pytest.raises(FileExistsError, match="--resume"):
        run_sweep(tmp_path, SweepConfig(trials=1), client=threads_client,
                  trial_function=fake_trial)


def test_resume_refuses_a_changed_scenario_file(tmp_path, threads_client):
    scenarios = tmp_path / "my.scenarios.yaml"
    scenarios.write_text("Sweep: {}\n")
    out = tmp_path / "sweep"
    run_sweep(out, SweepConfig(scenario_file=str(scenarios), trials=1),
              client=threads_client, trial_function=fake_trial)
    scenarios.write_text("Sweep: {random_seed: 3}\n")
    with pytest.raises(ValueError, match="changed"):
        run_sweep(out, client=threads_client, resume=True,
                  trial_function=fake_trial)


def test_bad_config_values_are_refused():
    with pytest.raises(ValueError, match="trials"):
        SweepConfig(trials=0)
    with pytest.raises(ValueError, match="first_seed"):
        SweepConfig(first_seed=-1)


def test_a_run_s_process_reports_its_error_and_memory():
    from fusion_systems.sweep import trial_job

    record = trial_job(None, "NoSuchScenario", "", 3, False)
    assert run_key(record) == (3, False) and not record["success"]
    assert "NoSuchScenario" in record["error"]
    assert record["worker"]["pid"] == os.getpid()
    assert record["worker"]["run_peak_rss_mb"] > 0


def _held(seed, fused, success, name, fused_hold, vision_hold):
    """A trial record with errors over the hold: (translation mm, rotation
    deg) of the fused and the vision estimate."""
    def hold(errors):
        return {"median_translation_mm": errors[0],
                "median_rotation_deg": errors[1]}
    return {"seed": seed, "success": success, "object": name,
            "rectifier": {"enabled": fused},
            "hold": {"fused": hold(fused_hold), "vision": hold(vision_hold)}}


def test_per_object_summary_groups_by_object():
    trials = [
        # The box: fusion better in translation, worse in rotation once by
        # more than a degree (seed 2), once by less (seed 0).
        _held(0, True, True, "box", (2.0, 3.5), (10.0, 3.0)),
        _held(0, False, False, "box", (11.0, 3.0), (11.0, 3.0)),
        _held(2, True, False, "box", (4.0, 6.0), (12.0, 4.0)),
        _held(2, False, False, "box", (12.0, 4.0), (12.0, 4.0)),
        _held(1, True, True, "can", (1.0, 1.0), (9.0, 2.0)),
        _held(1, False, True, "can", (9.0, 2.0), (9.0, 2.0)),
        # A run that raised holds nothing, but counts as a failed trial.
        {"seed": 3, "success": False, "object": "can",
         "rectifier": {"enabled": True}, "error": "RuntimeError()"},
    ]
    per_object = per_object_summary(trials)
    assert set(per_object) == {"box", "can"}
    box, can = per_object["box"], per_object["can"]
    assert box == {"trials": 2, "success_rate_fused": 0.5,
                   "success_rate_vision_only": 0.0,
                   "median_fused_translation_mm": 3.0,
                   "median_fused_rotation_deg": 4.75,
                   "median_vision_translation_mm": 11.0,
                   "median_vision_rotation_deg": 3.5,
                   "rotation_worse_rate": 0.5}
    assert can["trials"] == 2 and can["success_rate_fused"] == 0.5
    assert can["rotation_worse_rate"] == 0.0
    assert sweep_summary(trials)["per_object"] == per_object


def test_the_seeds_take_the_objects_round_robin(tmp_path, threads_client):
    config = SweepConfig(trials=5, first_seed=1, objects=["can", "box"])
    summary = run_sweep(tmp_path, config, client=threads_client,
                        trial_function=fake_trial)
    objects = {t["seed"]: t["object"] for t in summary["trials"]}
    assert objects == {1: "box", 2: "can", 3: "box", 4: "can", 5: "box"}
    assert summary["per_object"]["box"]["trials"] == 3
    assert json.loads((tmp_path / CONFIG_FILE).read_text())["objects"] == [
        "can", "box"]


def test_resume_keeps_the_objects_recorded(tmp_path, threads_client):
    run_sweep(tmp_path, SweepConfig(trials=1, objects=["box", "can"]),
              client=threads_client, trial_function=fake_trial)
    config = json.loads((tmp_path / CONFIG_FILE).read_text())
    config["trials"] = 2  # as if the sweep had been cut short after seed 0
    (tmp_path / CONFIG_FILE).write_text(json.dumps(config))
    summary = run_sweep(tmp_path, client=threads_client, resume=True,
                        trial_function=fake_trial)
    assert {t["seed"]: t["object"] for t in summary["trials"]} == {
        0: "box", 1: "can"}


def test_a_sweep_recorded_before_objects_resumes_on_its_scenario_s(
        tmp_path, threads_client):
    config = {"scenario_file": None, "scenario_name": "Sweep",
              "scenario_text": "", "trials": 2, "first_seed": 0,
              "scenario_file_sha256": None}
    (tmp_path / CONFIG_FILE).write_text(json.dumps(config))
    summary = run_sweep(tmp_path, client=threads_client, resume=True,
                        trial_function=fake_trial)
    assert summary["n_runs"] == 4
    assert all("object" not in t for t in summary["trials"])
    assert list(summary["per_object"]) == ["unrecorded"]


def test_a_trial_s_scenario_grasps_its_object_at_its_heading():
    box = trial_scenario(None, "Sweep", "", 3, False, "003_cracker_box")
    assert box.object.name == box.controller.object_name == "003_cracker_box"
    assert box.random_seed == 3 and not box.rectifier.enabled
    # The box's 72 mm side across the pinch, its acquisition turned alike.
    np.testing.assert_allclose(box.object.X_WO.rotation.value.deg.min,
                               [0, 0, 60])
    np.testing.assert_allclose(
        box.vision.model.X_WO_acquisition.rotation.value.deg, [0, 0, 110])
    assert trial_scenario(None, "Sweep", "", 0, True).object.name == "can"


def test_the_per_object_table_has_a_row_per_object(tmp_path, threads_client,
                                                   capsys):
    """benchmarks/results_tables.py tables results/sweep_objects per object."""
    from conftest import load_module
    from fusion_systems.paths import PROJECT_ROOT

    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    run_sweep(tmp_path / "sweep_objects",
              SweepConfig(trials=4, objects=["box", "can"]),
              client=threads_client, trial_function=fake_trial)
    tables.per_object_table(tmp_path)
    rows = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith(("| box", "| can"))]
    # Two seeds each; fake runs succeed fused and fail vision only.
    assert rows == [f"| {name} | 2 | 100 % | 0 % | – / – | – / – | – |"
                    for name in ("box", "can")]


def test_a_comparison_table_sets_two_sweeps_side_by_side_on_their_common_seeds(
        tmp_path, threads_client, capsys):
    """benchmarks/results_tables.py sets a second setting's sweep (here
    results/sweep_objects_probe) beside results/sweep_objects, on the seeds
    both hold, per object and over all of them."""
    from conftest import load_module
    from fusion_systems.paths import PROJECT_ROOT

    tables = load_module(PROJECT_ROOT / "benchmarks" / "results_tables.py",
                         "results_tables")
    for name, trials in (("sweep_objects", 4), ("sweep_objects_probe", 2)):
        run_sweep(tmp_path / name, SweepConfig(trials=trials, objects=["box", "can"]),
                  client=threads_client, trial_function=fake_trial)
    tables.comparison_table(tmp_path, "sweep_objects_probe", "Active touch")
    out = capsys.readouterr().out
    assert "Active touch: seeds 0-1" in out
    rows = [line for line in out.splitlines()
            if line.startswith(("| box", "| can", "| all"))]
    assert rows == [f"| {name} | {n} | 100 % / 100 % | 0 % / 0 % | – / – | – / – | – / – |"
                    for name, n in (("box", 1), ("can", 1), ("all", 2))]
