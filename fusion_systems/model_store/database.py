"""The SQLite model database: one file holding every acquired object model.

One table ``models`` keyed by the model's unique name.  Arrays are stored
as ``.npy`` blobs (``numpy.save`` without pickling: dtype and shape travel
with the data, so a round trip is exact); the colour view as a PNG (lossless,
``cv2.imencode``); metadata as JSON.  The schema version lives in
``PRAGMA user_version`` and the file is marked as ours by ``PRAGMA
application_id``, so a stranger's SQLite file is refused rather than altered.
Version 2 added the nullable ``sigmas_O`` column (each sample's own error);
a version-1 file is read as is (its models have no ``sigmas_O``) and gains
the column, in one transaction, when opened for writing.

Every write runs in one transaction (``with connection:``): if it fails,
nothing already stored is lost or half-changed.  Only parameterised queries
are used.

Example:
    >>> db = ModelDatabase("models.sqlite", flag="c")
    >>> db.add(model)
    >>> db.names()
    ['can']
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import sqlite3
from pathlib import Path

import cv2
import numpy as np

from fusion_systems.model_store.record import ObjectModel

SCHEMA_VERSION = 2
# "FSMD": marks the file as a fusion_systems model database.
APPLICATION_ID = 0x46534D44

_SCHEMA = """
CREATE TABLE models (
    name TEXT PRIMARY KEY NOT NULL,
    created TEXT NOT NULL,
    n_points INTEGER NOT NULL,
    n_keypoints INTEGER NOT NULL,
    points_O BLOB NOT NULL,
    normals_O BLOB NOT NULL,
    colour_view_png BLOB NOT NULL,
    keypoints_px BLOB NOT NULL,
    descriptors BLOB NOT NULL,
    keypoints_O BLOB NOT NULL,
    metadata TEXT NOT NULL,
    sigmas_O BLOB
)
"""
_COLUMNS = ("name", "created", "n_points", "n_keypoints", "points_O",
            "normals_O", "colour_view_png", "keypoints_px", "descriptors",
            "keypoints_O", "metadata", "sigmas_O")
# Version 1's columns: all but sigmas_O.
_COLUMNS_V1 = _COLUMNS[:-1]


class ModelDatabaseError(Exception):
    """Base class of every model-database error."""


class DatabaseNotFoundError(ModelDatabaseError, FileNotFoundError):
    """The database file does not exist and was opened without creating."""


class DatabaseLockedError(ModelDatabaseError):
    """Another process holds a lock on the database for longer than the
    timeout."""


class CorruptDatabaseError(ModelDatabaseError):
    """The file is not a SQLite database or not a model database."""


class SchemaVersionError(ModelDatabaseError):
    """The database was written with another schema version."""


class ReadOnlyDatabaseError(ModelDatabaseError):
    """A write to a database opened read-only (or a read-only file)."""


class DuplicateModelError(ModelDatabaseError):
    """A model of that name is already stored."""


class ModelNotFoundError(ModelDatabaseError, LookupError):
    """No model of that name is stored."""


@dataclasses.dataclass(frozen=True)
class ModelSummary:
    """One row of ``ModelDatabase.list()``."""

    name: str
    n_points: int
    n_keypoints: int
    created: str


class ModelDatabase:
    """Object models in one SQLite file.

    Args:
        path: the database file.
        flag: ``"r"`` read-only (the file must exist), ``"w"`` read-write
            (the file must exist), ``"c"`` read-write, creating the file and
            its schema if missing (as in ``dbm.open``).
        timeout_s: how long to wait for another connection's lock before
            raising ``DatabaseLockedError``.

    Raises:
        DatabaseNotFoundError: ``flag`` is "r" or "w" and ``path`` is missing.
        CorruptDatabaseError: the file is not a model database (it is never
            modified in that case).
        SchemaVersionError: the file has another schema version.
        DatabaseLockedError: the file is locked by another connection.
        ValueError: ``flag`` or ``timeout_s`` is invalid.
    """

    def __init__(self, path: str | os.PathLike, *, flag: str = "r",
                 timeout_s: float = 1.0):
        if flag not in ("r", "w", "c"):
            raise ValueError(f"flag must be 'r', 'w' or 'c', got {flag!r}")
        if not timeout_s >= 0:
            raise ValueError(f"timeout_s must be >= 0, got {timeout_s}")
        self.path = Path(path)
        self.flag = flag
        if self.path.is_dir():
            raise CorruptDatabaseError(f"{self.path} is a directory, not a "
                                       "model database")
        exists = self.path.is_file()
        if not exists and flag != "c":
            raise DatabaseNotFoundError(
                f"model database {self.path} does not exist (create it by "
                "acquiring a model)")
        if not exists and not self.path.parent.is_dir():
            raise DatabaseNotFoundError(
                f"cannot create {self.path}: directory {self.path.parent} "
                "does not exist")
        # mode=ro never creates or writes the file; rwc creates it if missing.
        mode = "ro" if flag == "r" else "rwc"
        uri = f"{self.path.resolve().as_uri()}?mode={mode}"
        try:
            self._connection = sqlite3.connect(uri, uri=True,
                                               timeout=timeout_s)
        except sqlite3.Error as error:
            raise _translate(error, self.path) from None
        try:
            self._check_or_create_schema()
        except BaseException:
            self._connection.close()
            raise

    def _check_or_create_schema(self) -> None:
        with self._errors():
            version = self._scalar("PRAGMA user_version")
            app_id = self._scalar("PRAGMA application_id")
            tables = {row[0] for row in self._connection.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if app_id == 0 and version == 0 and not tables:
            # An empty SQLite file (or one we just created).
            if self.flag != "c":
                raise CorruptDatabaseError(
                    f"{self.path} is an empty SQLite file, not a model "
                    "database")
            with self._errors(), self._connection:
                # One transaction: the schema and its version, or nothing.
                self._connection.execute("BEGIN IMMEDIATE")
                self._connection.execute(_SCHEMA)
                # PRAGMAs take no parameters; the values are our constants.
                self._connection.execute(
                    f"PRAGMA application_id = {APPLICATION_ID:d}")
                self._connection.execute(
                    f"PRAGMA user_version = {SCHEMA_VERSION:d}")
            self._columns = _COLUMNS
            return
        if app_id != APPLICATION_ID:
            raise CorruptDatabaseError(
                f"{self.path} is a SQLite database but not a fusion_systems "
                "model database")
        if version not in (1, SCHEMA_VERSION):
            raise SchemaVersionError(
                f"{self.path} has model-database schema version {version}; "
                f"this fusion_systems reads version {SCHEMA_VERSION}")
        if "models" not in tables:
            raise CorruptDatabaseError(
                f"{self.path} is a model database without its 'models' table")
        with self._errors():
            columns = [row[1] for row in self._connection.execute(
                "PRAGMA table_info(models)")]
        expected = _COLUMNS_V1 if version == 1 else _COLUMNS
        if tuple(columns) != expected:
            raise CorruptDatabaseError(
                f"{self.path}: table 'models' has columns {columns}, "
                f"expected {list(expected)}")
        self._columns = expected
        if version == 1 and self.flag != "r":
            with self._errors(), self._connection:
                self._connection.execute("BEGIN IMMEDIATE")
                self._connection.execute(
                    "ALTER TABLE models ADD COLUMN sigmas_O BLOB")
                self._connection.execute(
                    f"PRAGMA user_version = {SCHEMA_VERSION:d}")
            self._columns = _COLUMNS

    def _scalar(self, sql: str, parameters: tuple = ()):
        return self._connection.execute(sql, parameters).fetchone()[0]

    def _errors(self):
        return _TranslateErrors(self.path)

    # ----------------------------------------------------------- writes
    def add(self, model: ObjectModel, *, replace: bool = False) -> None:
        """Stores ``model`` under ``model.name``.

        Args:
            model: the model; its arrays are validated first.
            replace: overwrite a stored model of the same name.

        Raises:
            DuplicateModelError: a model of that name exists and not
                ``replace``.
            ValueError: the model's fields have the wrong shape or type.
        """
        row = _encode(model)
        verb = "INSERT OR REPLACE" if replace else "INSERT"
        sql = (f"{verb} INTO models ({', '.join(_COLUMNS)}) "
               f"VALUES ({', '.join('?' * len(_COLUMNS))})")
        try:
            with self._errors(), self._connection:
                self._connection.execute(sql, row)
        except sqlite3.IntegrityError:
            raise DuplicateModelError(
                f"a model named {model.name!r} is already in {self.path} "
                "(remove it first or replace it)") from None

    def remove(self, name: str) -> None:
        """Deletes the model ``name``.

        Raises:
            ModelNotFoundError: there is no such model.
        """
        with self._errors(), self._connection:
            cursor = self._connection.execute(
                "DELETE FROM models WHERE name = ?", (name,))
        if cursor.rowcount == 0:
            raise self._not_found(name)

    # ------------------------------------------------------------ reads
    def get(self, name: str) -> ObjectModel:
        """The stored model ``name``.

        Raises:
            ModelNotFoundError: there is no such model.
            CorruptDatabaseError: its stored data cannot be decoded.
        """
        with self._errors():
            row = self._connection.execute(
                f"SELECT {', '.join(self._columns)} FROM models WHERE name = ?",
                (name,)).fetchone()
        if row is None:
            raise self._not_found(name)
        return _decode(dict(zip(self._columns, row)), self.path)

    def names(self) -> list[str]:
        """The stored model names, sorted."""
        with self._errors():
            return [row[0] for row in self._connection.execute(
                "SELECT name FROM models ORDER BY name")]

    def list(self) -> list[ModelSummary]:
        """A summary of every stored model (without loading its arrays),
        sorted by name."""
        with self._errors():
            rows = self._connection.execute(
                "SELECT name, n_points, n_keypoints, created FROM models "
                "ORDER BY name").fetchall()
        return [ModelSummary(*row) for row in rows]

    def load_all(self) -> list[ObjectModel]:
        """Every stored model, sorted by name."""
        with self._errors():
            rows = self._connection.execute(
                f"SELECT {', '.join(self._columns)} FROM models "
                "ORDER BY name").fetchall()
        return [_decode(dict(zip(self._columns, row)), self.path)
                for row in rows]

    def __contains__(self, name: str) -> bool:
        with self._errors():
            return self._connection.execute(
                "SELECT 1 FROM models WHERE name = ?",
                (name,)).fetchone() is not None

    def __len__(self) -> int:
        with self._errors():
            return self._scalar("SELECT COUNT(*) FROM models")

    def _not_found(self, name: str) -> ModelNotFoundError:
        return ModelNotFoundError(f"no model named {name!r} in {self.path}")

    # -------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Closes the connection (idempotent)."""
        self._connection.close()

    def __enter__(self) -> "ModelDatabase":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class _TranslateErrors:
    """Turns sqlite3 errors inside a ``with`` block into our own."""

    def __init__(self, path: Path):
        self._path = path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        if exc is None or isinstance(exc, sqlite3.IntegrityError):
            return False
        if isinstance(exc, sqlite3.Error):
            raise _translate(exc, self._path) from None
        return False


