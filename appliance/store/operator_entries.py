"""The operator entries (chip weights and other entries, with unit and time): append-only.

Triggers reject UPDATE and DELETE: a correction is a new row that ``supersedes`` the old one
and says why; the current value of an entry is the newest row of its chain (the view
``current_operator_entries``). An entry is on disk when
:meth:`OperatorEntriesTable.add_operator_entry` returns (``synchronous=FULL``).
"""
from __future__ import annotations

import sqlite3
from dataclasses import dataclass

from appliance.store.connection import StoreConnection, utc_now
from appliance.store.errors import StoreError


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


def _operator_entry(row: sqlite3.Row) -> OperatorEntry:
    d = dict(row)
    d["retracted"] = bool(d["retracted"])
    return OperatorEntry(**d)


class OperatorEntriesTable(StoreConnection):
    """Part of :class:`appliance.store.SessionStore`."""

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
