"""Fixtures for the link tests: an in-process FriLink on an ephemeral
loopback port and a FakeKrc talking to it in lockstep."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from link_bench import LinkBench  # noqa: E402

from drivers.fri.link import LinkConfig  # noqa: E402
from drivers.fri.safety import SafetyLimits  # noqa: E402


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

