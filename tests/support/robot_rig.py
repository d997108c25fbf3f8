"""A robot path rig: the FRI link process and the emulator process talking
FRI 1.0 over real loopback UDP, with the emulated ATI sensor polled by the
link over socketcand.

``Rig`` builds LinkProcess + EmulatorProcess directly (not through the
Appliance) so a test can hand the emulated KRC lenient quality thresholds;
faults are injected at run time over the emulator's control channel.
"""
from __future__ import annotations

import socket
import time

import numpy as np

from drivers.ati.connect import FtConnection
from drivers.fri.link import LinkConfig
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits
from drivers.types import CYCLE_SAMPLE_DTYPE, LinkMode
from sim.control import EmulatorControl
from sim.emulator import EmulatorConfig, EmulatorProcess
from sim.krc import KrcConfig
from sim.krc_quality import QualityConfig

LOOPBACK = "127.0.0.1"
CYCLE_S = 0.001
POS = [3, 7, 11]  # translation elements of an FRI 12-float frame


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((LOOPBACK, 0))
        return sock.getsockname()[1]


def lenient_quality(deadline_s: float = 0.02) -> QualityConfig:
    """Grading that tolerates a loaded 2-core machine's latency and jitter
    (up to ``deadline_s``) but still grades lost answers: the answer rate
    thresholds stay at their defaults (PERFECT 0.99, OK 0.95, BAD 0.70)."""
    base = QualityConfig.for_cycle(CYCLE_S)
    return QualityConfig.for_cycle(
        CYCLE_S,
        deadline_s=deadline_s,
        perfect=type(base.perfect)(0.99, deadline_s, deadline_s, 0.01),
        ok=type(base.ok)(0.95, deadline_s, deadline_s, 0.10),
        bad=type(base.bad)(0.70, deadline_s, deadline_s, 0.30),
    )


class SampleLog:
    """Every per-cycle sample the link published since it was made."""

    def __init__(self, client):
        self._reader = client.samples()
        self._chunks: list[np.ndarray] = []

    def read(self) -> np.ndarray:
        chunk = self._reader.read()
        if len(chunk):
            self._chunks.append(chunk)
        assert self._reader.lost == 0, f"the sample reader fell behind and lost {self._reader.lost} samples"
        return self.samples

    @property
    def samples(self) -> np.ndarray:
        if len(self._chunks) > 1:
            self._chunks = [np.concatenate(self._chunks)]
        return self._chunks[0] if self._chunks else np.empty(0, CYCLE_SAMPLE_DTYPE)

    def krc_time_s(self, timeout_s: float = 10.0) -> float:
        """The KRC time of the newest sample (waits for a first one)."""
        deadline = time.monotonic() + timeout_s
        while not len(self.read()):
            assert time.monotonic() < deadline, f"no sample from the link within {timeout_s} s"
            time.sleep(0.002)
        return float(self.samples["krc_time_s"][-1])

    def until_krc_time(self, t_s: float, timeout_s: float = 60.0) -> np.ndarray:
        """Read until a sample's KRC time reaches ``t_s`` (simulated seconds)."""
        deadline = time.monotonic() + timeout_s
        while self.krc_time_s() < t_s:
            assert time.monotonic() < deadline, f"KRC time {self.krc_time_s():.3f} s did not reach {t_s:.3f} s"
            time.sleep(0.01)
        return self.samples


class Rig:
    """Emulator process (KRC + F/T sensor + control channel) and link process."""

    def __init__(
        self,
        *,
        lockstep: bool,
        quality: QualityConfig | None = None,
        limits: SafetyLimits | None = None,
    ):
        if limits is None:
            # A loaded machine can pause a lockstep emulator for longer than
            # the real-time link-loss timeout; that is not what these tests probe.
            limits = SafetyLimits(link_loss_timeout_s=1.0) if lockstep else SafetyLimits()
        port = free_udp_port()
        self.emulator = EmulatorProcess(
            EmulatorConfig(
                remote=(LOOPBACK, port),
                scene="planing",
                lockstep=lockstep,
                control_port=0,
                ft_port=0,
                krc=KrcConfig(cycle_s=CYCLE_S, quality=quality),
            )
        ).start(timeout_s=60.0)
        self.link = None
        self.control = None
        self.home_frame: np.ndarray | None = None  # the TCP frame when CMD was first reached
        try:
            host, ft_port = self.emulator.ft_address
            ft = FtConnection(protocol="netcanoem", interface="socketcand", channel="can0", host=host, port=ft_port)
            config = LinkConfig(listen_port=port, limits=limits, ft=ft)
            self.link = LinkProcess(config, sample_capacity=1 << 16, setpoint_capacity=1 << 14).start(timeout_s=30.0)
            self.client = self.link.client()
            self.control = EmulatorControl(port=self.emulator.control_address[1], timeout_s=2.0)
        except Exception:
            self.close()
            raise

    def hold(self, timeout_s: float = 30.0):
        """HOLD and wait until the KRC is in CMD; returns the LinkStatus."""
        self.client.set_mode(LinkMode.HOLD)
        st = self.client.wait_commanding(timeout_s)
        if self.home_frame is None:
            self.home_frame = st.msr_cart_pos.copy()
        return st

    def wait_cycles(self, n: int, timeout_s: float = 30.0):
        start = self.client.status().cycles
        return self.client.wait_until(lambda s: s.cycles >= start + n, timeout_s, f"{n} more cycles")

    def position_m(self) -> np.ndarray:
        return self.client.status().msr_cart_pos[POS].copy()

    def close(self) -> None:
        if self.control is not None:
            self.control.close()
        if self.link is not None:
            self.link.stop()
        self.emulator.stop()
