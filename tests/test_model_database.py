"""The SQLite model database: exact round trips and every error path."""

import sqlite3

import numpy as np
import pytest

from fusion_systems.model_store import (
    CorruptDatabaseError,
    DatabaseLockedError,
    DatabaseNotFoundError,
    DuplicateModelError,
    ModelDatabase,
    ModelDatabaseError,
    ModelNotFoundError,
    ObjectModel,
    ReadOnlyDatabaseError,
    SCHEMA_VERSION,
    SchemaVersionError,
)


def make_model(name="can", *, seed=0, n=500, k=40) -> ObjectModel:
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(n, 3))
    return ObjectModel(
        name=name,
        points_O=rng.normal(size=(n, 3)),
        normals_O=normals / np.linalg.norm(normals, axis=1, keepdims=True),
        colour_view=rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8),
        keypoints_px=rng.uniform(0, 64, size=(k, 2)).astype(np.float32),
        descriptors=rng.uniform(0, 255, size=(k, 128)).astype(np.float32),
        keypoints_O=rng.normal(size=(k, 3)),
        created="2026-12-13T23:00:00+00:00",
        metadata={"voxel_size_m": 0.0025, "X_WO": np.eye(4).tolist()})


def assert_models_equal(a: ObjectModel, b: ObjectModel):
    assert a.name == b.name and a.created == b.created
    assert a.metadata == b.metadata
    assert (a.sigmas_O is None) == (b.sigmas_O is None)
    for field in ("points_O", "normals_O", "colour_view", "keypoints_px",
                  "descriptors", "keypoints_O") + (
                      () if a.sigmas_O is None else ("sigmas_O",)):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype, field
        np.testing.assert_array_equal(x, y, err_msg=field)


def test_round_trip_is_exact(tmp_path):
    path = tmp_path / "models.sqlite"
    model = make_model()
    with ModelDatabase(path, flag="c") as db:
        db.add(model)
        db.add(make_model("box", seed=1, k=0))
    # A fresh read-only connection sees exactly what was written.
    with ModelDatabase(path) as db:
        assert db.names() == ["box", "can"]
        assert len(db) == 2 and "can" in db and "mug" not in db
        assert_models_equal(db.get("can"), model)
        summaries = db.list()
        assert [(s.name, s.n_points, s.n_keypoints) for s in summaries] == [
            ("box", 500, 0), ("can", 500, 40)]
        assert [m.name for m in db.load_all()] == ["box", "can"]
        assert db.get("box").descriptors.shape == (0, 128)


def test_each_samples_own_error_round_trips_and_is_checked(tmp_path):
    model = make_model()
    with_sigmas = ObjectModel(**{**model.__dict__, "sigmas_O": np.linspace(
        5e-4, 2e-3, len(model.points_O))})
    with ModelDatabase(tmp_path / "m.sqlite", flag="c") as db:
        db.add(with_sigmas)
        db.add(make_model("box", seed=1))
        assert_models_equal(db.get("can"), with_sigmas)
        assert db.get("box").sigmas_O is None
        for bad in (with_sigmas.sigmas_O[:-1], -with_sigmas.sigmas_O):
            with pytest.raises(ValueError, match="model.sigmas_O"):
                db.add(ObjectModel(**{**model.__dict__, "name": "bad",
                                      "sigmas_O": bad}))


