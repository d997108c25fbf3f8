"""kill -9 during a recording, then start-up recovery: all but at most the last 0.2 s survive."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from appliance.store import SessionStore
from recorder.mcap_writer import EpisodeWriter
from recorder.reader import load_episode
from recorder.recovery import find_unfinished, is_unfinished, recover, recover_all
from recorder.synthetic import synthetic_cycles

CHILD = Path(__file__).with_name("record_child.py")
REPO = Path(__file__).resolve().parents[2]


def test_kill_minus_9_then_recover(tmp_path):
    child = subprocess.Popen(
        [sys.executable, str(CHILD), str(tmp_path)], stdout=subprocess.PIPE, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}
    )
    try:
        started = json.loads(child.stdout.readline())
        time.sleep(3.0)
        t_kill = time.monotonic()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    path = Path(started["path"])
    assert find_unfinished(tmp_path) == [path]
    with pytest.raises(Exception):
        with open(path, "rb") as f:
            make_reader(f).get_summary().statistics  # no footer: the seeking reader cannot use it

    store = SessionStore(tmp_path)
    reports = recover_all(tmp_path, store)
    assert [r.path for r in reports] == [path] and reports[0].partial_path.exists()
    assert not is_unfinished(path) and find_unfinished(tmp_path) == []
    assert store.find_episode_by_path(path).status == "recovered"

    ep = load_episode(path)
    np.testing.assert_array_equal(np.diff(ep.cycle), 1)  # nothing missing before the cut
    t_last = started["t_start_s"] + ep.cycle[-1] * 1e-3
    lost_s = t_kill - t_last
    assert lost_s <= 0.2, f"recovery lost the last {lost_s:.3f} s"
    assert len(ep) >= 2500
    with open(path, "rb") as f:
        md = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert md["episode"]["task"] == "kill test" and "recovery" in md


def _finished_bytes(tmp_path) -> tuple[Path, int]:
    path = tmp_path / "src.mcap"
    w = EpisodeWriter(path, {"task": "t"}, clock_offset_s=1.7e9)
    for start in range(0, 1000, 100):
        w.write_cycles(synthetic_cycles(start, 100))
        w.sync()
    w.close()
    return path, path.stat().st_size


@pytest.mark.parametrize("keep_fraction", [0.35, 0.6, 0.93])
def test_truncated_file_keeps_every_whole_chunk(tmp_path, keep_fraction):
    path, size = _finished_bytes(tmp_path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(size * keep_fraction)])
    report = recover(cut)
    ep = load_episode(cut)
    # Each sync wrote one whole 100-cycle batch per chunk: a cut keeps a prefix of whole batches.
    assert len(ep) % 100 == 0 and len(ep) > 0
    np.testing.assert_array_equal(ep.cycle, np.arange(len(ep)))
    np.testing.assert_array_equal(ep.joint_position_rad, synthetic_cycles(0, len(ep))["msr_jnt_pos"])
    assert report.messages > 0 and report.truncated_bytes > 0 and report.stop_reason.startswith("truncated")


def test_finished_files_are_not_touched(tmp_path):
    path, _ = _finished_bytes(tmp_path)
    assert not is_unfinished(path) and recover_all(tmp_path) == []
