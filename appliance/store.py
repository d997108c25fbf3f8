"""The session store: one embedded SQLite database (WAL) beside the recordings.

Tables: sessions, episodes, policies (DMP parameters), rollouts and
operator_entries (chip weights and other entries, with unit and time).
Every public method is one committed transaction, so an operator entry is
on disk when :meth:`SessionStore.add_operator_entry` returns
(``synchronous=FULL``).

Operator entries are append-only (triggers reject UPDATE and DELETE): a
correction is a new row that ``supersedes`` the old one and says why; the
current value of an entry is the newest row of its chain. Deleting sessions,
episodes, policies and rollouts is a soft delete (``deleted_at``).

The schema is versioned with ``PRAGMA user_version``; :data:`MIGRATIONS`
brings any older database (from v1 on) up to :data:`SCHEMA_VERSION`.

Episode paths are stored relative to the data directory (so a copied or
moved data directory keeps working); rows are read back with absolute
paths. Absolute paths written by older versions are rewritten at open.

A damaged database file (truncated, "database disk image is malformed")
raises :class:`StoreDamagedError`, whose message names the file and how to
restore it from the backups that :meth:`SessionStore.backup` takes with
SQLite's online backup API at every appliance start (the newest
:data:`BACKUP_GENERATIONS` are kept under ``backups/``). The recordings are
never touched.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Iterable

from appliance.errors import UserError

DATABASE_NAME = "appliance.sqlite"
BACKUP_DIR = "backups"
BACKUP_GENERATIONS = 5
RECORDINGS_COMPONENT = "recordings"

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

EPISODE_KINDS = ("demonstration", "rollout")
EPISODE_STATUSES = ("recording", "complete", "recovered", "failed")


class StoreError(RuntimeError):
    """A store operation that cannot be done (unknown id, bad value, newer schema)."""


FLAG_TAG = "flag:"  # an episode tag that marks it as not an ordinary recording (with the reason)


class StoreDamagedError(StoreError, UserError):
    """The database file is damaged; the message says how to restore it."""


class StoreUnavailableError(StoreError, UserError):
    """The database file cannot be opened now (locked, no permission)."""


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


@dataclass(frozen=True)
class EpisodeRow:
    id: int
    session_id: int | None
    kind: str
    task: str
    board: str
    path: str
    started_at: str
    ended_at: str | None
    status: str
    cycles: int | None
    metadata: dict
    name: str
    tags: list
    deleted_at: str | None

    @property
    def flags(self) -> tuple[str, ...]:
        """Why the episode is not an ordinary one (tags "flag:..."): left out of imitation and
        default exports."""
        return tuple(t[len(FLAG_TAG):] for t in self.tags if t.startswith(FLAG_TAG))


@dataclass(frozen=True)
class OperatorEntry:
    id: int
    session_id: int | None
    episode_id: int | None
    rollout_id: int | None
    kind: str
    value: float | None
    unit: str
    text: str
    entered_at: str
    operator: str
    supersedes_id: int | None
    reason: str
    retracted: bool


def _migrate(conn: sqlite3.Connection) -> int:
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


class SessionStore:
    """The data directory's database; safe to share between threads."""

    def __init__(self, data_dir: str | Path):
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.data_dir / DATABASE_NAME
        self._lock = threading.Lock()
        self._conn = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._conn.row_factory = sqlite3.Row
        try:
            mode = self._conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode.lower() != "wal":
                raise StoreError(f"{self.path}: SQLite refused WAL mode (got {mode})")
            self._conn.execute("PRAGMA synchronous=FULL")
            self._conn.execute("PRAGMA foreign_keys=ON")
            check = self._conn.execute("PRAGMA quick_check(1)").fetchone()[0]
            if check != "ok":
                raise sqlite3.DatabaseError(check)
            self.migrated_from = _migrate(self._conn)
            _relativize_episode_paths(self._conn, self.data_dir)
        except sqlite3.OperationalError as error:  # locked, unreadable, disk full: not damage
            self._conn.close()
            raise StoreUnavailableError(f"cannot open the session store {self.path}: {error}") from None
        except sqlite3.DatabaseError as error:
            self._conn.close()
            raise StoreDamagedError(damaged_message(self.data_dir, error)) from None
        except StoreError:
            self._conn.close()
            raise

    def backup(self, generations: int = BACKUP_GENERATIONS) -> Path:
        """Copy the database with SQLite's online backup API into
        ``backups/appliance-<UTC time>.sqlite``; keep the newest ``generations``."""
        folder = self.data_dir / BACKUP_DIR
        folder.mkdir(exist_ok=True)
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S_%fZ")
        dest = folder / f"appliance-{stamp}.sqlite"
        tmp = dest.with_name(dest.name + ".tmp")
        with self._lock:
            target = sqlite3.connect(tmp)
            try:
                self._conn.backup(target)
            finally:
                target.close()
        os.replace(tmp, dest)  # a crash mid-backup never leaves a half file named like a backup
        for old in list_backups(self.data_dir)[:-generations]:
            old.unlink(missing_ok=True)
        return dest

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> "SessionStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        return self._query("PRAGMA user_version")[0][0]

    def _execute(self, sql: str, params: Iterable = ()) -> sqlite3.Cursor:
        with self._lock:
            try:
                self._conn.execute("BEGIN IMMEDIATE")
                cursor = self._conn.execute(sql, tuple(params))
                self._conn.execute("COMMIT")
                return cursor
            except sqlite3.Error as error:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise StoreError(f"store: {error}") from error

    def _query(self, sql: str, params: Iterable = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._conn.execute(sql, tuple(params)).fetchall()

    def _soft_delete(self, table: str, row_id: int) -> None:
        cursor = self._execute(f"UPDATE {table} SET deleted_at = ? WHERE id = ? AND deleted_at IS NULL", (utc_now(), row_id))
        if cursor.rowcount == 0:
            raise StoreError(f"no {table[:-1]} {row_id} to delete (unknown or already deleted)")

    # --- sessions --------------------------------------------------------
    def create_session(self, name: str, operator: str = "", config: dict | None = None, notes: str = "") -> int:
        return self._execute(
            "INSERT INTO sessions (name, operator, started_at, config_json, notes) VALUES (?, ?, ?, ?, ?)",
            (name, operator, utc_now(), json.dumps(config or {}), notes),
        ).lastrowid

    def end_session(self, session_id: int) -> None:
        self._execute("UPDATE sessions SET ended_at = ? WHERE id = ?", (utc_now(), session_id))

    def list_sessions(self, include_deleted: bool = False) -> list[dict]:
        where = "" if include_deleted else " WHERE deleted_at IS NULL"
        return [dict(r) for r in self._query(f"SELECT * FROM sessions{where} ORDER BY id")]

    def delete_session(self, session_id: int) -> None:
        self._soft_delete("sessions", session_id)

    # --- episodes --------------------------------------------------------
    def create_episode(
        self, kind: str, path: str, task: str = "", board: str = "", metadata: dict | None = None, session_id: int | None = None
    ) -> int:
        if kind not in EPISODE_KINDS:
            raise StoreError(f"episode kind must be one of {EPISODE_KINDS}, got {kind!r}")
        return self._execute(
            "INSERT INTO episodes (session_id, kind, task, board, path, started_at, metadata_json) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (session_id, kind, task, board, self._stored_path(path), utc_now(), json.dumps(metadata or {}, default=str)),
        ).lastrowid

    def set_episode_path(self, episode_id: int, path: str) -> None:
        self._execute("UPDATE episodes SET path = ? WHERE id = ?", (self._stored_path(path), episode_id))

    def _stored_path(self, path: str | Path) -> str:
        """``path`` relative to the data directory when inside it (POSIX separators), else as given."""
        return stored_path(path, self.data_dir)

    def finish_episode(self, episode_id: int, status: str, cycles: int | None = None) -> None:
        if status not in EPISODE_STATUSES:
            raise StoreError(f"episode status must be one of {EPISODE_STATUSES}, got {status!r}")
        cursor = self._execute(
            "UPDATE episodes SET status = ?, cycles = ?, ended_at = COALESCE(ended_at, ?) WHERE id = ?",
            (status, cycles, utc_now(), episode_id),
        )
        if cursor.rowcount == 0:
            raise StoreError(f"no episode {episode_id}")

    def label_episode(self, episode_id: int, name: str, tags: Iterable[str] = ()) -> None:
        cursor = self._execute("UPDATE episodes SET name = ?, tags_json = ? WHERE id = ?", (name, json.dumps(list(tags)), episode_id))
        if cursor.rowcount == 0:
            raise StoreError(f"no episode {episode_id}")

    def get_episode(self, episode_id: int) -> EpisodeRow:
        rows = self._query("SELECT * FROM episodes WHERE id = ?", (episode_id,))
        if not rows:
            raise StoreError(f"no episode {episode_id}")
        return self._episode(rows[0])

    def find_episode_by_path(self, path: str | Path) -> EpisodeRow | None:
        rows = self._query("SELECT * FROM episodes WHERE path = ?", (self._stored_path(path),))
        return self._episode(rows[0]) if rows else None

    def _episode(self, row: sqlite3.Row) -> EpisodeRow:
        episode = _episode(row)
        path = Path(episode.path)
        if not path.is_absolute():
            episode = dataclasses.replace(episode, path=str(self.data_dir / path))
        return episode

    def list_episodes(self, include_deleted: bool = False, kind: str | None = None) -> list[EpisodeRow]:
        clauses, params = [], []
        if not include_deleted:
            clauses.append("deleted_at IS NULL")
        if kind is not None:
            clauses.append("kind = ?")
            params.append(kind)
        where = f" WHERE {' AND '.join(clauses)}" if clauses else ""
        return [self._episode(r) for r in self._query(f"SELECT * FROM episodes{where} ORDER BY id", params)]

    def delete_episode(self, episode_id: int) -> None:
        self._soft_delete("episodes", episode_id)

    # --- policies and rollouts ---------------------------------------------
    def add_policy(
        self,
        parameters: dict,
        weights: bytes | None = None,
        name: str = "",
        kind: str = "dmp",
        session_id: int | None = None,
        parent_policy_id: int | None = None,
    ) -> int:
        return self._execute(
            "INSERT INTO policies (session_id, name, kind, parameters_json, weights, parent_policy_id, created_at)"
            " VALUES (?, ?, ?, ?, ?, ?, ?)",
            (session_id, name, kind, json.dumps(parameters), weights, parent_policy_id, utc_now()),
        ).lastrowid

    def get_policy(self, policy_id: int) -> dict:
        rows = self._query("SELECT * FROM policies WHERE id = ?", (policy_id,))
        if not rows:
            raise StoreError(f"no policy {policy_id}")
        row = dict(rows[0])
        row["parameters"] = json.loads(row.pop("parameters_json"))
        return row

    def list_policies(self, include_deleted: bool = False) -> list[dict]:
        where = "" if include_deleted else " WHERE deleted_at IS NULL"
        return [dict(r) for r in self._query(f"SELECT id, session_id, name, kind, created_at, deleted_at FROM policies{where} ORDER BY id")]

    def delete_policy(self, policy_id: int) -> None:
        self._soft_delete("policies", policy_id)

    def add_rollout(
        self,
        policy_id: int,
        episode_id: int | None = None,
        iteration: int = 0,
        parameters: bytes | None = None,
        outcome: dict | None = None,
        cost: float | None = None,
        session_id: int | None = None,
    ) -> int:
        return self._execute(
            "INSERT INTO rollouts (session_id, policy_id, episode_id, iteration, parameters, outcome_json, cost, created_at)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, policy_id, episode_id, iteration, parameters, json.dumps(outcome or {}), cost, utc_now()),
        ).lastrowid

    def list_rollouts(self, policy_id: int | None = None, include_deleted: bool = False) -> list[dict]:
        clauses, params = [], []
        if not include_deleted:
            clauses.append("deleted_at IS NULL")
        if policy_id is not None:
            clauses.append("policy_id = ?")
            params.append(policy_id)
        where = f" WHERE {' AND '.join(clauses)}" if clauses else ""
        return [dict(r) for r in self._query(f"SELECT * FROM rollouts{where} ORDER BY id", params)]

    def delete_rollout(self, rollout_id: int) -> None:
        self._soft_delete("rollouts", rollout_id)

    # --- operator entries (append-only) -------------------------------------
    def add_operator_entry(
        self,
        kind: str,
        value: float | None = None,
        unit: str = "",
        text: str = "",
        operator: str = "",
        session_id: int | None = None,
        episode_id: int | None = None,
        rollout_id: int | None = None,
        entered_at: str | None = None,
    ) -> int:
        """Record an entry (e.g. ``kind='chip_weight', value=1.8, unit='g'``); committed when this returns."""
        if not kind:
            raise StoreError("an operator entry needs a kind")
        if value is not None and not unit:
            raise StoreError(f"operator entry {kind!r} has a value {value} but no unit")
        return self._execute(
            "INSERT INTO operator_entries (session_id, episode_id, rollout_id, kind, value, unit, text, entered_at, operator)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, episode_id, rollout_id, kind, value, unit, text, entered_at or utc_now(), operator),
        ).lastrowid

    def correct_operator_entry(
        self,
        entry_id: int,
        reason: str,
        value: float | None = None,
        unit: str | None = None,
        text: str | None = None,
        operator: str = "",
        retract: bool = False,
    ) -> int:
        """A new row that supersedes ``entry_id`` (which must be the current one of its chain)."""
        if not reason:
            raise StoreError("a correction needs a reason")
        old = self._entry(entry_id)
        newer = self._query("SELECT id FROM operator_entries WHERE supersedes_id = ?", (entry_id,))
        if newer:
            raise StoreError(f"operator entry {entry_id} is already superseded by entry {newer[0][0]}: correct that one")
        new_unit = old.unit if unit is None else unit
        new_value = old.value if value is None else value
        if new_value is not None and not new_unit and not retract:
            raise StoreError(f"correction of entry {entry_id} has a value but no unit")
        return self._execute(
            "INSERT INTO operator_entries (session_id, episode_id, rollout_id, kind, value, unit, text, entered_at, operator,"
            " supersedes_id, reason, retracted) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                old.session_id,
                old.episode_id,
                old.rollout_id,
                old.kind,
                new_value,
                new_unit,
                old.text if text is None else text,
                utc_now(),
                operator,
                entry_id,
                reason,
                int(retract),
            ),
        ).lastrowid

    def _entry(self, entry_id: int) -> OperatorEntry:
        rows = self._query("SELECT * FROM operator_entries WHERE id = ?", (entry_id,))
        if not rows:
            raise StoreError(f"no operator entry {entry_id}")
        return _operator_entry(rows[0])

    def current_operator_entries(self, kind: str | None = None, rollout_id: int | None = None) -> list[OperatorEntry]:
        clauses, params = [], []
        if kind is not None:
            clauses.append("kind = ?")
            params.append(kind)
        if rollout_id is not None:
            clauses.append("rollout_id = ?")
            params.append(rollout_id)
        where = f" WHERE {' AND '.join(clauses)}" if clauses else ""
        return [_operator_entry(r) for r in self._query(f"SELECT * FROM current_operator_entries{where} ORDER BY id", params)]

    def operator_entry_history(self, entry_id: int) -> list[OperatorEntry]:
        """The whole chain containing ``entry_id``, oldest first (the audit trail)."""
        first = self._entry(entry_id)
        while first.supersedes_id is not None:
            first = self._entry(first.supersedes_id)
        chain = [first]
        while True:
            rows = self._query("SELECT * FROM operator_entries WHERE supersedes_id = ?", (chain[-1].id,))
            if not rows:
                return chain
            chain.append(_operator_entry(rows[0]))


