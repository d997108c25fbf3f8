"""The one controller the link talks to.

INVARIANT (one controller): the link acts on and answers datagrams from one
address only. With a configured KRC (``krc_host``, and ``krc_port`` if the
lab fixes it) only that host (and port) can become the controller; without
one, the first sender of a plausible measurement does. Either way the
controller's address is locked at its first plausible measurement, for the
life of the link. Everything from anyone else is dropped before it is
looked at, counted by sender (LinkStats.count_foreign) and never answered.
"""
from __future__ import annotations

import socket


class PeerConfigError(ValueError):
    """The configured KRC address cannot be used."""


def resolve_host(host: str) -> str:
    """The IPv4 address of ``host`` ('' stays '': no KRC configured)."""
    if not host:
        return ""
    try:
        return socket.gethostbyname(host)
    except OSError as exc:
        raise PeerConfigError(f"cannot resolve the KRC host {host!r}: {exc}") from None


class PeerLock:
    def __init__(self, krc_host: str = "", krc_port: int = 0):
        """``krc_host``: an IPv4 address ('' = any host); ``krc_port``: 0 = any port."""
        if not 0 <= krc_port <= 65535:
            raise PeerConfigError(f"krc_port must be 0..65535, got {krc_port}")
        self.krc_host = krc_host
        self.krc_port = krc_port
        self.locked: tuple[str, int] | None = None

    def admits(self, addr: tuple[str, int]) -> bool:
        """True when ``addr`` is the controller, or may still become it."""
        locked = self.locked
        if locked is not None:
            return addr == locked
        if self.krc_host and addr[0] != self.krc_host:
            return False
        return not self.krc_port or addr[1] == self.krc_port

    def lock(self, addr: tuple[str, int]) -> None:
        """``addr`` sent the first plausible measurement: it is the controller from now on."""
        if self.locked is None:
            self.locked = (addr[0], addr[1])
