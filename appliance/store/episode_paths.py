"""Episode paths, stored relative to the data directory (so a copied or moved data directory
keeps working); absolute paths written by older versions are rewritten at open."""
from __future__ import annotations

import sqlite3
from pathlib import Path, PurePosixPath

RECORDINGS_COMPONENT = "recordings"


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


def relativize_episode_paths(conn: sqlite3.Connection, data_dir: Path) -> int:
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