def stored_path(path: str | Path, data_dir: Path) -> str:
    """How an episode path is stored: relative to ``data_dir`` when inside it."""
    p = Path(path)
    if p.is_absolute():
        try:
            return PurePosixPath(*p.relative_to(data_dir).parts).as_posix()
        except ValueError:
            try:
                return PurePosixPath(*p.resolve().relative_to(data_dir.resolve()).parts).as_posix()
            except (ValueError, OSError):
                return str(p)
    return PurePosixPath(*p.parts).as_posix()


def _relativize_episode_paths(conn: sqlite3.Connection, data_dir: Path) -> int:
    """Rewrite absolute episode paths of older versions relative to the data
    directory: those inside it, and those of a data directory since moved
    (from their last ``recordings`` folder on). Returns the rows changed."""
    rows = conn.execute("SELECT id, path FROM episodes WHERE path LIKE '/%' OR path LIKE '_:%'").fetchall()
    changes = []
    for row_id, path in rows:
        relative = stored_path(path, data_dir)
        if Path(relative).is_absolute():
            parts = Path(path).parts
            if RECORDINGS_COMPONENT not in parts[:-1]:
                continue  # a file the user keeps elsewhere: left as it is
            last = len(parts) - 1 - parts[::-1].index(RECORDINGS_COMPONENT, 1)
            relative = PurePosixPath(*parts[last:]).as_posix()
        changes.append((relative, row_id))
    if changes:
        conn.execute("BEGIN IMMEDIATE")
        conn.executemany("UPDATE episodes SET path = ? WHERE id = ?", changes)
        conn.execute("COMMIT")
    return len(changes)


