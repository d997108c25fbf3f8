"""NetCanOemSensor against the emulated board on an in-process virtual bus."""

import time

import can
import numpy as np
import pytest

from drivers.ati import netcanoem_codec as c
from drivers.ati.errors import FtConfigError, FtError, FtTimeoutError
from drivers.ati.mini45 import MINI45_SI_145_5_RANGE
from drivers.ati.netcanoem import NetCanOemSensor
from sim.ati_device import EmulatedNetCanOem
from sim.ft_transducer import MINI45_NOISE_STD

LOAD = np.array([12.0, -7.5, 40.0, 0.3, -0.25, 0.08])
OFFSET = np.array([2.4, -1.7, 5.2, 0.031, -0.022, 0.014])


def assert_close(actual, expected, tolerance):
    error = np.abs(np.asarray(actual) - np.asarray(expected))
    assert np.all(error <= tolerance), f"error {error} exceeds {tolerance}"


class MutableWrench:
    def __init__(self, value):
        self.value = np.asarray(value, dtype=float)

    def __call__(self):
        return self.value


@pytest.fixture
def rig(bus_pair):
    host_bus, device_bus = bus_pair
    source = MutableWrench(np.zeros(6))
    device = EmulatedNetCanOem(device_bus, source, offset=OFFSET, drift_per_kelvin=np.zeros(6), seed=3).start()
    sensor = NetCanOemSensor(host_bus)
    yield sensor, device, source
    device.stop()


def test_connect_reads_the_device_configuration(rig):
    sensor, device, _ = rig
    info = sensor.connect()
    assert info.serial == "FT24145" and info.firmware == "2.1.307"
    np.testing.assert_array_equal(info.calibration_matrix, device.calibration_matrix)
    assert (info.counts_per_force, info.counts_per_torque) == (1e6, 1e6)
    assert (info.force_unit, info.torque_unit) == ("N", "N·m")


def test_read_before_connect_is_a_clear_error(rig):
    sensor, _, _ = rig
    with pytest.raises(FtError, match="connect"):
        sensor.request()


def test_tare_then_load_reads_the_load_within_noise(rig):
    sensor, _, source = rig
    sensor.connect()
    untared = np.mean([sensor.read().wrench for _ in range(50)], axis=0)
    assert_close(untared, OFFSET, 4 * MINI45_NOISE_STD / np.sqrt(50) + 0.01)
    removed = sensor.tare(200)
    assert_close(removed, OFFSET, 4 * MINI45_NOISE_STD / np.sqrt(200) + 0.01)
    source.value = LOAD
    readings = np.array([sensor.read().wrench for _ in range(100)])
    assert_close(readings.mean(axis=0), LOAD, 5 * MINI45_NOISE_STD / np.sqrt(100) + 0.01)
    assert np.all(np.abs(readings - LOAD) < 6 * MINI45_NOISE_STD + 0.01)


def test_poll_pair_never_blocks_and_returns_the_reply_once(rig):
    sensor, _, _ = rig
    sensor.connect()
    t0 = time.perf_counter()
    assert sensor.collect() is None
    assert time.perf_counter() - t0 < 0.005
    sensor.request()
    deadline = time.monotonic() + 1.0
    sample = None
    while sample is None and time.monotonic() < deadline:
        time.sleep(0.0002)  # lets the in-process board thread take the GIL
        sample = sensor.collect()
    assert sample is not None and sample.latency_s > 0 and sample.counter == 1
    assert sensor.collect() is None
    assert sensor.stats.requests == 1 and sensor.stats.samples == 1 and sensor.stats.lost == 0


def test_status_faults_reach_the_sample(rig):
    sensor, device, _ = rig
    sensor.connect()
    device.faults = int(c.NetCanOemStatus.EEPROM_FAILURE | c.NetCanOemStatus.WATCHDOG_RESET)
    sample = sensor.read()
    assert sample.status == 0x8081
    assert c.status_errors(sample.status) == ["EEPROM_FAILURE", "ANY_ERROR"]
    assert c.status_warnings(sample.status) == ["WATCHDOG_RESET"]


def test_saturation_is_flagged_on_the_host(bus_pair):
    host_bus, device_bus = bus_pair
    source = MutableWrench(np.zeros(6))
    device = EmulatedNetCanOem(device_bus, source, offset=np.zeros(6), drift_per_kelvin=np.zeros(6)).start()
    try:
        sensor = NetCanOemSensor(host_bus, rated_range=MINI45_SI_145_5_RANGE)
        sensor.connect()
        assert not sensor.read().saturated
        source.value = np.array([0, 0, 400.0, 0, 0, 0])  # beyond 290 N: gauges clip
        assert sensor.read().saturated
        source.value = np.array([150.0, 0, 0, 0, 0, 0])  # beyond 145 N, gauges not yet clipped
        sample = sensor.read()
        assert np.abs(sample.raw).max() < 32000 and sample.saturated
        no_range = NetCanOemSensor(host_bus)  # gauge check only
        no_range.connect()
        assert not no_range.read().saturated
    finally:
        device.stop()


