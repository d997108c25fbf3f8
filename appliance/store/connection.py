"""What every table of the session store shares: the connection, its lock and the data
directory, and one committed transaction per write (``synchronous=FULL``: on disk when the
call returns)."""
from __future__ import annotations

import datetime as _dt
import sqlite3
import threading
from pathlib import Path
from typing import Iterable

from appliance.sqlite_transaction import execute_committed, query
from appliance.store.errors import StoreError


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


class StoreConnection:
    """The base of the store's tables; :class:`appliance.store.SessionStore` opens the connection."""

    data_dir: Path
    _conn: sqlite3.Connection
    _lock: threading.Lock

    def _execute(self, sql: str, params: Iterable = ()) -> sqlite3.Cursor:
        return execute_committed(self._conn, self._lock, sql, params, StoreError, "store")

    def _query(self, sql: str, params: Iterable = ()) -> list[sqlite3.Row]:
        return query(self._conn, self._lock, sql, params)

    def _soft_delete(self, table: str, row_id: int) -> None:
        cursor = self._execute(f"UPDATE {table} SET deleted_at = ? WHERE id = ? AND deleted_at IS NULL", (utc_now(), row_id))
        if cursor.rowcount == 0:
            raise StoreError(f"no {table[:-1]} {row_id} to delete (unknown or already deleted)")
