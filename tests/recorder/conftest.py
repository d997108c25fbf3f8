"""Shared fixtures: one live 30 s recording of synthetic 1 kHz cycles, reused by several tests."""
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from appliance.store import SessionStore
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE
from recorder.recorder import Recorder, RecorderStatus
from recorder.synthetic import SyntheticLink

LIVE_SECONDS = 30.0


@dataclass
class LiveRecording:
    path: Path
    data_dir: Path
    episode_id: int
    t_start_s: float  # the synthetic link's t0: cycle k has t_host_s = t_start_s + k / 1000
    cycles_published: int
    status: RecorderStatus
    store: SessionStore


@pytest.fixture(scope="session")
def live_recording(tmp_path_factory) -> LiveRecording:
    data_dir = tmp_path_factory.mktemp("live")
    ring = ShmRing(CYCLE_SAMPLE_DTYPE, 4096, create=True)
    store = SessionStore(data_dir)
    link = SyntheticLink(ring).start()
    try:
        recorder = Recorder(data_dir, store, ring=ring)
        episode = recorder.start_episode(
            "demonstration",
            task="planing",
            board="oak-1",
            metadata={"operator": "tester", "calibration_file": "/lab/cal/ft-2026-12-01.json", "policy_parameters": {"n_basis": 14}},
        )
        deadline = time.monotonic() + LIVE_SECONDS
        recorder.add_event("operator_entry", {"chip_weight": 1.8, "unit": "g"})
        while time.monotonic() < deadline:
            time.sleep(0.1)
        path = recorder.stop({"label": "live"})
        status = recorder.status()
    finally:
        published = link.stop()
        ring.close()
    return LiveRecording(path, data_dir, episode.id, link.t_start_s, published, status, store)
