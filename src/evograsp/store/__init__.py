"""The labelling store: human (and sim / rule) preference labels on sampled batches, in SQLite."""

from evograsp.store.db import (
    SOURCES,
    BatchClosedError,
    BatchInfo,
    GraspInfo,
    LabelRow,
    NewerSchemaError,
    ObjectInfo,
    Store,
    StoredBatch,
    StoreError,
    UnknownGraspError,
)

__all__ = [
    "SOURCES",
    "BatchClosedError",
    "BatchInfo",
    "GraspInfo",
    "LabelRow",
    "NewerSchemaError",
    "ObjectInfo",
    "Store",
    "StoreError",
    "StoredBatch",
    "UnknownGraspError",
]
