"""NetFtCanSensor against a test board built from the Net F/T CAN codec (virtual bus)."""

import threading

import can
import numpy as np
import pytest

from drivers.ati import netft_can_codec as c
from drivers.ati.errors import FtTimeoutError
from drivers.ati.netft_can import NetFtCanSensor

BASE = 0x100
COUNTS = (1200, -340, 5000, 25, -70, 3)  # Fx Fy Fz Tx Ty Tz, int16


class FakeNetFtBox:
    """Answers the short request with fixed counts and a running sample number."""

    def __init__(self, bus):
        self.bus = bus
        self.sample = 65534
        self.bias_requests = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is None or msg.arbitration_id != BASE:
                continue
            if bytes(msg.data) == b"\x02":
                self.sample = (self.sample + 1) & 0xFFFF
                first, second = c.encode_short_reply(COUNTS, status=0x0004, sample=self.sample)
                self.bus.send(can.Message(arbitration_id=BASE + 5, data=first, is_extended_id=False))
                self.bus.send(can.Message(arbitration_id=BASE + 6, data=second, is_extended_id=False))
            elif bytes(msg.data) == b"\x04":
                self.bias_requests += 1

    def stop(self):
        self._stop.set()
        self._thread.join()


@pytest.fixture
def box(bus_pair):
    fake = FakeNetFtBox(bus_pair[1])
    yield bus_pair[0], fake
    fake.stop()


def test_short_request_scaled_by_the_configured_counts(box):
    host_bus, fake = box
    layout = c.NetFtCanLayout(counts_per_force=50.0, counts_per_torque=500.0)
    sensor = NetFtCanSensor(host_bus, BASE, layout=layout)
    info = sensor.connect()
    assert info.protocol == "netft-can" and info.counts_per_force == 50.0
    sample = sensor.read(0.5)
    expected = np.array(COUNTS, float) / np.array([50, 50, 50, 500, 500, 500])
    assert np.all(np.abs(sample.wrench - expected) < 1e-12)
    assert sample.status == 4
    assert sample.counter == fake.sample  # the device's sample number
    assert sensor.read(0.5).counter == (sample.counter + 1) & 0xFFFF  # wraps at 16 bits


def test_device_bias_sends_the_bias_byte(box):
    host_bus, fake = box
    sensor = NetFtCanSensor(host_bus, BASE)
    sensor.connect()
    sensor.device_bias()
    sensor.read(0.5)  # the box handles frames in order: bias is seen by now
    assert fake.bias_requests == 1


def test_wrong_base_times_out(box):
    host_bus, _ = box
    with pytest.raises(FtTimeoutError, match="0x101"):
        NetFtCanSensor(host_bus, BASE + 1, connect_timeout_s=0.05).connect()
