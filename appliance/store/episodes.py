"""The episodes table: recorded demonstrations and rollouts, their status, labels and flags.

Paths are stored relative to the data directory and read back absolute
(appliance/store/episode_paths.py).
"""
from __future__ import annotations

import dataclasses
import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from appliance.store.connection import StoreConnection, utc_now
from appliance.store.episode_paths import stored_path
from appliance.store.errors import StoreError

EPISODE_KINDS = ("demonstration", "rollout")
EPISODE_STATUSES = ("recording", "complete", "recovered", "failed")
FLAG_TAG = "flag:"  # an episode tag that marks it as not an ordinary recording (with the reason)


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


def _episode(row: sqlite3.Row) -> EpisodeRow:
    d = dict(row)
    d["metadata"] = json.loads(d.pop("metadata_json"))
    d["tags"] = json.loads(d.pop("tags_json"))
    return EpisodeRow(**d)


class EpisodesTable(StoreConnection):
    """Part of :class:`appliance.store.SessionStore`."""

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
