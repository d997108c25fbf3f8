"""FRI UDP socket conventions: kernel receive stamps and HOST:PORT arguments."""
import argparse
import socket
import sys
import time

import pytest

from drivers.fri.udp import STAMP_ANCILLARY_BYTES, enable_kernel_timestamps, kernel_stamp_s, parse_host_port


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_TIMESTAMPNS is Linux's")
def test_a_datagram_carries_the_kernels_arrival_stamp_on_the_wall_clock():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(2.0)
        assert enable_kernel_timestamps(rx)
        before = time.time()
        tx.sendto(b"x", rx.getsockname())
        _, ancdata, _, _ = rx.recvmsg(16, STAMP_ANCILLARY_BYTES)
        after = time.time()
        stamp = kernel_stamp_s(ancdata)
        assert stamp is not None and before - 1e-3 <= stamp <= after
    assert kernel_stamp_s([]) is None
    assert kernel_stamp_s([(socket.SOL_SOCKET, 1, b"\0" * 16)]) is None  # another kind of ancillary data


def test_host_port_arguments():
    assert parse_host_port("127.0.0.1:49938") == ("127.0.0.1", 49938)
    assert parse_host_port("::1:5") == ("::1", 5)  # the port after the last colon
    assert parse_host_port("localhost:0", allow_port_zero=True) == ("localhost", 0)
    for text, message in (("49938", "expected HOST:PORT"), (":1", "expected HOST:PORT"), ("h:x", "not a number"),
                          ("h:0", r"must be 1\.\.65535"), ("h:65536", r"must be 1\.\.65535")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse_host_port(text)
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be 0\.\.65535"):
        parse_host_port("h:-1", allow_port_zero=True)
