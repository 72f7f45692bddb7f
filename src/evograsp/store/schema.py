"""The store's schema and its migrations.

``schema_version`` holds one row: the application tag and the version of the schema the file has.
Each migration moves a file from version ``v - 1`` to ``v`` inside one transaction (SQLite DDL is
transactional), so a failed or interrupted upgrade leaves the file at its old version, whole.
"""

from __future__ import annotations

import sqlite3

APPLICATION = "evograsp.store"

#: MIGRATIONS[v - 1] brings a file from version v - 1 to v.
MIGRATIONS: list[tuple[str, ...]] = [
    (
        """CREATE TABLE objects (
            id INTEGER PRIMARY KEY,
            name TEXT NOT NULL,
            mesh_path TEXT NOT NULL,
            scale REAL NOT NULL,
            key TEXT NOT NULL UNIQUE,
            created REAL NOT NULL
        )""",
        """CREATE TABLE batches (
            id INTEGER PRIMARY KEY,
            object_id INTEGER NOT NULL REFERENCES objects(id),
            num INTEGER NOT NULL CHECK (num > 0),
            steps INTEGER NOT NULL CHECK (steps > 0),
            timesteps TEXT NOT NULL,
            seed INTEGER NOT NULL,
            guided INTEGER NOT NULL CHECK (guided IN (0, 1)),
            model_path TEXT NOT NULL,
            model_sha256 TEXT NOT NULL,
            adapter_round INTEGER NOT NULL CHECK (adapter_round >= 0),
            adapter_path TEXT,
            run_dir TEXT,
            status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'closed', 'used')),
            closed_by TEXT,
            created REAL NOT NULL
        )""",
        """CREATE TABLE grasps (
            id INTEGER PRIMARY KEY,
            batch_id INTEGER NOT NULL REFERENCES batches(id) ON DELETE CASCADE,
            idx INTEGER NOT NULL CHECK (idx >= 0),
            pose BLOB NOT NULL,
            trajectory BLOB NOT NULL,
            noises BLOB NOT NULL,
            sim_suc6 INTEGER CHECK (sim_suc6 IN (0, 1)),
            sim_pen_mm REAL,
            UNIQUE (batch_id, idx)
        )""",
        """CREATE TABLE labels (
            id INTEGER PRIMARY KEY,
            grasp_id INTEGER NOT NULL REFERENCES grasps(id) ON DELETE CASCADE,
            value INTEGER NOT NULL CHECK (value IN (1, -1)),
            source TEXT NOT NULL CHECK (source IN ('human', 'sim', 'rule')),
            labeller TEXT NOT NULL,
            created REAL NOT NULL,
            updated REAL NOT NULL,
            UNIQUE (grasp_id, source, labeller)
        )""",
        """CREATE TABLE rounds (
            id INTEGER PRIMARY KEY,
            batch_id INTEGER NOT NULL UNIQUE REFERENCES batches(id),
            run_dir TEXT NOT NULL,
            round INTEGER NOT NULL CHECK (round > 0),
            adapter_path TEXT NOT NULL,
            record TEXT NOT NULL,
            created REAL NOT NULL,
            UNIQUE (run_dir, round)
        )""",
        "CREATE INDEX grasps_batch ON grasps(batch_id)",
        "CREATE INDEX labels_grasp ON labels(grasp_id)",
        "CREATE INDEX batches_object ON batches(object_id, status)",
    ),
    # v2: every batch records its hand (a registry name; a pose is 9 + that hand's joints). The files
    # written before v2 hold ShadowHand batches only, the one hand there was.
    ("ALTER TABLE batches ADD COLUMN hand TEXT NOT NULL DEFAULT 'shadow'",),
]


def latest_version() -> int:
    return len(MIGRATIONS)


def user_tables(con: sqlite3.Connection) -> set[str]:
    rows = con.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")
    return {r[0] for r in rows}


def read_version(con: sqlite3.Connection) -> tuple[str, int] | None:
    """(application, version), or None for a file without a version table."""
    if "schema_version" not in user_tables(con):
        return None
    row = con.execute("SELECT application, version FROM schema_version WHERE id = 1").fetchone()
    return (row[0], int(row[1])) if row else None


def apply_migration(con: sqlite3.Connection, version: int) -> None:
    """Run migration ``version`` (to be called inside a transaction)."""
    if version == 1:
        con.execute(
            "CREATE TABLE schema_version (id INTEGER PRIMARY KEY CHECK (id = 1), application TEXT NOT NULL,"
            " version INTEGER NOT NULL)"
        )
        con.execute("INSERT INTO schema_version (id, application, version) VALUES (1, ?, 0)", (APPLICATION,))
    for statement in MIGRATIONS[version - 1]:
        con.execute(statement)
    con.execute("UPDATE schema_version SET version = ? WHERE id = 1", (version,))
