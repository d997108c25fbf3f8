"""Every recording kind opens in `rosbags` (a pure-Python rosbag2 reader, not the project's own) and every
message decodes: demonstrations, rollouts, calibrations and a file recovered after a crash."""
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from appliance.store import SessionStore
from recorder import channels as ch
from recorder.recorder import EPISODE_KINDS, Recorder
from recorder.recovery import recover
from recorder.synthetic import synthetic_cycles


class _ListSource:
    """A cycle source handing out prepared batches (what a ring reader does)."""

    lost = 0

    def __init__(self, batches):
        self._batches = list(batches)

    def read(self, max_records=None):
        return self._batches.pop(0) if self._batches else synthetic_cycles(0, 0)


def decode_with_rosbags(path: Path) -> dict[str, list]:
    """topic -> decoded messages, through rosbags' AnyReader with the ROS 2 Humble type store."""
    decoded: dict[str, list] = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, _, raw in reader.messages():
            decoded.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return decoded


def _message_counts(path: Path) -> dict[str, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("kinds")
    store = SessionStore(data_dir)
    recorder = Recorder(data_dir, store, sync_period_s=0.01, poll_period_s=0.005)
    paths = {}
    for i, kind in enumerate(EPISODE_KINDS):
        records = synthetic_cycles(10_000 * i, 1500, t0_s=100.0 + i)
        batches = [records[k : k + 300] for k in range(0, 1500, 300)]
        recorder.start_episode(kind, task=f"task-{kind}", board="oak-1",
                               metadata={"operator": "tester", "calibration_file": "/lab/ft_calibration_X.json"},
                               source=_ListSource(batches))
        recorder.add_event("operator_entry", {"chip_weight_g": 1.8, "unit": "g"})
        while recorder.status().cycles < 1500:
            time.sleep(0.005)
        paths[kind] = recorder.stop({"stopped_by": "test"})
    yield paths, store
    store.close()


@pytest.mark.parametrize("kind", EPISODE_KINDS)
def test_every_message_of_every_kind_decodes_with_rosbags(recordings, kind):
    paths, _ = recordings
    decoded = decode_with_rosbags(paths[kind])
    assert {topic: len(messages) for topic, messages in decoded.items()} == _message_counts(paths[kind])
    assert set(decoded) == {c.topic for c in (*ch.CDR_CHANNELS, *ch.MESSAGE_CHANNELS)}
    cycles = decoded[ch.LINK_CYCLES.topic]
    assert len(cycles) == 1500 and [m.cycle for m in cycles] == sorted(m.cycle for m in cycles)
    np.testing.assert_allclose([m.controller_time_s for m in cycles], np.arange(1500) * 1e-3, atol=1e-12)
    assert len(decoded[ch.FT_FILTERED.topic]) == len(decoded[ch.FT_RAW.topic]) == 1350  # every 10th cycle has no sample
    assert decoded[ch.FT_FILTERED_BASE.topic][0].header.frame_id == "base"
    events = decoded[ch.EVENTS.topic]
    entry = next(e for e in events if e.kind == "operator_entry")
    assert {v.key: v.value for v in entry.values} == {"chip_weight_g": "1.8", "unit": "g"}
    status = decoded[ch.LINK_STATISTICS.topic][-1].status[0]
    assert status.name == "appliance/link" and status.level == 0


@pytest.mark.parametrize("kind", EPISODE_KINDS)
def test_the_episode_metadata_is_an_mcap_metadata_record(recordings, kind):
    paths, store = recordings
    with open(paths[kind], "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    episode = metadata["episode"]
    assert (episode["kind"], episode["task"], episode["board"], episode["operator"]) == (kind, f"task-{kind}", "oak-1", "tester")
    assert episode["calibration_id"] == "ft_calibration_X"
    assert json.loads(metadata["episode_end"]["cycles"]) == 1500
    stored = [row.kind for row in store.list_episodes()]
    assert (kind in stored) == (kind != "calibration")  # the calibration file, not the store, names a calibration


def test_a_recovered_recording_decodes_with_rosbags(recordings, tmp_path):
    paths, _ = recordings
    source = paths["demonstration"]
    cut = tmp_path / "cut.mcap"
    data = source.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])  # a crash: no summary, no footer, a torn chunk
    report = recover(cut)
    assert report.messages > 0
    decoded = decode_with_rosbags(cut)
    assert sum(len(m) for m in decoded.values()) == report.messages
    assert ch.LINK_CYCLES.topic in decoded and ch.FT_FILTERED.topic in decoded
    shutil.rmtree(tmp_path, ignore_errors=True)