def test_a_version_1_file_is_read_and_gains_the_sigmas_column_when_written(tmp_path):
    path = tmp_path / "m.sqlite"
    model = make_model()
    with ModelDatabase(path, flag="c") as db:
        db.add(model)
    # Version 1 had no sigmas_O column.
    connection = sqlite3.connect(path)
    with connection:
        connection.execute("ALTER TABLE models DROP COLUMN sigmas_O")
        connection.execute("PRAGMA user_version = 1")
    connection.close()
    with ModelDatabase(path) as db:
        assert_models_equal(db.get("can"), model)
    assert sqlite3.connect(path).execute("PRAGMA user_version").fetchone()[0] == 1
    with ModelDatabase(path, flag="w") as db:
        db.add(make_model("box", seed=1))
        assert db.names() == ["box", "can"] and db.get("can").sigmas_O is None
    assert sqlite3.connect(path).execute(
        "PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2


def test_duplicate_name_is_an_error_unless_replaced(tmp_path):
    with ModelDatabase(tmp_path / "m.sqlite", flag="c") as db:
        db.add(make_model(seed=0))
        with pytest.raises(DuplicateModelError, match="already"):
            db.add(make_model(seed=1))
        # The failed add lost nothing: the first model is intact.
        assert_models_equal(db.get("can"), make_model(seed=0))
        db.add(make_model(seed=2), replace=True)
        assert_models_equal(db.get("can"), make_model(seed=2))
        assert db.names() == ["can"]


def test_remove_and_missing_model(tmp_path):
    with ModelDatabase(tmp_path / "m.sqlite", flag="c") as db:
        db.add(make_model())
        db.remove("can")
        assert db.names() == []
        with pytest.raises(ModelNotFoundError, match="no model named 'can'"):
            db.remove("can")
        with pytest.raises(ModelNotFoundError):
            db.get("can")


def test_invalid_model_is_refused_before_writing(tmp_path):
    model = make_model()
    bad = ObjectModel(**{**model.__dict__, "normals_O": model.normals_O[:10]})
    with ModelDatabase(tmp_path / "m.sqlite", flag="c") as db:
        with pytest.raises(ValueError, match="normals_O"):
            db.add(bad)
        assert db.names() == []


def test_missing_file_is_not_created_for_reading(tmp_path):
    path = tmp_path / "absent.sqlite"
    for flag in ("r", "w"):
        with pytest.raises(DatabaseNotFoundError, match="does not exist"):
            ModelDatabase(path, flag=flag)
    assert not path.exists()


def test_read_only_database_refuses_writes(tmp_path):
    path = tmp_path / "m.sqlite"
    ModelDatabase(path, flag="c").close()
    with ModelDatabase(path, flag="r") as db:
        with pytest.raises(ReadOnlyDatabaseError):
            db.add(make_model())


@pytest.mark.parametrize("content", [
    b"this is not a database at all" * 100,
    b"SQLite format 3\x00" + bytes(range(256)) * 8,
])
def test_corrupt_file_is_an_error_and_left_untouched(tmp_path, content):
    path = tmp_path / "garbage.sqlite"
    path.write_bytes(content)
    for flag in ("r", "w", "c"):
        with pytest.raises(CorruptDatabaseError, match="not a model database"):
            ModelDatabase(path, flag=flag)
    assert path.read_bytes() == content


def test_foreign_sqlite_file_is_refused(tmp_path):
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as connection:
        connection.execute("CREATE TABLE t (x)")
    connection.close()
    before = path.read_bytes()
    with pytest.raises(CorruptDatabaseError, match="not a fusion_systems"):
        ModelDatabase(path, flag="c")
    assert path.read_bytes() == before


def test_schema_version_mismatch(tmp_path):
    path = tmp_path / "m.sqlite"
    ModelDatabase(path, flag="c").close()
    connection = sqlite3.connect(path)
    connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    connection.close()
    with pytest.raises(SchemaVersionError, match=f"version {SCHEMA_VERSION + 1}"):
        ModelDatabase(path)


def test_locked_database_gives_a_clear_error(tmp_path):
    path = tmp_path / "m.sqlite"
    with ModelDatabase(path, flag="c") as db:
        db.add(make_model())
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(DatabaseLockedError, match="locked"):
            ModelDatabase(path, timeout_s=0.05)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    # A writer blocked mid-way loses nothing: the stored model survives.
    with ModelDatabase(path, flag="w", timeout_s=0.05) as db:
        holder = sqlite3.connect(path, isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")
        try:
            with pytest.raises(DatabaseLockedError):
                db.add(make_model("box"))
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        assert db.names() == ["can"]
        assert_models_equal(db.get("can"), make_model())


def test_errors_share_one_base_class():
    for error in (CorruptDatabaseError, DatabaseLockedError,
                  DatabaseNotFoundError, DuplicateModelError,
                  ModelNotFoundError, SchemaVersionError,
                  ReadOnlyDatabaseError):
        assert issubclass(error, ModelDatabaseError)