def _translate(error: sqlite3.Error, path: Path) -> ModelDatabaseError:
    message = str(error).lower()
    if "locked" in message or "busy" in message:
        return DatabaseLockedError(
            f"model database {path} is locked by another process; try again "
            "when it has finished")
    if "readonly" in message or "read-only" in message:
        return ReadOnlyDatabaseError(
            f"model database {path} is read-only here ({error})")
    if "not a database" in message or "malformed" in message:
        return CorruptDatabaseError(
            f"{path} is not a model database (not a SQLite file, or a "
            "damaged one); it was left untouched")
    if "unable to open" in message:
        return DatabaseNotFoundError(f"cannot open model database {path} "
                                     f"({error})")
    return ModelDatabaseError(f"model database {path}: {error}")


# ------------------------------------------------------------ encoding
def _array_blob(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    return buffer.getvalue()


def _blob_array(blob: bytes) -> np.ndarray:
    return np.load(io.BytesIO(blob), allow_pickle=False)


def _checked(name: str, value, dtype, columns: int | None,
             rows: int | None = None) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim != 2 or (columns is not None and array.shape[1] != columns) \
            or (rows is not None and array.shape[0] != rows):
        expected = f"({'N' if rows is None else rows}, {columns})"
        raise ValueError(f"model.{name} must have shape {expected}, got "
                         f"{array.shape}")
    if not np.issubdtype(array.dtype, np.number):
        raise ValueError(f"model.{name} must be numeric, got {array.dtype}")
    return array.astype(dtype, copy=False)


def _encode(model: ObjectModel) -> tuple:
    if not isinstance(model, ObjectModel):
        raise ValueError(f"model must be an ObjectModel, got {type(model)}")
    if not isinstance(model.name, str) or not model.name.strip():
        raise ValueError(f"model.name must be a non-empty string, got "
                         f"{model.name!r}")
    points = _checked("points_O", model.points_O, np.float64, 3)
    normals = _checked("normals_O", model.normals_O, np.float64, 3,
                       len(points))
    keypoints_px = _checked("keypoints_px", model.keypoints_px, np.float32, 2)
    k = len(keypoints_px)
    descriptors = _checked("descriptors", model.descriptors, np.float32, 128,
                           k)
    keypoints_O = _checked("keypoints_O", model.keypoints_O, np.float64, 3, k)
    sigmas = None
    if model.sigmas_O is not None:
        sigmas = np.asarray(model.sigmas_O)
        if sigmas.shape != (len(points),) or not np.issubdtype(sigmas.dtype, np.number) \
                or not np.all(np.isfinite(sigmas) & (sigmas >= 0)):
            raise ValueError(f"model.sigmas_O must be ({len(points)},) finite "
                             f"standard deviations >= 0, got {sigmas.dtype} "
                             f"{sigmas.shape}")
        sigmas = _array_blob(sigmas.astype(np.float64, copy=False))
    view = np.asarray(model.colour_view)
    if view.ndim != 3 or view.shape[2] != 3 or view.dtype != np.uint8:
        raise ValueError("model.colour_view must be an (H, W, 3) uint8 RGB "
                         f"image, got {view.dtype} {view.shape}")
    ok, png = cv2.imencode(".png", cv2.cvtColor(view, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("model.colour_view could not be PNG-encoded")
    try:
        metadata = json.dumps(model.metadata, sort_keys=True)
    except (TypeError, ValueError) as error:
        raise ValueError(f"model.metadata must be JSON-serialisable: "
                         f"{error}") from None
    return (model.name, str(model.created), len(points), k,
            _array_blob(points), _array_blob(normals), png.tobytes(),
            _array_blob(keypoints_px), _array_blob(descriptors),
            _array_blob(keypoints_O), metadata, sigmas)


def _decode(values: dict, path: Path) -> ObjectModel:
    try:
        bgr = cv2.imdecode(np.frombuffer(values["colour_view_png"], np.uint8),
                           cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError("colour view is not a PNG")
        return ObjectModel(
            name=values["name"],
            points_O=_blob_array(values["points_O"]),
            normals_O=_blob_array(values["normals_O"]),
            colour_view=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            keypoints_px=_blob_array(values["keypoints_px"]),
            descriptors=_blob_array(values["descriptors"]),
            keypoints_O=_blob_array(values["keypoints_O"]),
            created=values["created"],
            metadata=json.loads(values["metadata"]),
            sigmas_O=(None if values.get("sigmas_O") is None
                      else _blob_array(values["sigmas_O"])))
    except (ValueError, TypeError, OSError) as error:
        raise CorruptDatabaseError(
            f"model {values['name']!r} in {path} cannot be decoded "
            f"({error})") from None
