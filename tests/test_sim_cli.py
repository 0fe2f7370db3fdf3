"""`fusion-sim run` and `fusion-sim sweep` end to end, at short durations."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fusion_systems.cli.sim import main
from fusion_systems.paths import PROJECT_ROOT
from fusion_systems.sweep import sweep_summary

SUMMARY_KEYS = {"scenario", "seed", "success", "placement_error_mm",
                "vision_error", "fused_error", "mean_contact_distance_mm",
                "rectifier", "sim_seconds", "vision_model", "hold",
                "hold_in_palm", "vision_status", "vision_first_estimate_s",
                "vision_model_error"}
TIMING_KEYS = {"wall_seconds", "cpu_seconds", "real_time_factor",
               "build_seconds", "rectifier_median_time_ms"}
ERROR_KEYS = {"translation_mm", "rotation_deg", "add_mm", "add_s_mm"}


def test_run_writes_results(tmp_path, capsys):
    out = tmp_path / "run"
    # Ideal: its reference-view model is recognised in the first frame.
    assert main(["run", "--out", str(out), "--duration", "0.3",
                 "--scenario_name", "Ideal",
                 "--scenario_text", "{random_seed: 2}"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert set(json.loads((out / "timing.json").read_text())) == TIMING_KEYS
    assert summary["scenario"] == "Ideal" and summary["seed"] == 2
    assert summary["sim_seconds"] == pytest.approx(0.3)
    assert summary["vision_status"] == "ok"
    # Recognised in the first camera frame (10 Hz).
    assert summary["vision_first_estimate_s"] <= 0.1
    # Not grasped yet: the fused estimate is the vision estimate, which the
    # 3 cm calibration error spoils.
    assert set(summary["vision_error"]) == ERROR_KEYS
    assert summary["fused_error"] == summary["vision_error"]
    assert summary["vision_error"]["translation_mm"] > 10
    assert summary["success"] is False
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert rows[0].startswith("time,true_x")
    assert len(rows) == 1 + 31
    for name in ("pose_errors.png", "diagram.dot", "diagram.png",
                 "recording.html", "scenario.yaml"):
        assert (out / name).stat().st_size > 0, name
    assert "rectifier" in (out / "diagram.dot").read_text()
    assert '"success": false' in capsys.readouterr().out


def test_a_run_that_never_recognises_says_why(tmp_path):
    out = tmp_path / "run"
    # More matches than the image has features: recognition must fail.
    assert main(["run", "--out", str(out), "--duration", "0.3",
                 "--scenario_name", "Ideal", "--scenario_text",
                 "{vision: {recognition: {min_matches: 100000}}}"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["vision_status"] == "no features"
    assert summary["vision_first_estimate_s"] is None
    assert summary["vision_error"] is None
    assert summary["controller_status"] == "waiting for a valid object estimate"


def _error_line(capsys) -> str:
    """The one stderr line of a refused command."""
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("fusion-sim: error: ")
    return lines[0]


def test_run_rejects_a_bad_scenario(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path),
                 "--scenario_text", "{object: {colour: red}}"]) == 2
    assert "colour" in _error_line(capsys)


def test_an_unknown_scenario_name_is_one_line(tmp_path, capsys):
    for command in (["run"], ["sweep", "--trials", "1"]):
        assert main(command + ["--out", str(tmp_path / "out"),
                               "--scenario_name", "Defualt"]) == 2
        line = _error_line(capsys)
        assert "'Defualt'" in line and "Default" in line
    assert not (tmp_path / "out").exists()


def test_a_yaml_syntax_error_names_the_file_and_line(tmp_path, capsys):
    scenarios = tmp_path / "bad.scenarios.yaml"
    scenarios.write_text("Mine:\n  random_seed: [1\n")
    assert main(["run", "--out", str(tmp_path / "out"), "--scenario_file",
                 str(scenarios), "--scenario_name", "Mine"]) == 2
    line = _error_line(capsys)
    assert f"YAML syntax error in {scenarios}, line 3" in line
    assert "from line 2, column 16" in line
    assert main(["run", "--out", str(tmp_path / "out"),
                 "--scenario_text", "{random_seed: [1"]) == 2
    assert "YAML syntax error in --scenario_text, line 1, column 17" in \
        _error_line(capsys)


def test_an_unwritable_out_fails_before_running(tmp_path, capsys):
    # A file where a directory should be (root may write anywhere else).
    blocker = tmp_path / "results"
    blocker.write_text("keep me\n")
    for command in (["run"], ["sweep", "--trials", "1"]):
        assert main(command + ["--out", str(blocker / "default")]) == 2
        assert f"--out {blocker / 'default'} is not a writable directory" in \
            _error_line(capsys)
    assert blocker.read_text() == "keep me\n"


def _cli(*args) -> subprocess.Popen:
    """fusion-sim in a child that takes SIGINT as Ctrl-C (a shell's
    background job would otherwise ignore it)."""
    start = ("import runpy, signal; "
             "signal.signal(signal.SIGINT, signal.default_int_handler); "
             "runpy.run_module('fusion_systems.cli.sim', run_name='__main__')")
    return subprocess.Popen(
        [sys.executable, "-c", start, *args],
        cwd=PROJECT_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT)})


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_sigint_during_a_run_is_one_line_and_status_130(tmp_path, signum):
    out = tmp_path / "run"
    process = _cli("run", "--out", str(out), "--duration", "20")
    try:
        while not process.stderr.readline().startswith("running Default"):
            assert process.poll() is None
        time.sleep(2.0)  # into the simulation
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130
    # Drake's INFO lines aside, one line, and no traceback.
    assert err.strip().splitlines()[-1] == (
        f"fusion-sim: error: interrupted: the run was cut short; nothing "
        f"written to {out}")
    assert "Traceback" not in err


def test_an_interrupted_sweep_keeps_its_runs_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    process = _cli("sweep", "--trials", "2", "--out", str(out),
                   "--scenario_text", "{simulation_duration: 0.2}")
    trials = out / "trials.jsonl"
    try:
        deadline = time.monotonic() + 240
        while not (trials.exists() and trials.read_text().count("\n") >= 1):
            assert time.monotonic() < deadline and process.poll() is None
            time.sleep(0.2)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, err
    assert "continue with: fusion-sim sweep --resume" in err.splitlines()[-1]
    assert "Traceback" not in err
    kept = trials.read_text().splitlines()
    assert 1 <= len(kept) < 4
    assert main(["sweep", "--resume", str(out)]) == 0
    lines = trials.read_text().splitlines()
    assert lines[:len(kept)] == kept
    record = json.loads((out / "sweep.json").read_text())
    assert sorted((t["seed"], t["rectifier"]["enabled"])
                  for t in record["trials"]) == sorted(
        (seed, fused) for seed in range(2) for fused in (True, False))
    assert len(lines) == 4 and record["n_errors"] == 0


def test_sweep_rejects_unknown_objects(tmp_path, capsys):
    assert main(["sweep", "--trials", "1", "--out", str(tmp_path / "out"),
                 "--objects", "can,teapot"]) == 2
    assert "--objects must be" in _error_line(capsys)


def test_resume_refuses_other_settings(tmp_path, capsys):
    assert main(["sweep", "--resume", str(tmp_path), "--trials", "3"]) == 2
    assert "drop ['--trials']" in _error_line(capsys)
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "not a sweep directory" in _error_line(capsys)


def test_sweep_summary_rates_and_medians():
    def trial(seed, fused, success, vision_mm, fused_mm):
        return {"seed": seed, "success": success,
                "rectifier": {"enabled": fused},
                "vision_error": {"add_s_mm": vision_mm},
                "fused_error": {"add_s_mm": fused_mm}}

    record = sweep_summary([
        trial(0, True, True, 12.0, 1.0), trial(0, False, False, 12.0, 12.0),
        trial(1, True, True, 20.0, 2.0), trial(1, False, True, 20.0, 20.0),
        trial(2, True, False, 15.0, 3.0), trial(2, False, False, 15.0, 15.0)])
    assert record["success_rate_fused"] == pytest.approx(2 / 3, abs=1e-3)
    assert record["success_rate_vision_only"] == pytest.approx(1 / 3, abs=1e-3)
    assert record["median_fused_add_s_mm"] == 2.0
    assert record["median_vision_add_s_mm"] == 15.0
    assert len(record["trials"]) == 6


def test_sweep_runs_trials_through_dask(tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "--trials", "1", "--out", str(out),
                 "--objects", "003_cracker_box",
                 "--scenario_text", "{simulation_duration: 0.2}"]) == 0
    record = json.loads((out / "sweep.json").read_text())
    assert {"trials", "success_rate_fused", "success_rate_vision_only",
            "median_fused_add_s_mm", "median_vision_add_s_mm",
            "per_object"} <= set(record)
    trials = record["trials"]
    assert [t["rectifier"]["enabled"] for t in trials] == [True, False]
    assert all("error" not in t for t in trials), trials
    assert all(t["object"] == "003_cracker_box" for t in trials)
    assert list(record["per_object"]) == ["003_cracker_box"]
    assert record["per_object"]["003_cracker_box"]["trials"] == 1
    assert all(t["seed"] == 0 and t["sim_seconds"] == pytest.approx(0.2)
               for t in trials)
    assert record["success_rate_fused"] == 0.0
    assert len((out / "trials.jsonl").read_text().splitlines()) == 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def loopback_cluster(tmp_path):
    """A `dask scheduler` and two `dask worker` processes on 127.0.0.1,
    stopped however the test ends."""
    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT),
           "DRAKE_ALLOW_NETWORK": "meshcat"}
    logs = open(tmp_path / "cluster.log", "w")
    processes = [subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port",
         address.rsplit(":", 1)[1], "--no-dashboard"],
        stdout=logs, stderr=logs, env=env)]
    try:
        for _ in range(2):
            processes.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--no-dashboard",
                 "--host", "127.0.0.1"], stdout=logs, stderr=logs, env=env))
        from dask.distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        logs.close()


def test_a_sweep_runs_on_an_existing_cluster(tmp_path, loopback_cluster):
    out = tmp_path / "sweep"
    assert main(["sweep", "--trials", "1", "--out", str(out), "--scheduler",
                 loopback_cluster, "--scenario_text",
                 "{simulation_duration: 0.2}"]) == 0
    trials = [json.loads(line)
              for line in (out / "trials.jsonl").read_text().splitlines()]
    assert sorted(t["rectifier"]["enabled"] for t in trials) == [False, True]
    assert all("error" not in t for t in trials), trials
    # Both runs ran in the cluster's workers, not in this process.
    assert os.getpid() not in {t["worker"]["pid"] for t in trials}


def test_the_defaults_mirror_the_scenario_module():
    from fusion_systems import scenario
    from fusion_systems.cli import sim

    assert sim.DEFAULT_SCENARIO_FILE == scenario.DEFAULT_SCENARIO_FILE
    assert sim.DEFAULT_SCENARIO_NAME == scenario.DEFAULT_SCENARIO_NAME


def test_a_trial_is_the_same_whatever_the_thread_count(tmp_path):
    """The same scenario and seed give the same summary.json with one
    thread and with four (recognition's RANSAC and ICP are seeded and
    single-threaded; timings live in timing.json)."""
    summaries = []
    for threads in ("1", "4"):
        out = tmp_path / f"threads_{threads}"
        env = dict(os.environ, OMP_NUM_THREADS=threads,
                   OPENBLAS_NUM_THREADS=threads, DRAKE_ALLOW_NETWORK="meshcat")
        subprocess.run([sys.executable, "-m", "fusion_systems.cli.sim", "run",
                        "--scenario_name", "Ideal", "--duration", "2.5",
                        "--out", str(out)], check=True, env=env,
                       capture_output=True, cwd=PROJECT_ROOT)
        summaries.append((out / "summary.json").read_text())
    assert summaries[0] == summaries[1]
    assert json.loads(summaries[0])["vision_error"] is not None
