"""The FRI UDP sockets' conventions, shared by the link and the emulated KRC.

- Kernel receive stamps (Linux SO_TIMESTAMPNS = SCM_TIMESTAMPNS, 35): the kernel stamps
  each datagram's arrival on the wall clock, so a latency or a grading counts the time
  a datagram waited for the process to wake up. Python's socket module does not always
  name the option.
- ``HOST:PORT`` on a command line.
"""
from __future__ import annotations

import argparse
import socket
import struct
import sys

#: The option, where the platform has it (None elsewhere).
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux") else None)
_TIMESPEC = struct.Struct("@qq")  # struct timespec: tv_sec, tv_nsec
#: The ancillary buffer size recvmsg needs for one stamp.
STAMP_ANCILLARY_BYTES = socket.CMSG_SPACE(_TIMESPEC.size)


def enable_kernel_timestamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp every datagram ``sock`` receives; True when it will."""
    if SO_TIMESTAMPNS is None:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def kernel_stamp_s(ancdata) -> float | None:
    """The kernel's arrival stamp (wall-clock seconds) in recvmsg's ancillary data, or None."""
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(data)
            return sec + nsec * 1e-9
    return None


def parse_host_port(text: str, *, allow_port_zero: bool = False) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port), with argparse-friendly errors. Port 0 (any free port) only
    where ``allow_port_zero`` (an address to bind, not one to send to)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        value = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port in {text!r} is not a number") from None
    lowest = 0 if allow_port_zero else 1
    if not lowest <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port in {text!r} must be {lowest}..65535")
    return host, value


def parse_bind_address(text: str) -> tuple[str, int]:
    """'HOST:PORT' to bind, port 0 allowed (argparse type)."""
    return parse_host_port(text, allow_port_zero=True)
