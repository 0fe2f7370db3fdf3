"""The object-model record and the SQLite model database."""

from fusion_systems.model_store.database import (
    CorruptDatabaseError,
    DatabaseLockedError,
    DatabaseNotFoundError,
    DuplicateModelError,
    ModelDatabase,
    ModelDatabaseError,
    ModelNotFoundError,
    ModelSummary,
    ReadOnlyDatabaseError,
    SCHEMA_VERSION,
    SchemaVersionError,
)
from fusion_systems.model_store.record import ObjectModel

__all__ = [
    "CorruptDatabaseError",
    "DatabaseLockedError",
    "DatabaseNotFoundError",
    "DuplicateModelError",
    "ModelDatabase",
    "ModelDatabaseError",
    "ModelNotFoundError",
    "ModelSummary",
    "ObjectModel",
    "ReadOnlyDatabaseError",
    "SCHEMA_VERSION",
    "SchemaVersionError",
]
