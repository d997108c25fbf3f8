"""The socketcand server: exact protocol bytes, python-can's client, bridging, garbage."""

import re
import socket
import time

import can
import numpy as np
import pytest

from drivers.ati.netcanoem import NetCanOemSensor
from sim.ati_device import EmulatedNetCanOem
from sim.ft_transducer import constant_wrench
from sim.socketcand_server import SocketcandServer, SocketcandServerError, encode_frame, parse_send

FRAME = re.compile(rb"< frame ([0-9A-F]+) (\d+)\.(\d{6}) ([0-9A-F]*) >")


def recv_exactly_text(sock, expected, timeout=2.0):
    sock.settimeout(timeout)
    data = b""
    while len(data) < len(expected):
        data += sock.recv(len(expected) - len(data))
    assert data == expected


def recv_frames(sock, count, timeout=2.0):
    sock.settimeout(timeout)
    data = b""
    while data.count(b">") < count:
        data += sock.recv(4096)
    return FRAME.findall(data)


def raw_client(server):
    sock = socket.create_connection((server.host, server.port))
    recv_exactly_text(sock, b"< hi >")
    sock.sendall(b"< open can0 >")
    recv_exactly_text(sock, b"< ok >")
    sock.sendall(b"< rawmode >")
    recv_exactly_text(sock, b"< ok >")
    return sock


@pytest.fixture
def device_server():
    device = EmulatedNetCanOem(None, constant_wrench(np.zeros(6)))
    with SocketcandServer(device.handle) as server:
        yield device, server


def test_frame_and_send_text_formats():
    msg = can.Message(arbitration_id=0x205, data=b"FT24145\x00", is_extended_id=False)
    assert encode_frame(msg, now_s=12.5) == b"< frame 205 12.500000 4654323431343500 >"
    ext = can.Message(arbitration_id=0x1ABCDE, data=b"", is_extended_id=True)
    assert encode_frame(ext, now_s=1.000001) == b"< frame 001ABCDE 1.000001  >"
    sent = parse_send(b"send 20D 1 21".split())
    assert (sent.arbitration_id, bytes(sent.data), sent.is_extended_id) == (0x20D, b"\x21", False)
    assert parse_send(b"send 00000123 2 a b".split()).is_extended_id
    assert parse_send(b"send 205 2 1".split()) is None  # length mismatch
    assert parse_send(b"send zz 0".split()) is None


def test_raw_protocol_dialogue(device_server):
    _, server = device_server
    with raw_client(server) as sock:
        sock.sendall(b"< send 205 0  >")  # what python-can sends for an empty frame
        ((can_id, secs, _, data),) = recv_frames(sock, 1)
        assert (can_id, data) == (b"205", b"4654323431343500")
        assert abs(int(secs) - time.time()) < 5
        sock.sendall(b"< send 200 0  >")
        frames = recv_frames(sock, 2)
        assert [(f[0], len(f[3])) for f in frames] == [(b"200", 16), (b"201", 12)]


def test_wrong_channel_is_refused(device_server):
    _, server = device_server
    with socket.create_connection((server.host, server.port)) as sock:
        recv_exactly_text(sock, b"< hi >")
        sock.sendall(b"< open vcan9 >")
        sock.settimeout(2)
        assert sock.recv(100).startswith(b"< error")


def test_garbage_from_a_client_never_stops_the_server(device_server):
    _, server = device_server
    rng = np.random.default_rng(5)
    with raw_client(server) as sock:
        for _ in range(300):
            sock.sendall(bytes(rng.integers(32, 127, size=int(rng.integers(1, 40)), dtype=np.uint8)))
        sock.sendall(b"< send ZZZ 0 > < send 205 9 1 2 3 4 5 6 7 8 9 > < send > <>")
        sock.sendall(b" >>>" + b"<" + b"x" * 5000)  # an endless line is dropped
        sock.sendall(b"> < send 20F 0  >")
        ((can_id, _, _, data),) = [f for f in recv_frames(sock, 1, timeout=3) if f[0] == b"20F"][:1]
        assert data == b"02010133"
    assert server.stats.malformed > 5


def test_python_can_client_reaches_the_device(device_server):
    _, server = device_server
    bus = can.Bus(interface="socketcand", host=server.host, port=server.port, channel="can0", tcp_tune=True)
    with NetCanOemSensor(bus) as sensor:
        assert sensor.connect().serial == "FT24145"
        assert sensor.read(0.5).status == 0


def test_frames_of_one_client_reach_the_others(device_server):
    _, server = device_server
    with raw_client(server) as a, raw_client(server) as b:
        a.sendall(b"< send 123 2 a bc >")
        ((can_id, _, _, data),) = recv_frames(b, 1)
        assert (can_id, data) == (b"123", b"0ABC")


def test_bridge_to_a_python_can_bus(bus_pair):
    server_bus, device_bus = bus_pair
    load = np.array([3.0, -4.0, 25.0, 0.1, -0.2, 0.05])  # N, N m
    device = EmulatedNetCanOem(device_bus, constant_wrench(load), noise_std=np.zeros(6), offset=np.zeros(6),
                               drift_per_kelvin=np.zeros(6)).start()
    try:
        with SocketcandServer(bus=server_bus) as server:
            bus = can.Bus(interface="socketcand", host=server.host, port=server.port, channel="can0")
            with NetCanOemSensor(bus) as sensor:
                assert sensor.connect().firmware == "2.1.307"
                sample = sensor.read(0.5)  # raises FtTimeoutError when nothing comes back
                assert sample.status == 0 and not sample.saturated
                # the gauge counts are integers: a few mN of quantisation through the calibration matrix
                error = np.abs(sample.wrench - load)
                assert np.all(error < [0.02, 0.02, 0.02, 1e-3, 1e-3, 1e-3]), error
    finally:
        device.stop()


def test_only_loopback_hosts():
    with pytest.raises(SocketcandServerError, match="loopback"):
        SocketcandServer(lambda m: [], host="0.0.0.0")
