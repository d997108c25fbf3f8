"""The panel's access gates: the websocket's Origin, and a token (Viser has
no authentication).

Origin: a web page open in the operator's browser could otherwise open a
websocket to the panel (browsers do not apply the same-origin policy to
websockets; they only send the page's Origin). ``guard_websocket_origin``
closes every websocket whose Origin is not the panel's own (policy
violation, 1008) before Viser sends it a single message.

The token is generated on first start (``secrets``), stored in
``<data_dir>/panel_token`` readable by the owner only (0600), and printed once,
when it is created. It is required whenever the panel listens off loopback,
and on loopback too when the ``require_token`` setting says so. A client that
has not presented it sees a login form only.
"""
from __future__ import annotations

import asyncio
import hmac
import ipaddress
import os
import secrets
import socket
from pathlib import Path
from urllib.parse import urlsplit

from appliance.errors import UserError

TOKEN_FILE = "panel_token"


class AccessError(UserError):
    """The token file cannot be created or read safely."""


def is_loopback(host: str) -> bool:
    """True when ``host`` is a loopback address or 'localhost' (an empty host means every interface)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def token_required(host: str, require_on_loopback: bool) -> bool:
    """A token is always required off loopback; on loopback only when configured."""
    return require_on_loopback or not is_loopback(host)


def load_or_create_token(data_dir: str | os.PathLike) -> tuple[str, bool]:
    """The stored token and whether it was created now (then the caller prints it, once)."""
    path = Path(data_dir) / TOKEN_FILE
    try:
        token = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        token = ""
    except OSError as exc:
        raise AccessError(f"cannot read the panel token {path}: {exc.strerror}") from None
    if token:
        if path.stat().st_mode & 0o077:
            raise AccessError(f"panel token {path} is readable by others: chmod 600 it or delete it")
        return token, False
    token = secrets.token_urlsafe(24)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(token + "\n")
        os.chmod(path, 0o600)  # O_CREAT's mode is masked by umask; an existing file keeps its own
    except OSError as exc:
        raise AccessError(f"cannot write the panel token {path}: {exc.strerror}") from None
    return token, True


class TokenGate:
    """Decides whether a client may see the controls."""

    def __init__(self, token: str | None):
        self._token = token

    @property
    def required(self) -> bool:
        return self._token is not None

    def admits(self, presented: str) -> bool:
        """True when no token is required, or ``presented`` equals it (constant-time)."""
        if self._token is None:
            return True
        return hmac.compare_digest(presented.strip().encode(), self._token.encode())


_LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
_WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})
POLICY_VIOLATION = 1008  # websocket close code


def _is_ip_literal(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False


def panel_host_names(panel_host: str) -> frozenset[str]:
    """The host names a browser may use for a panel bound to ``panel_host``."""
    names = {panel_host.lower()} - _WILDCARD_HOSTS
    if panel_host in _WILDCARD_HOSTS or is_loopback(panel_host):
        names |= _LOOPBACK_NAMES
    if panel_host in _WILDCARD_HOSTS:
        names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
    return frozenset(names)


def origin_allowed(origin: str | None, panel_host: str, panel_port: int, host_header: str | None = None) -> bool:
    """Whether a websocket with this Origin header may talk to the panel.

    No Origin: not a browser (a local program can reach the robot anyway).
    Otherwise the Origin must be http(s) on the panel's port, with one of the
    panel's host names; on a wildcard bind also the IP address the browser
    used (the Host header), never a DNS name it sent (a rebinding page).
    """
    if origin is None:
        return True
    try:
        parts = urlsplit(origin)
        port = parts.port
    except ValueError:
        return False
    host = (parts.hostname or "").lower()
    if parts.scheme not in ("http", "https") or not host:
        return False
    if (port or (443 if parts.scheme == "https" else 80)) != panel_port:
        return False
    if host in panel_host_names(panel_host):
        return True
    if panel_host in _WILDCARD_HOSTS and host_header and _is_ip_literal(host):
        try:
            return (urlsplit(f"//{host_header}").hostname or "").lower() == host
        except ValueError:
            return False
    return False


def guard_websocket_origin(server, panel_host: str) -> None:
    """Refuse websockets of ``server`` (a started viser.ViserServer) from
    another Origin: closed with 1008 before the first message.

    Viser has no public hook before its first message; its websocket
    server's connect callbacks are awaited on the event loop before the
    message producers start, so the check hooks in there.
    """
    ws = server._websock_server

    def refused(connection) -> bool:
        headers = connection.request.headers
        return not origin_allowed(headers.get("Origin"), panel_host, server.get_port(), headers.get("Host"))

    async def check(conn) -> None:
        connection = ws._live_connections.get(conn.client_id)
        if connection is not None and refused(connection):
            await connection.close(POLICY_VIOLATION, "origin not allowed")

    ws.on_client_connect(check)

    async def close_early_ones() -> None:  # connected before the hook was in place
        for connection in tuple(ws._live_connections.values()):
            if refused(connection):
                await connection.close(POLICY_VIOLATION, "origin not allowed")

    loop = ws._background_event_loop
    if loop is not None:
        asyncio.run_coroutine_threadsafe(close_early_ones(), loop).result(timeout=5.0)
