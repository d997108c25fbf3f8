"""The session store: one embedded SQLite database (WAL) beside the recordings.

:class:`SessionStore` opens it and holds the tables, one module each: sessions, episodes,
policies and rollouts, operator entries (append-only). Every public method is one committed
transaction (``synchronous=FULL``). Deleting sessions, episodes, policies and rollouts is a
soft delete (``deleted_at``). Opening migrates an older schema (appliance/store/schema.py)
and rewrites old absolute episode paths (appliance/store/episode_paths.py).

A damaged database file (truncated, "database disk image is malformed") raises
:class:`StoreDamagedError`, whose message names the file and how to restore it from the
backups that :meth:`SessionStore.backup` takes at every appliance start
(appliance/store/backups.py). The recordings are never touched.
"""
from __future__ import annotations

import sqlite3
import threading
from pathlib import Path
from typing import Any

from appliance.store.backups import BACKUP_GENERATIONS, backup_database, damaged_message
from appliance.store.episode_paths import relativize_episode_paths
from appliance.store.episodes import EpisodesTable
from appliance.store.errors import StoreDamagedError, StoreError, StoreUnavailableError
from appliance.store.operator_entries import OperatorEntriesTable
from appliance.store.policies import PoliciesTable
from appliance.store.schema import DATABASE_NAME, migrate
from appliance.store.sessions import SessionsTable


class SessionStore(SessionsTable, EpisodesTable, PoliciesTable, OperatorEntriesTable):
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
            self.migrated_from = migrate(self._conn)
            relativize_episode_paths(self._conn, self.data_dir)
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
        return backup_database(self._conn, self._lock, self.data_dir, generations)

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
