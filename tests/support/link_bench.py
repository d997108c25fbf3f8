"""An in-process FriLink on an ephemeral loopback port, its rings, and a
FakeKrc talking to it in lockstep."""

from drivers.fri.link import FriLink, LinkConfig
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, SETPOINT_DTYPE
from tests.support.fri_fake_krc import FakeKrc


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
