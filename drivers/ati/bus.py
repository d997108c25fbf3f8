"""Opening a python-can bus for the F/T sensor, with clear errors.

socketcand: the server is probed first (TCP connect and its `< hi >`
greeting, with a timeout), because python-can's client retries a refused
connection for 10 s and blocks forever on a silent server. The interface
``udp_multicast`` is refused: it sends off this machine. Beacon discovery is
never used: host and port are always explicit.
"""

from __future__ import annotations

import logging
import socket

import can

from drivers.ati.errors import FtConfigError, FtLinkError, FtTimeoutError

SOCKETCAND_DEFAULT_PORT = 29536
REFUSED_INTERFACES = frozenset({"udp_multicast"})


def probe_socketcand(host: str, port: int, timeout_s: float = 1.0) -> None:
    """Raise FtTimeoutError unless a socketcand server greets at host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            greeting = sock.recv(64)
    except socket.timeout:
        raise FtTimeoutError(f"socketcand server at {host}:{port} did not greet within {timeout_s} s") from None
    except OSError as exc:
        raise FtTimeoutError(f"no socketcand server at {host}:{port}: {exc.strerror or exc}") from None
    if greeting != b"< hi >":
        raise FtLinkError(f"{host}:{port} is not a socketcand server (greeted {greeting[:32]!r})")


def open_can_bus(
    interface: str,
    channel: str,
    *,
    host: str = "127.0.0.1",
    port: int = SOCKETCAND_DEFAULT_PORT,
    bitrate: int | None = None,
    probe_timeout_s: float = 1.0,
) -> can.BusABC:
    """A python-can bus for `interface` (socketcand, socketcan, pcan, kvaser, virtual...).

    bitrate: bits/s for adapters that take one (1 Mbit/s is needed for 1 kHz
    polling of a NETCANOEM board); ignored by socketcand and virtual.
    """
    if interface in REFUSED_INTERFACES:
        raise FtConfigError(f"interface {interface!r} is not allowed: it sends to a multicast group off this machine")
    kwargs: dict = {}
    if interface == "socketcand":
        probe_socketcand(host, port, probe_timeout_s)
        # python-can's client logs a WARNING each time a TCP read ends inside a
        # frame (normal on a stream); in a 1 kHz loop that is console I/O per cycle.
        logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
        kwargs.update(host=host, port=port, tcp_tune=True)
    elif bitrate is not None and interface != "virtual":
        kwargs["bitrate"] = bitrate
    if interface not in can.interfaces.VALID_INTERFACES:  # a typo is the user's, not the link's
        raise FtConfigError(f"unknown CAN interface {interface!r}; python-can offers "
                            f"{', '.join(sorted(set(can.interfaces.VALID_INTERFACES) - set(REFUSED_INTERFACES)))}")
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError, TypeError) as exc:
        raise FtLinkError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from exc