def test_device_in_imperial_units_is_converted_to_newtons(bus_pair):
    host_bus, device_bus = bus_pair
    device = EmulatedNetCanOem(device_bus, MutableWrench(LOAD), force_unit_code=1, torque_unit_code=1,
                               noise_std=np.zeros(6), offset=np.zeros(6), drift_per_kelvin=np.zeros(6)).start()
    try:
        sensor = NetCanOemSensor(host_bus)
        info = sensor.connect()
        assert (info.force_unit, info.torque_unit) == ("lbf", "lbf·in")
        assert_close(sensor.read().wrench, LOAD, np.array([0.03, 0.03, 0.03, 1e-3, 1e-3, 1e-3]))
    finally:
        device.stop()


def test_active_calibration_is_selected_at_connect(bus_pair):
    host_bus, device_bus = bus_pair
    device = EmulatedNetCanOem(device_bus, MutableWrench(np.zeros(6))).start()
    try:
        sensor = NetCanOemSensor(host_bus, active_calibration=2)
        assert sensor.connect().active_calibration == 2
        assert device.active_calibration == 2
        assert "BAD_ACTIVE_CALIBRATION" in c.status_errors(sensor.read().status)
    finally:
        device.stop()


def test_nothing_answers_is_a_timeout(bus_pair):
    host_bus, _ = bus_pair
    sensor = NetCanOemSensor(host_bus, base_id=0x21, connect_timeout_s=0.05)
    with pytest.raises(FtTimeoutError, match="base id 0x21"):
        sensor.connect()


def test_bad_base_id_is_a_config_error(bus_pair):
    with pytest.raises(FtConfigError):
        NetCanOemSensor(bus_pair[0], base_id=0x80)


def gauge_reply(gauges, status=0, base=0x20):
    first, second = c.encode_gauges(status, gauges)
    return [can.Message(arbitration_id=base << 4, data=first, is_extended_id=False),
            can.Message(arbitration_id=(base << 4) | 1, data=second, is_extended_id=False)]


def connected_sensor_without_device(host_bus, device_bus, **kwargs):
    """Connect against a board thread, then stop it: the test plays the board."""
    device = EmulatedNetCanOem(device_bus, MutableWrench(np.zeros(6))).start()
    sensor = NetCanOemSensor(host_bus, **kwargs)
    sensor.connect()
    device.stop()
    return sensor


def test_lost_and_late_replies_are_counted(bus_pair):
    host_bus, device_bus = bus_pair
    sensor = connected_sensor_without_device(host_bus, device_bus, reply_timeout_s=0.02)
    sensor.request()
    sensor.request()
    for msg in gauge_reply([1, 2, 3, 4, 5, 6]) + gauge_reply([7, 8, 9, 10, 11, 12]):
        device_bus.send(msg)
    sample = sensor.poll(0.5)
    while sensor.stats.samples < 2:
        sensor.poll(0.1)
    assert sensor.stats.late == 1  # the first reply came after the second request
    sensor.request()
    time.sleep(0.05)
    assert sensor.collect() is None
    assert sensor.stats.lost == 1
    device_bus.send(gauge_reply([1, 1, 1, 1, 1, 1])[0])
    device_bus.send(gauge_reply([1, 1, 1, 1, 1, 1])[1])
    assert sensor.poll(0.5) is not None
    assert sensor.stats.unsolicited == 1
    assert sample is not None


def test_interleaved_gauge_order_is_restored(bus_pair):
    host_bus, device_bus = bus_pair
    sensor = connected_sensor_without_device(host_bus, device_bus)
    sensor.request()
    for msg in gauge_reply([10, -20, 30, -40, 50, -60], status=0x0800):
        device_bus.send(msg)
    sample = sensor.poll(0.5)
    np.testing.assert_array_equal(sample.raw, [10, -20, 30, -40, 50, -60])
    assert sample.status == 0x0800


def test_fuzzed_frame_stream_never_crashes_the_driver(bus_pair):
    host_bus, device_bus = bus_pair
    sensor = connected_sensor_without_device(host_bus, device_bus)
    rng = np.random.default_rng(11)
    for _ in range(3000):
        roll = rng.random()
        can_id = int(rng.choice([0x200, 0x201, 0x202, 0x20F])) if roll < 0.6 else int(rng.integers(0, 0x800))
        extended = rng.random() < 0.1
        data = bytes(rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8))
        device_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=extended,
                                    is_remote_frame=bool(rng.random() < 0.02) and not data))
        if rng.random() < 0.3:
            sensor.collect()
    while sensor.collect() is not None:
        pass
    stats = sensor.stats
    assert stats.malformed > 0 and stats.foreign > 0 and stats.incomplete > 0
    # still in step afterwards: a clean reply is decoded exactly
    sensor.request()
    for msg in gauge_reply([1, 2, 3, 4, 5, 6]):
        device_bus.send(msg)
    sample = sensor.poll(0.5)
    np.testing.assert_array_equal(sample.raw, [1, 2, 3, 4, 5, 6])


def test_wait_stamps_the_reply_without_taking_it(rig):
    sensor, _, _ = rig
    sensor.connect()
    assert sensor.wait(0.01) is False
    sensor.request()
    assert sensor.wait(1.0) is True
    stamped = time.monotonic()
    sample = sensor.collect()
    assert sample is not None and sample.t_host_s <= stamped
    assert sensor.collect() is None
