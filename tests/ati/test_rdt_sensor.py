"""RdtSensor over loopback UDP: a scripted fake box (exact bytes) and the emulated box."""

import socket
import threading
import time

import numpy as np
import pytest

from drivers.ati import rdt_codec as c
from drivers.ati.errors import FtTimeoutError
from drivers.ati.rdt import RdtSensor
from sim.ft_transducer import MINI45_NOISE_STD, constant_wrench
from sim.rdt_server import EmulatedNetFtRdt

LOAD = np.array([5.0, -3.0, 25.0, 0.2, -0.1, 0.03])


def record(seq, counts=(1, 2, 3, 4, 5, 6), status=0):
    return c.encode_record(c.RdtRecord(seq, seq * 7, status, counts))


@pytest.fixture
def fake_box():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    yield sock
    sock.close()


def connect_to_fake(fake_box, **kwargs):
    sensor = RdtSensor("127.0.0.1", fake_box.getsockname()[1], counts_per_force=1000, counts_per_torque=10_000,
                       **kwargs)
    # the box answers the start request with one record, as a real box would
    def answer():
        request, address = fake_box.recvfrom(64)
        answer.request = request
        fake_box.sendto(record(1), address)

    thread = threading.Thread(target=answer)
    thread.start()
    sensor.connect()
    thread.join()
    sensor.collect()
    return sensor, answer.request


def test_start_request_bytes_and_scaling(fake_box):
    sensor, request = connect_to_fake(fake_box)
    assert request == bytes.fromhex("1234 0002 00000000")
    address = sensor._sock.getsockname()
    fake_box.sendto(record(2, counts=(1000, -2000, 500, 10_000, -5000, 1), status=0x80000000), address)
    sample = sensor.poll(1.0)
    np.testing.assert_array_equal(sample.wrench, [1.0, -2.0, 0.5, 1.0, -0.5, 0.0001])
    assert sample.status == 0x80000000 and sample.counter == 14
    sensor.device_bias()
    assert fake_box.recvfrom(64)[0] == bytes.fromhex("1234 0042 00000000")
    sensor.close()
    assert fake_box.recvfrom(64)[0] == bytes.fromhex("1234 0000 00000000")


def test_buffered_start_and_drain_keeps_the_newest(fake_box):
    sensor, request = connect_to_fake(fake_box, buffered=True)
    assert request == bytes.fromhex("1234 0003 00000000")
    address = sensor._sock.getsockname()
    for seq in range(2, 12, 2):  # five buffered datagrams of two records
        fake_box.sendto(record(seq) + record(seq + 1, counts=(seq, 0, 0, 0, 0, 0)), address)
    time.sleep(0.05)
    sample = sensor.collect()
    assert sample.raw[0] == 10 and sample.counter == 11 * 7
    assert sensor.stats.superseded == 9 and sensor.stats.gaps == 0
    assert sensor.collect() is None


def test_sequence_gaps_are_counted(fake_box):
    sensor, _ = connect_to_fake(fake_box)
    address = sensor._sock.getsockname()
    for seq in (2, 3, 7, 8):
        fake_box.sendto(record(seq), address)
    time.sleep(0.05)
    sensor.collect()
    assert sensor.stats.gaps == 3  # 4, 5, 6 missing


def test_malformed_datagrams_never_crash(fake_box):
    sensor, _ = connect_to_fake(fake_box)
    address = sensor._sock.getsockname()
    rng = np.random.default_rng(3)
    sent_bad = 0
    for _ in range(300):
        length = int(rng.integers(0, 120))
        if length % 36 == 0 and length:
            length += 1
        fake_box.sendto(bytes(rng.integers(0, 256, size=length, dtype=np.uint8)), address)
        sent_bad += 1
        if rng.random() < 0.2:
            sensor.collect()
    fake_box.sendto(record(2, counts=(3000, 0, 0, 0, 0, 0)), address)
    time.sleep(0.05)
    sample = sensor.collect()
    while sample is None or sensor.collect() is not None:
        sample = sample or sensor.poll(0.2)
    assert sample.wrench[0] == 3.0
    assert sensor.stats.malformed == sent_bad


def test_nothing_listening_is_a_timeout():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    free_port = probe.getsockname()[1]
    probe.close()
    with pytest.raises(FtTimeoutError, match="no RDT record"):
        RdtSensor("127.0.0.1", free_port, connect_timeout_s=0.1).connect()


@pytest.mark.parametrize("buffered", [False, True])
def test_emulated_box_streams_the_load(buffered):
    with EmulatedNetFtRdt(constant_wrench(LOAD), port=0, rate_hz=2000, records_per_datagram=5,
                          offset=np.zeros(6), drift_per_kelvin=np.zeros(6)) as box:
        with RdtSensor(port=box.port, buffered=buffered) as sensor:
            sensor.connect()
            readings = []
            deadline = time.monotonic() + 5.0  # 60 readings take 0.12 s; a loaded host may starve this loop
            while len(readings) < 60 and time.monotonic() < deadline:
                time.sleep(0.002)
                sample = sensor.collect()
                if sample is not None:
                    readings.append(sample.wrench)
            readings = np.array(readings)
            assert len(readings) > 50
            assert np.all(np.abs(readings.mean(axis=0) - LOAD) < 5 * MINI45_NOISE_STD / np.sqrt(len(readings)) + 1e-5)
            assert sensor.stats.gaps == 0 and sensor.stats.malformed == 0


def test_emulated_box_software_bias_zeroes_the_load():
    with EmulatedNetFtRdt(constant_wrench(LOAD), port=0, noise_std=np.zeros(6), drift_per_kelvin=np.zeros(6)) as box:
        with RdtSensor(port=box.port) as sensor:
            sensor.connect()
            sensor.device_bias()
            time.sleep(0.05)
            sensor.collect()
            assert np.all(np.abs(sensor.poll(0.5).wrench) < 1e-5)
