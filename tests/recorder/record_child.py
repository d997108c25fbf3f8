"""Child process for the kill -9 test: records synthetic 1 kHz cycles until killed.

Prints one JSON line {"path", "t_start_s", "first_cycle"} once the episode file exists.
"""
import json
import sys
import time

from appliance.store import SessionStore
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE
from recorder.recorder import Recorder
from recorder.synthetic import SyntheticLink


def main(data_dir: str) -> None:
    ring = ShmRing(CYCLE_SAMPLE_DTYPE, 4096, create=True)
    link = SyntheticLink(ring).start()
    recorder = Recorder(data_dir, SessionStore(data_dir), ring=ring)
    episode = recorder.start_episode("demonstration", task="kill test", board="none")
    print(json.dumps({"path": str(episode.path), "t_start_s": link.t_start_s}), flush=True)
    while True:
        time.sleep(1.0)


if __name__ == "__main__":
    main(sys.argv[1])
