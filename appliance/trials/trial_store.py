"""Tables of the transfer trials, in the session store's database (appliance.sqlite).

Kept apart from appliance/store.py (its own connection and its own schema version in table
trial_schema), so the session store's migrations stay untouched. Each trial is also a row of
`sessions` (name "trial <kind> <task>"), so the store's session list shows it.

    trial_runs      one per trial: kind, task, settings, status, report path
    trial_rollouts  every rollout, in order (seq), committed before the trial goes on: phase,
                    task parameter, environment, air density, seed, weights (float64 bytes,
                    with a SHA-256 to check a replay), reward, success, info, and who
                    produced the outcome (simulation or operator)
    trial_samples   every skill-database entry (source or target database), in order
    trial_events    what a trial derived (model fits, orders, covariances, generalisation),
                    for the report and the panel

Everything a trial does is a pure function of its settings and these rollouts, so a
resumed trial replays its algorithm against the stored rollouts (without re-running them)
and continues at the first rollout that is not stored - the planing session's rule: the
facts are stored, everything else is derived.
"""
from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.sqlite_transaction import execute_committed, query
from appliance.store import DATABASE_NAME, SessionStore, utc_now

TRIAL_SCHEMA_VERSION = 2  # 2: a rollout's outcome may come from the emulator's task ball ("emulator")
TRIAL_STATUSES = ("running", "complete", "failed")
OUTCOME_SOURCES = ("simulation", "emulator", "operator")
_SOURCE_CHECK_V1 = "CHECK (source IN ('simulation', 'operator'))"
_SOURCE_CHECK = "CHECK (source IN ('simulation', 'emulator', 'operator'))"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS trial_schema (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS trial_runs (
    id INTEGER PRIMARY KEY,
    session_id INTEGER REFERENCES sessions(id),
    kind TEXT NOT NULL,
    task TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'running' CHECK (status IN ('running', 'complete', 'failed')),
    created_at TEXT NOT NULL,
    ended_at TEXT,
    report_path TEXT NOT NULL DEFAULT ''
);
CREATE TABLE IF NOT EXISTS trial_rollouts (
    id INTEGER PRIMARY KEY,
    trial_id INTEGER NOT NULL REFERENCES trial_runs(id),
    seq INTEGER NOT NULL,
    phase TEXT NOT NULL,
    parameter_json TEXT NOT NULL,
    environment INTEGER NOT NULL,
    density_kg_m3 REAL,
    seed INTEGER NOT NULL,
    weights BLOB NOT NULL,
    weights_sha256 TEXT NOT NULL,
    reward REAL NOT NULL,
    success INTEGER NOT NULL CHECK (success IN (0, 1)),
    info_json TEXT NOT NULL DEFAULT '{}',
    source TEXT NOT NULL DEFAULT 'simulation' CHECK (source IN ('simulation', 'emulator', 'operator')),
    created_at TEXT NOT NULL,
    UNIQUE (trial_id, seq)
);
CREATE TABLE IF NOT EXISTS trial_samples (
    id INTEGER PRIMARY KEY,
    trial_id INTEGER NOT NULL REFERENCES trial_runs(id),
    seq INTEGER NOT NULL,
    database TEXT NOT NULL,
    parameter_json TEXT NOT NULL,
    weights BLOB NOT NULL,
    rollout_seq INTEGER,
    created_at TEXT NOT NULL,
    UNIQUE (trial_id, seq)
);
CREATE TABLE IF NOT EXISTS trial_events (
    id INTEGER PRIMARY KEY,
    trial_id INTEGER NOT NULL REFERENCES trial_runs(id),
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL,
    data_json TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (trial_id, seq)
);
CREATE INDEX IF NOT EXISTS trial_rollouts_trial ON trial_rollouts(trial_id, seq);
"""


class TrialStoreError(RuntimeError):
    """A trial store operation that cannot be done."""


def weights_digest(weights: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(weights, dtype="<f8").tobytes()).hexdigest()


@dataclass(frozen=True)
class StoredRollout:
    seq: int
    phase: str
    parameter: list
    environment: int
    density_kg_m3: float | None
    seed: int
    weights: np.ndarray
    weights_sha256: str
    reward: float
    success: bool
    info: dict
    source: str
    created_at: str


@dataclass(frozen=True)
class TrialRun:
    id: int
    session_id: int
    kind: str
    task: str
    settings: dict
    status: str
    created_at: str
    ended_at: str | None
    report_path: str


class TrialStore:
    """The trial tables of a data directory's database; safe to share between threads."""

    def __init__(self, data_dir: str | Path):
        self.data_dir = Path(data_dir)
        with SessionStore(self.data_dir):   # creates the database and the sessions table (WAL)
            pass
        self._lock = threading.Lock()
        self._conn = sqlite3.connect(self.data_dir / DATABASE_NAME, check_same_thread=False,
                                     isolation_level=None, timeout=30.0)
        self._conn.row_factory = sqlite3.Row
        self._conn.execute("PRAGMA synchronous=FULL")
        self._conn.execute("PRAGMA foreign_keys=ON")
        self._conn.executescript(f"BEGIN;\n{_SCHEMA}\nCOMMIT;")
        rows = self._conn.execute("SELECT version FROM trial_schema").fetchall()
        if not rows:
            self._write("INSERT INTO trial_schema (version) VALUES (?)", (TRIAL_SCHEMA_VERSION,))
        elif rows[0][0] > TRIAL_SCHEMA_VERSION:
            raise TrialStoreError(f"trial tables have schema version {rows[0][0]}, newer than this software's "
                                  f"{TRIAL_SCHEMA_VERSION}")
        elif rows[0][0] < 2:
            self._migrate_to_2()

    def _migrate_to_2(self) -> None:
        """Version 1's rollouts allowed the sources simulation and operator only: SQLite cannot
        change a CHECK, so the table is rebuilt with its rows, in one transaction."""
        sql = self._conn.execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'trial_rollouts'"
                                 ).fetchone()[0]
        rebuilt = sql.replace(_SOURCE_CHECK_V1, _SOURCE_CHECK).replace("trial_rollouts", "trial_rollouts_v2", 1)
        with self._lock:
            self._conn.executescript(
                f"BEGIN;\n{rebuilt};\nINSERT INTO trial_rollouts_v2 SELECT * FROM trial_rollouts;\n"
                "DROP TABLE trial_rollouts;\nALTER TABLE trial_rollouts_v2 RENAME TO trial_rollouts;\n"
                "CREATE INDEX IF NOT EXISTS trial_rollouts_trial ON trial_rollouts(trial_id, seq);\n"
                "UPDATE trial_schema SET version = 2;\nCOMMIT;")

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> "TrialStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _write(self, sql: str, params=()) -> sqlite3.Cursor:
        return execute_committed(self._conn, self._lock, sql, params, TrialStoreError, "trial store")

    def _read(self, sql: str, params=()) -> list[sqlite3.Row]:
        return query(self._conn, self._lock, sql, params)

    # --- trials --------------------------------------------------------------
    def create_trial(self, kind: str, task: str, settings: dict) -> TrialRun:
        with SessionStore(self.data_dir) as store:
            session_id = store.create_session(f"trial {kind} {task}", config={"trial": settings})
        trial_id = self._write(
            "INSERT INTO trial_runs (session_id, kind, task, settings_json, created_at) VALUES (?, ?, ?, ?, ?)",
            (session_id, kind, task, json.dumps(settings, sort_keys=True), utc_now())).lastrowid
        return self.trial(trial_id)

    def trial(self, trial_id: int) -> TrialRun:
        rows = self._read("SELECT * FROM trial_runs WHERE id = ?", (trial_id,))
        if not rows:
            raise TrialStoreError(f"no trial {trial_id}")
        return _trial(rows[0])

    def trials(self) -> list[TrialRun]:
        return [_trial(r) for r in self._read("SELECT * FROM trial_runs ORDER BY id")]

    def find_unfinished(self, kind: str, task: str, settings: dict) -> TrialRun | None:
        """The newest running trial of this kind and task with exactly these settings."""
        text = json.dumps(settings, sort_keys=True)
        rows = self._read("SELECT * FROM trial_runs WHERE kind = ? AND task = ? AND settings_json = ? "
                          "AND status = 'running' ORDER BY id DESC LIMIT 1", (kind, task, text))
        return _trial(rows[0]) if rows else None

    def finish_trial(self, trial_id: int, status: str, report_path: str = "") -> None:
        if status not in TRIAL_STATUSES:
            raise TrialStoreError(f"trial status must be one of {TRIAL_STATUSES}, got {status!r}")
        self._write("UPDATE trial_runs SET status = ?, ended_at = ?, report_path = ? WHERE id = ?",
                    (status, utc_now(), report_path, trial_id))
        with SessionStore(self.data_dir) as store:
            store.end_session(self.trial(trial_id).session_id)

    # --- rollouts --------------------------------------------------------------
    def add_rollout(self, trial_id: int, seq: int, phase: str, parameter, environment: int,
                    density_kg_m3: float | None, seed: int, weights: np.ndarray, reward: float,
                    success: bool, info: dict, source: str = "simulation") -> None:
        if source not in OUTCOME_SOURCES:
            raise TrialStoreError(f"outcome source must be one of {OUTCOME_SOURCES}, got {source!r}")
        w = np.ascontiguousarray(weights, dtype="<f8")
        self._write(
            "INSERT INTO trial_rollouts (trial_id, seq, phase, parameter_json, environment, density_kg_m3, seed, "
            "weights, weights_sha256, reward, success, info_json, source, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (trial_id, seq, phase, json.dumps(np.atleast_1d(parameter).astype(float).tolist()), int(environment),
             density_kg_m3, int(seed), w.tobytes(), weights_digest(w), float(reward), int(bool(success)),
             json.dumps(info, default=_json_default), source, utc_now()))

    def rollouts(self, trial_id: int, after_seq: int = -1) -> list[StoredRollout]:
        rows = self._read("SELECT * FROM trial_rollouts WHERE trial_id = ? AND seq > ? ORDER BY seq",
                          (trial_id, after_seq))
        return [_rollout(r) for r in rows]

    # --- skill-database entries and derived events ---------------------------------
    def add_sample(self, trial_id: int, seq: int, database: str, parameter, weights: np.ndarray,
                   rollout_seq: int | None) -> None:
        self._write("INSERT INTO trial_samples (trial_id, seq, database, parameter_json, weights, rollout_seq, "
                    "created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (trial_id, seq, database, json.dumps(np.atleast_1d(parameter).astype(float).tolist()),
                     np.ascontiguousarray(weights, dtype="<f8").tobytes(), rollout_seq, utc_now()))

    def samples(self, trial_id: int) -> list[dict]:
        return [{"seq": r["seq"], "database": r["database"], "parameter": json.loads(r["parameter_json"]),
                 "weights": np.frombuffer(r["weights"], dtype="<f8").copy(), "rollout_seq": r["rollout_seq"]}
                for r in self._read("SELECT * FROM trial_samples WHERE trial_id = ? ORDER BY seq", (trial_id,))]

    def add_event(self, trial_id: int, seq: int, kind: str, data: dict) -> None:
        self._write("INSERT INTO trial_events (trial_id, seq, kind, data_json, created_at) VALUES (?, ?, ?, ?, ?)",
                    (trial_id, seq, kind, json.dumps(data, default=_json_default), utc_now()))

    def events(self, trial_id: int, kind: str | None = None, after_seq: int = -1) -> list[dict]:
        clause, params = ("AND kind = ?", (trial_id, after_seq, kind)) if kind else ("", (trial_id, after_seq))
        rows = self._read(f"SELECT * FROM trial_events WHERE trial_id = ? AND seq > ? {clause} ORDER BY seq", params)
        return [{"seq": r["seq"], "kind": r["kind"], **json.loads(r["data_json"])} for r in rows]

    def count(self, table: str, trial_id: int) -> int:
        if table not in ("trial_rollouts", "trial_samples", "trial_events"):
            raise TrialStoreError(f"unknown trial table {table!r}")
        return int(self._read(f"SELECT COUNT(*) FROM {table} WHERE trial_id = ?", (trial_id,))[0][0])


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _trial(row: sqlite3.Row) -> TrialRun:
    d = dict(row)
    d["settings"] = json.loads(d.pop("settings_json"))
    return TrialRun(**d)


def _rollout(row: sqlite3.Row) -> StoredRollout:
    return StoredRollout(seq=row["seq"], phase=row["phase"], parameter=json.loads(row["parameter_json"]),
                         environment=row["environment"], density_kg_m3=row["density_kg_m3"], seed=row["seed"],
                         weights=np.frombuffer(row["weights"], dtype="<f8").copy(),
                         weights_sha256=row["weights_sha256"], reward=row["reward"], success=bool(row["success"]),
                         info=json.loads(row["info_json"]), source=row["source"], created_at=row["created_at"])
