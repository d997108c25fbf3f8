"""The control channel's ordering after an FRI answer (sim/control.py, after_seq), over real
loopback sockets: a request naming a measurement waits for its answer, and only its own
client's later requests wait behind it."""
import json
import socket

import pytest

from drivers.fri.codec import seq_reached
from sim.control import ControlServer


def _client():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    return sock


def _send(sock, server, **request):
    sock.sendto(json.dumps(request).encode(), server.address)


def _replies(sock):
    out = []
    while True:
        try:
            out.append(json.loads(sock.recv(65535)))
        except socket.timeout:
            return out


@pytest.fixture
def server():
    s = ControlServer(0)
    yield s
    s.close()


def _poll(server, handler, ready, tries=20):
    """Poll until the datagrams sent have arrived (loopback delivers at once, but not synchronously)."""
    served = 0
    for _ in range(tries):
        served += server.poll(handler, ready)
    return served


def test_a_request_waits_for_its_answer_and_its_clients_later_requests_wait_behind_it(server):
    a, b = _client(), _client()
    seen = []

    def handler(request):
        seen.append((request["id"], sorted(request)))
        return request["id"]

    answered = {"newest": 3}
    ready = lambda seq: seq_reached(answered["newest"], seq)  # noqa: E731
    try:
        _send(a, server, id=1, op="truth", after_seq=5)  # its answer (measurement 5) has not come
        _send(a, server, id=2, op="truth")  # untagged, but after a held request of the same client
        _send(b, server, id=7, op="truth", after_seq=2)  # another client, already answered
        _poll(server, handler, ready)
        assert [r["result"] for r in _replies(b)] == [7] and _replies(a) == []
        assert server.held_requests == 1
        _send(a, server, id=1, op="truth", after_seq=5)  # the client's retry: not served twice
        _poll(server, handler, ready)
        answered["newest"] = 5
        _poll(server, handler, ready)
        assert [r["result"] for r in _replies(a)] == [1, 2]
        assert [i for i, _ in seen] == [7, 1, 2]
        assert all("after_seq" not in keys for _, keys in seen)  # the handler never sees the tag
        assert server.repeated_requests == 1
    finally:
        a.close()
        b.close()


def test_a_bad_after_seq_is_refused_not_held(server):
    a = _client()
    try:
        for bad in (-1, 70000, "5", True):
            _send(a, server, id=1 + [-1, 70000, "5", True].index(bad), op="truth", after_seq=bad)
        _poll(server, lambda request: None, lambda seq: False)
        replies = _replies(a)
        assert len(replies) == 4 and not any(r["ok"] for r in replies)
        assert all("after_seq must be an integer" in r["error"] for r in replies)
    finally:
        a.close()


def test_without_ready_every_request_is_served_at_once(server):
    a = _client()
    try:
        _send(a, server, id=1, op="truth", after_seq=9)
        _poll(server, lambda request: "ok", None)
        assert [r["result"] for r in _replies(a)] == ["ok"]
    finally:
        a.close()


@pytest.mark.parametrize("newest, seq, reached", [
    (5, 5, True), (6, 5, True), (4, 5, False), (2, 65534, True), (65534, 2, False), (0, 65535, True),
    (32767, 0, True), (32768, 0, False),
])
def test_seq_reached_across_the_u16_wrap(newest, seq, reached):
    assert seq_reached(newest, seq) is reached
