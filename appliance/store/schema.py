"""The session store's database: its file name, its tables and the migrations between
schema versions.

Tables: sessions, episodes, policies (DMP parameters), rollouts and operator_entries (chip
weights and other entries, with unit and time). Operator entries are append-only (triggers
reject UPDATE and DELETE). The schema is versioned with ``PRAGMA user_version``;
:data:`MIGRATIONS` brings any older database (from v1 on) up to :data:`SCHEMA_VERSION`.
"""
from __future__ import annotations

import sqlite3

from appliance.store.errors import StoreError

DATABASE_NAME = "appliance.sqlite"

_V1 = """
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    operator TEXT NOT NULL DEFAULT '',
    started_at TEXT NOT NULL,
    ended_at TEXT,
    config_json TEXT NOT NULL DEFAULT '{}',
    notes TEXT NOT NULL DEFAULT '',
    deleted_at TEXT
);
CREATE TABLE episodes (
    id INTEGER PRIMARY KEY,
    session_id INTEGER REFERENCES sessions(id),
    kind TEXT NOT NULL CHECK (kind IN ('demonstration', 'rollout')),
    task TEXT NOT NULL DEFAULT '',
    board TEXT NOT NULL DEFAULT '',
    path TEXT NOT NULL UNIQUE,
    started_at TEXT NOT NULL,
    ended_at TEXT,
    status TEXT NOT NULL DEFAULT 'recording' CHECK (status IN ('recording', 'complete', 'recovered', 'failed')),
    cycles INTEGER,
    metadata_json TEXT NOT NULL DEFAULT '{}',
    name TEXT NOT NULL DEFAULT '',
    tags_json TEXT NOT NULL DEFAULT '[]',
    deleted_at TEXT
);
CREATE TABLE policies (
    id INTEGER PRIMARY KEY,
    session_id INTEGER REFERENCES sessions(id),
    name TEXT NOT NULL DEFAULT '',
    kind TEXT NOT NULL DEFAULT 'dmp',
    parameters_json TEXT NOT NULL,
    weights BLOB,
    parent_policy_id INTEGER REFERENCES policies(id),
    created_at TEXT NOT NULL,
    deleted_at TEXT
);
CREATE TABLE rollouts (
    id INTEGER PRIMARY KEY,
    session_id INTEGER REFERENCES sessions(id),
    policy_id INTEGER REFERENCES policies(id),
    episode_id INTEGER REFERENCES episodes(id),
    iteration INTEGER NOT NULL DEFAULT 0,
    parameters BLOB,
    outcome_json TEXT NOT NULL DEFAULT '{}',
    cost REAL,
    created_at TEXT NOT NULL,
    deleted_at TEXT
);
CREATE TABLE operator_entries (
    id INTEGER PRIMARY KEY,
    session_id INTEGER REFERENCES sessions(id),
    episode_id INTEGER REFERENCES episodes(id),
    rollout_id INTEGER REFERENCES rollouts(id),
    kind TEXT NOT NULL,
    value REAL,
    unit TEXT NOT NULL DEFAULT '',
    text TEXT NOT NULL DEFAULT '',
    entered_at TEXT NOT NULL,
    operator TEXT NOT NULL DEFAULT '',
    supersedes_id INTEGER UNIQUE REFERENCES operator_entries(id),
    reason TEXT NOT NULL DEFAULT '',
    retracted INTEGER NOT NULL DEFAULT 0 CHECK (retracted IN (0, 1))
);
CREATE TRIGGER operator_entries_no_update BEFORE UPDATE ON operator_entries
BEGIN SELECT RAISE(ABORT, 'operator entries are append-only: add a correction instead'); END;
CREATE TRIGGER operator_entries_no_delete BEFORE DELETE ON operator_entries
BEGIN SELECT RAISE(ABORT, 'operator entries are append-only: add a retraction instead'); END;
"""

_V2 = """
CREATE INDEX episodes_session ON episodes(session_id);
CREATE INDEX rollouts_policy ON rollouts(policy_id);
CREATE INDEX operator_entries_rollout ON operator_entries(rollout_id);
CREATE VIEW current_operator_entries AS
    SELECT e.* FROM operator_entries AS e
    WHERE NOT EXISTS (SELECT 1 FROM operator_entries AS newer WHERE newer.supersedes_id = e.id)
      AND e.retracted = 0;
"""

MIGRATIONS: tuple[str, ...] = (_V1, _V2)  # MIGRATIONS[i] takes the schema from version i to i + 1
SCHEMA_VERSION = len(MIGRATIONS)


def migrate(conn: sqlite3.Connection) -> int:
    """Bring the schema of ``conn`` up to :data:`SCHEMA_VERSION`; returns the version it had."""
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if version > SCHEMA_VERSION:
        raise StoreError(f"database schema version {version} is newer than this software's {SCHEMA_VERSION}")
    for target in range(version + 1, SCHEMA_VERSION + 1):
        try:
            conn.executescript(f"BEGIN;\n{MIGRATIONS[target - 1]}\nPRAGMA user_version = {target};\nCOMMIT;")
        except sqlite3.Error as error:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise StoreError(f"migrating the database to schema version {target} failed: {error}") from error
    return version
