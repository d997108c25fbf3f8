"""The policies table (DMP parameters and weights, with their lineage) and the rollouts of
each policy (iteration, parameters, outcome, cost)."""
from __future__ import annotations

import json

from appliance.store.connection import StoreConnection, utc_now
from appliance.store.errors import StoreError


class PoliciesTable(StoreConnection):
    """Part of :class:`appliance.store.SessionStore`."""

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
