"""One controlling client at a time; everyone else watches read-only.

A client takes control when nobody holds it and gives it back with release.
A watcher may ask the controlling client for control (``request``); the
controlling client grants it (``grant``, control passes over) or refuses.
When the controlling client disconnects while the robot moves (execute or
teach mode, or a motion the panel started is still running), the robot is
put into hold through the appliance API.
"""
from __future__ import annotations

import threading
from typing import Callable

from appliance.errors import UserError

MOVING_MODES = ("execute", "teach")


class ControlArbiter:
    """Who controls the robot from the panel, by Viser client id."""

    def __init__(self, api, motion_running: Callable[[], bool] = lambda: False):
        self._api = api
        self._motion_running = motion_running
        self._lock = threading.Lock()
        self._owner: int | None = None
        self._listeners: list[Callable[[int | None], None]] = []
        self._requests: list[int] = []  # watchers waiting for control, oldest first
        self.request_listeners: list[Callable[[int, int], None]] = []  # (owner, requester)

    @property
    def owner(self) -> int | None:
        return self._owner

    def on_change(self, listener: Callable[[int | None], None]) -> None:
        """Call ``listener(owner_id_or_None)`` after every change of owner."""
        self._listeners.append(listener)

    def is_controller(self, client_id: int) -> bool:
        return self._owner == client_id

    def require(self, client_id: int) -> None:
        """Raise UserError unless ``client_id`` controls the robot."""
        if self._owner != client_id:
            raise UserError("this browser does not have control: press 'Take control' first")

    def take(self, client_id: int) -> None:
        with self._lock:
            if self._owner not in (None, client_id):
                raise UserError(f"another browser (client {self._owner}) has control; it must release it first")
            self._owner = client_id
        self._notify()

    def release(self, client_id: int) -> None:
        with self._lock:
            if self._owner != client_id:
                return
            self._owner = None
        self._notify()

    @property
    def requests(self) -> list[int]:
        return list(self._requests)

    def request(self, client_id: int) -> bool:
        """``client_id`` asks for control: taken at once when nobody has it (True), else the
        controlling client is asked (False)."""
        with self._lock:
            owner = self._owner
            if owner is None:
                self._owner = client_id
            elif owner == client_id:
                return True
            elif client_id not in self._requests:
                self._requests.append(client_id)
        if owner is None:
            self._notify()
            return True
        for listener in list(self.request_listeners):
            listener(owner, client_id)
        return False

    def grant(self, owner_id: int, requester_id: int) -> None:
        """The controlling client hands control to a watcher that asked for it."""
        with self._lock:
            if self._owner != owner_id:
                raise UserError("this browser does not have control any more: nothing to grant")
            if requester_id not in self._requests:
                raise UserError(f"browser {requester_id} no longer asks for control")
            self._requests.remove(requester_id)
            self._owner = requester_id
        self._notify()

    def refuse(self, owner_id: int, requester_id: int) -> None:
        with self._lock:
            if self._owner == owner_id and requester_id in self._requests:
                self._requests.remove(requester_id)
        self._notify()

    def client_left(self, client_id: int) -> bool:
        """Forget a disconnected client; returns True when the robot was put into hold."""
        with self._lock:
            if client_id in self._requests:
                self._requests.remove(client_id)
            if self._owner != client_id:
                return False
            self._owner = None
        held = False
        try:
            moving = self._api.link_status().mode in MOVING_MODES or self._motion_running()
            if moving:
                self._api.set_mode("hold", who=f"the panel (browser {client_id} left during a motion)")
                held = True
        finally:
            self._notify()
        return held

    def _notify(self) -> None:
        owner = self._owner
        for listener in list(self._listeners):
            listener(owner)