def list_backups(data_dir: str | Path) -> list[Path]:
    """The store's backups, oldest first."""
    return sorted((Path(data_dir) / BACKUP_DIR).glob("appliance-*.sqlite"))


def damaged_message(data_dir: Path, error: Exception) -> str:
    """One line: which file is damaged, that the recordings are safe, how to restore."""
    db = data_dir / DATABASE_NAME
    aside = [str(db)] + [str(p) for p in (db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")) if p.exists()]
    damaged = data_dir / "damaged"
    backups = list_backups(data_dir)
    if backups:
        restore = (f"to restore it as it was at the last start: mkdir -p {damaged} && mv {' '.join(aside)} {damaged}/ "
                   f"&& cp {backups[-1]} {db}")
    else:
        restore = (f"there is no backup yet: mkdir -p {damaged} && mv {' '.join(aside)} {damaged}/ starts an empty "
                   "store (the recordings stay)")
    return (f"the session store {db} is damaged ({error}); the recordings in {data_dir / RECORDINGS_COMPONENT} "
            f"are untouched; {restore}")


def _episode(row: sqlite3.Row) -> EpisodeRow:
    d = dict(row)
    d["metadata"] = json.loads(d.pop("metadata_json"))
    d["tags"] = json.loads(d.pop("tags_json"))
    return EpisodeRow(**d)


def _operator_entry(row: sqlite3.Row) -> OperatorEntry:
    d = dict(row)
    d["retracted"] = bool(d["retracted"])
    return OperatorEntry(**d)
