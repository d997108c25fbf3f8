"""Fixtures for the link tests: an in-process FriLink on an ephemeral
loopback port and a FakeKrc talking to it in lockstep."""

import pytest

from drivers.fri.link import LinkConfig
from drivers.fri.safety import SafetyLimits
from tests.support.link_bench import LinkBench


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

