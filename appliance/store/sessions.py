"""The sessions table: one row per session of work (name, operator, configuration, notes)."""
from __future__ import annotations

import json

from appliance.store.connection import StoreConnection, utc_now


class SessionsTable(StoreConnection):
    """Part of :class:`appliance.store.SessionStore`."""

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
