"""Backups of the session store and what to do when its file is damaged.

:meth:`SessionStore.backup` copies the database with SQLite's online backup API at every
appliance start; the newest :data:`BACKUP_GENERATIONS` are kept under ``backups/``. A damaged
file is never repaired in place: :func:`damaged_message` tells the operator how to set it
aside and restore the newest backup (the recordings are never touched).
"""
from __future__ import annotations

import datetime as _dt
import os
import sqlite3
import threading
from pathlib import Path

from appliance.store.episode_paths import RECORDINGS_COMPONENT
from appliance.store.schema import DATABASE_NAME

BACKUP_DIR = "backups"
BACKUP_GENERATIONS = 5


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


def backup_database(conn: sqlite3.Connection, lock: threading.Lock, data_dir: Path, generations: int) -> Path:
    """Copy the database of ``conn`` with SQLite's online backup API into
    ``backups/appliance-<UTC time>.sqlite``; keep the newest ``generations``."""
    folder = data_dir / BACKUP_DIR
    folder.mkdir(exist_ok=True)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S_%fZ")
    dest = folder / f"appliance-{stamp}.sqlite"
    tmp = dest.with_name(dest.name + ".tmp")
    with lock:
        target = sqlite3.connect(tmp)
        try:
            conn.backup(target)
        finally:
            target.close()
    os.replace(tmp, dest)  # a crash mid-backup never leaves a half file named like a backup
    for old in list_backups(data_dir)[:-generations]:
        old.unlink(missing_ok=True)
    return dest
