"""The panel's access gate: a token, because Viser has no authentication.

The token is generated on first start (``secrets``), stored in
``<data_dir>/panel_token`` readable by the owner only (0600), and printed once,
when it is created. It is required whenever the panel listens off loopback,
and on loopback too when the ``require_token`` setting says so. A client that
has not presented it sees a login form only.
"""
from __future__ import annotations

import hmac
import ipaddress
import os
import secrets
from pathlib import Path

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
