"""One SQL statement as one committed SQLite transaction, shared by the session store and
the trial store (both keep an autocommit connection, ``isolation_level=None``, behind a lock).

``BEGIN IMMEDIATE`` takes the write lock at the start, so a concurrent writer waits (up to
the connection's timeout) instead of failing at COMMIT; any error rolls back and is raised
as the caller's own error class, the SQLite message kept.
"""
from __future__ import annotations

import sqlite3
import threading
from typing import Iterable


def execute_committed(conn: sqlite3.Connection, lock: threading.Lock, sql: str, params: Iterable,
                      error: type[Exception], prefix: str) -> sqlite3.Cursor:
    """Run ``sql`` with ``params`` in its own transaction on ``conn`` (holding ``lock``);
    on a SQLite error roll back and raise ``error(f"{prefix}: {message}")``."""
    with lock:
        try:
            conn.execute("BEGIN IMMEDIATE")
            cursor = conn.execute(sql, tuple(params))
            conn.execute("COMMIT")
            return cursor
        except sqlite3.Error as exc:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise error(f"{prefix}: {exc}") from exc


def query(conn: sqlite3.Connection, lock: threading.Lock, sql: str, params: Iterable = ()) -> list[sqlite3.Row]:
    """Every row of one read on ``conn`` (holding ``lock``)."""
    with lock:
        return conn.execute(sql, tuple(params)).fetchall()
