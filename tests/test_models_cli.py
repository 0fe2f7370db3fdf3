"""The ``fusion-models`` command line, run as a user runs it."""

import subprocess
import sys

import cv2
import numpy as np
import open3d as o3d
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from fusion_systems.cli.models import main
from fusion_systems.model_store import ModelDatabase, ObjectModel
from fusion_systems.vision.scene import render_scene


def run(*args, cwd):
    """The command in a fresh interpreter, as a user runs it."""
    result = subprocess.run(
        [sys.executable, "-m", "fusion_systems.cli.models", *map(str, args)],
        cwd=cwd, capture_output=True, text=True, timeout=120)
    return result.returncode, result.stdout, result.stderr


def run_here(capsys, *args):
    """The same in this process (faster; for the slower commands)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(code, stderr, expected_code=1, match=""):
    assert code == expected_code
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("fusion-models: error: ")
    assert match in lines[0]


def tiny_model(name, n=30, k=5):
    rng = np.random.default_rng(len(name))
    return ObjectModel(
        name=name, points_O=rng.uniform(0, 0.1, (n, 3)),
        normals_O=np.tile([0.0, 0.0, 1.0], (n, 1)),
        colour_view=np.zeros((8, 8, 3), np.uint8),
        keypoints_px=np.zeros((k, 2), np.float32),
        descriptors=np.zeros((k, 128), np.float32),
        keypoints_O=np.zeros((k, 3)), created="2026-12-13T23:00:00+00:00",
        metadata={"voxel_size_m": 0.0025})


@pytest.fixture
def db_path(tmp_path):
    path = tmp_path / "models.sqlite"
    with ModelDatabase(path, flag="c") as db:
        db.add(tiny_model("can"))
        db.add(tiny_model("cracker_box", n=40, k=7))
    return path


def test_list_show_remove(db_path, tmp_path):
    code, out, _ = run("--db", db_path, "list", cwd=tmp_path)
    assert code == 0
    rows = [line.split() for line in out.strip().splitlines()]
    assert rows[0][:3] == ["name", "points", "keypoints"]
    assert [r[:3] for r in rows[1:]] == [["can", "30", "5"],
                                         ["cracker_box", "40", "7"]]

    ply = tmp_path / "can.ply"
    code, out, _ = run("--db", db_path, "show", "can", "--export-ply", ply,
                       cwd=tmp_path)
    assert code == 0
    assert "points:     30" in out and "keypoints:  5" in out
    assert "extent:" in out and "created:" in out
    cloud = o3d.io.read_point_cloud(str(ply))
    np.testing.assert_allclose(np.asarray(cloud.points),
                               tiny_model("can").points_O)
    assert cloud.has_normals()

    code, out, _ = run("--db", db_path, "remove", "can", cwd=tmp_path)
    assert code == 0 and "removed 'can'" in out
    with ModelDatabase(db_path) as db:
        assert db.names() == ["cracker_box"]


def test_errors_are_one_line_without_traceback(db_path, tmp_path, capsys):
    code, _, err = run("--db", db_path, "show", "mug", cwd=tmp_path)
    assert_one_line_error(code, err, match="no model named 'mug'")
    code, _, err = run_here(capsys, "--db", db_path, "remove", "mug")
    assert_one_line_error(code, err, match="no model named 'mug'")

    missing = tmp_path / "absent.sqlite"
    code, _, err = run("--db", missing, "list", cwd=tmp_path)
    assert_one_line_error(code, err, match="does not exist")
    assert not missing.exists()

    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"\x00garbage" * 64)
    code, _, err = run("--db", garbage, "list", cwd=tmp_path)
    assert_one_line_error(code, err, match="not a model database")
    assert garbage.read_bytes() == b"\x00garbage" * 64

    code, _, err = run("--db", db_path, "frobnicate", cwd=tmp_path)
    assert_one_line_error(code, err, expected_code=2, match="invalid choice")
    code, _, err = run_here(capsys, "--db", db_path, "acquire", "x",
                            "--object", "teapot")
    assert_one_line_error(code, err, match="unknown object 'teapot'")
    code, _, err = run_here(capsys, "--db", db_path, "acquire", "can",
                            "--object", "can")
    assert_one_line_error(code, err, match="already in")


def test_default_database_is_in_the_current_directory(tmp_path):
    code, _, err = run("list", cwd=tmp_path)
    assert_one_line_error(code, err, match="models.sqlite does not exist")
    code, out, _ = run("--help", cwd=tmp_path)
    assert code == 0 and "models.sqlite" in out


def test_acquire_rendered_object_and_user_files(tmp_path, capsys,
                                                monkeypatch):
    db = tmp_path / "models.sqlite"
    code, out, err = run("--db", db, "acquire", "can", "--object", "can",
                         "--yaw", "30", "--noise", cwd=tmp_path)
    assert code == 0, err
    assert "acquired 'can'" in out
    with ModelDatabase(db) as store:
        model = store.get("can")
    assert model.metadata["input"]["object"] == "can"
    assert model.metadata["source"] == "acquired"
    assert abs(np.ptp(model.points_O[:, 2]) - 0.115) < 0.005
    # Each point's own error is stored, and show reports it.
    assert model.sigmas_O.shape == (len(model.points_O),)
    code, out, err = run("--db", db, "show", "can", cwd=tmp_path)
    assert code == 0 and "% seen by the camera" in out, err

    # The same kind of view as a user's files: PNG, .npy and a camera YAML.
    X_WO = RigidTransform(RollPitchYaw(0, 0, 1.0), [0.45, 0.05, 0.0])
    view = render_scene([("can", X_WO)])
    cv2.imwrite(str(tmp_path / "view.png"),
                cv2.cvtColor(view.rgb, cv2.COLOR_RGB2BGR))
    np.save(tmp_path / "view.npy", view.depth)
    k, X_WC = view.intrinsics, view.X_WC
    rpy = np.degrees(RollPitchYaw(X_WC.rotation()).vector())
    (tmp_path / "camera.yaml").write_text(
        f"width: {k.width}\nheight: {k.height}\n"
        f"fx: {k.fx!r}\nfy: {k.fy!r}\ncx: {k.cx!r}\ncy: {k.cy!r}\n"
        f"X_WC:\n  translation: {X_WC.translation().tolist()}\n"
        f"  rotation: !Rpy {{ deg: {rpy.tolist()} }}\n")
    monkeypatch.chdir(tmp_path)
    code, out, err = run_here(capsys, "--db", db, "acquire", "mine", "--rgb",
                              "view.png", "--depth", "view.npy", "--camera",
                              "camera.yaml")
    assert code == 0, err
    with ModelDatabase(db) as store:
        assert store.names() == ["can", "mine"]
        X_WO_acquired = np.array(store.get("mine").metadata["X_WO_believed"])
    np.testing.assert_allclose(X_WO_acquired[:2, 3], [0.45, 0.05],
                               atol=0.003)

    (tmp_path / "bad.yaml").write_text("width: 640\nfocal: 3\n")
    code, _, err = run_here(capsys, "--db", db, "acquire", "other", "--rgb",
                            "view.png", "--depth", "view.npy", "--camera",
                            "bad.yaml")
    assert_one_line_error(code, err, match="bad.yaml")


def test_acquire_from_several_views(tmp_path):
    db = tmp_path / "models.sqlite"
    code, out, err = run("--db", db, "acquire", "can3", "--object", "can",
                         "--views", "3", "--noise", "--calibration-error",
                         "5", "0.5", cwd=tmp_path)
    assert code == 0, err
    assert "from 3 view(s)" in out
    with ModelDatabase(db) as store:
        model = store.get("can3")
    assert model.metadata["views"] == 3 and len(model.metadata["X_CO"]) == 3
    code, _, err = run("--db", db, "acquire", "x", "--object", "can",
                       "--views", "0", cwd=tmp_path)
    assert code == 1 and "--views" in err
