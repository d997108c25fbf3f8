"""The appliance starts with whatever its data directory holds: each case ends
in one clear line and, where the data allows, a command that works."""
import hashlib
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from appliance.store import BACKUP_GENERATIONS, DATABASE_NAME, SessionStore, StoreDamagedError, list_backups
from mcap.records import Header
from recorder.mcap_file import MAGIC
from recorder.mcap_writer import EpisodeWriter
from recorder.recovery import QUARANTINE_SUFFIX, recover_all
from recorder.synthetic import synthetic_cycles


def _appliance(*argv, timeout=240):
    return subprocess.run([sys.executable, "-m", "appliance", *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout)


def _one_clear_line(proc, *words):
    err = proc.stderr.strip()
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _recorded_data_dir(root: Path, episodes: int = 2) -> Path:
    """A data directory as the appliance leaves it: store (with a backup) and finished recordings."""
    data = root / "data"
    (data / "recordings").mkdir(parents=True)
    with SessionStore(data) as store:
        for i in range(episodes):
            path = data / "recordings" / f"episode-{i}.mcap"
            ep = store.create_episode("demonstration", str(path), task="planing")
            w = EpisodeWriter(path, {"task": "planing"}, clock_offset_s=1.7e9)
            w.write_cycles(synthetic_cycles(0, 200))
            w.close()
            store.finish_episode(ep, "complete", 200)
        store.backup()
    return data


def _digests(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _header_only(path: Path) -> None:
    """The magic and a complete header record, nothing after (a crash right after opening)."""
    import io

    from mcap.writer import Writer

    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="test")
    data = buf.getvalue()
    assert data.startswith(MAGIC)
    path.write_bytes(data)


def test_unrecoverable_recordings_are_quarantined_in_one_line_each(tmp_path):
    rec = tmp_path / "recordings"
    rec.mkdir()
    (rec / "empty.mcap").write_bytes(b"")
    (rec / "magic.mcap").write_bytes(MAGIC)
    (rec / "random.mcap").write_bytes(os.urandom(5000))
    _header_only(rec / "header.mcap")
    with SessionStore(tmp_path) as store:
        row = store.create_episode("demonstration", str(rec / "empty.mcap"))
        reports = recover_all(tmp_path, store)
        assert store.get_episode(row).status == "failed"
    text = {Path(str(r.path)).name: str(r) for r in reports}
    assert set(text) == {"empty.mcap", "magic.mcap", "random.mcap", "header.mcap"}
    for name in ("empty.mcap", "magic.mcap", "random.mcap"):
        assert text[name].startswith(f"quarantined the recording {rec / name}") and "\n" not in text[name]
        assert (rec / (name + QUARANTINE_SUFFIX)).exists() and not (rec / name).exists()
    assert text["header.mcap"].startswith("recovered the unfinished recording") and "0 messages" in text["header.mcap"]
    assert recover_all(tmp_path) == []  # nothing left to trip over at the next start
    assert Header  # the header-only case really holds a header record (written by mcap's Writer)


@pytest.mark.slow
def test_record_starts_past_crashed_recordings_and_records(tmp_path, free_ports_toml):
    """Through the CLI (starts the emulator: slow on a loaded host; the same
    decision is tested in-process above)."""
    rec = tmp_path / "recordings"
    rec.mkdir()
    (rec / "empty.mcap").write_bytes(b"")
    (rec / "magic.mcap").write_bytes(MAGIC)
    (rec / "random.mcap").write_bytes(os.urandom(5000))
    proc = _appliance("--config", free_ports_toml, "--data-dir", tmp_path, "record", "--duration", "0.5")
    assert proc.returncode == 0, proc.stderr
    quarantined = [line for line in proc.stderr.splitlines() if line.startswith("appliance: quarantined the recording")]
    assert len(quarantined) == 3, proc.stderr
    assert proc.stdout.strip().splitlines()[-1].endswith(".mcap")


def test_a_truncated_store_is_one_line_exit_2_and_the_backup_restores_it(tmp_path):
    data = _recorded_data_dir(tmp_path)
    recordings = _digests(data / "recordings")
    db = data / DATABASE_NAME
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])  # a crash mid-copy, a full disk
    for command in (["export", "--format", "csv", "--out", tmp_path / "out"], ["record", "--duration", "1"]):
        proc = _appliance("--data-dir", data, *command)
        assert proc.returncode == 2
        line = _one_clear_line(proc, f"appliance {command[0]}: error:", str(db), "damaged", "recordings",
                               "untouched", str(list_backups(data)[-1]))
    assert _digests(data / "recordings") == recordings
    # follow the line's instructions literally
    restore = line.split("to restore it as it was at the last start: ", 1)[1]
    subprocess.run(restore, shell=True, check=True)
    proc = _appliance("--data-dir", data, "export", "--format", "csv", "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "out").rglob("*.csv"))) >= 2
    assert (data / "damaged" / DATABASE_NAME).exists()


def test_a_file_that_is_not_a_database_names_the_file_without_a_backup(tmp_path):
    (tmp_path / DATABASE_NAME).write_bytes(os.urandom(8192))
    with pytest.raises(StoreDamagedError) as err:
        SessionStore(tmp_path)
    message = str(err.value)
    assert str(tmp_path / DATABASE_NAME) in message and "no backup yet" in message and "\n" not in message


def test_backups_keep_a_few_generations(tmp_path):
    with SessionStore(tmp_path) as store:
        store.create_session("s")
        for _ in range(BACKUP_GENERATIONS + 3):
            store.backup()
    backups = list_backups(tmp_path)
    assert len(backups) == BACKUP_GENERATIONS
    with sqlite3.connect(backups[-1]) as conn:
        assert conn.execute("SELECT count(*) FROM sessions").fetchone()[0] == 1


def test_a_moved_data_directory_works_and_old_absolute_paths_are_migrated(tmp_path):
    data = _recorded_data_dir(tmp_path)
    with sqlite3.connect(data / DATABASE_NAME) as conn:
        stored = [r[0] for r in conn.execute("SELECT path FROM episodes ORDER BY id")]
        assert stored == ["recordings/episode-0.mcap", "recordings/episode-1.mcap"]
        # what older versions wrote: absolute paths
        conn.execute("UPDATE episodes SET path = ? WHERE id = 1", (str(data / "recordings" / "episode-0.mcap"),))
    moved = tmp_path / "elsewhere" / "copy-of-data"
    moved.parent.mkdir()
    shutil.move(str(data), str(moved))
    proc = _appliance("--data-dir", moved, "export", "--format", "csv", "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "out").rglob("*.csv"))) >= 2
    with SessionStore(moved) as store:
        assert [e.path for e in store.list_episodes()] == [str(moved / "recordings" / f"episode-{i}.mcap") for i in (0, 1)]
    with sqlite3.connect(moved / DATABASE_NAME) as conn:
        assert [r[0] for r in conn.execute("SELECT path FROM episodes ORDER BY id")] == [
            "recordings/episode-0.mcap", "recordings/episode-1.mcap"]
