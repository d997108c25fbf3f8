"""The session store's errors: what a caller can catch, and the two a user is told."""
from __future__ import annotations

from appliance.errors import UserError


class StoreError(RuntimeError):
    """A store operation that cannot be done (unknown id, bad value, newer schema)."""


class StoreDamagedError(StoreError, UserError):
    """The database file is damaged; the message says how to restore it."""


class StoreUnavailableError(StoreError, UserError):
    """The database file cannot be opened now (locked, no permission)."""
