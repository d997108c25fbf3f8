"""Fixtures for the link tests: an in-process FriLink on an ephemeral
loopback port and a FakeKrc talking to it in lockstep."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fri_fake_krc import FakeKrc  # noqa: E402

from drivers.fri.link import FriLink, LinkConfig  # noqa: E402
from drivers.fri.safety import SafetyLimits  # noqa: E402
from drivers.ring import ShmRing  # noqa: E402
from drivers.types import CYCLE_SAMPLE_DTYPE, SETPOINT_DTYPE  # noqa: E402


class LinkBench:
    """A link, its rings and a fake KRC, stepped one cycle at a time."""

    def __init__(self, config: LinkConfig):
        self.samples = ShmRing(CYCLE_SAMPLE_DTYPE, 4096, create=True)
        self.setpoints = ShmRing(SETPOINT_DTYPE, 1024, create=True)
        self.link = FriLink(config, sample_ring=self.samples, setpoint_ring=self.setpoints)
        self.krc = FakeKrc(self.link.address)

    def cycle(self):
        """One measurement -> one answer; returns the decoded command."""
        self.krc.send()
        assert self.link.poll(), "the link did not answer a valid measurement"
        return self.krc.receive()

    def run(self, n: int):
        cmd = None
        for _ in range(n):
            cmd = self.cycle()
        return cmd

    def close(self):
        self.krc.close()
        self.link.close()
        self.samples.close()
        self.setpoints.close()


@pytest.fixture
def make_bench():
    benches = []

    def make(**overrides):
        limits = overrides.pop("limits", SafetyLimits())
        config = LinkConfig(listen_port=0, limits=limits, **overrides)
        bench = LinkBench(config)
        benches.append(bench)
        return bench

    yield make
    for bench in benches:
        bench.close()


@pytest.fixture
def bench(make_bench):
    return make_bench()

