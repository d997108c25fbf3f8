"""The improvement session every browser of the panel follows.

The robot runs one session at a time: the controlling browser starts or
resumes it, runs its strokes and enters the chips weights; every other
browser (a watcher) sees the same session, its progress, the running stroke
and the chip dialog, read-only. Listeners are called with what changed:
"session" (another session is in use), "stroke" (a stroke started, moved on
or ended), "weights" (an entry was saved, corrected or undone), "request"
(a stroke waits for its chips weight).
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Callable

log = logging.getLogger(__name__)


@dataclass
class StrokeRun:
    """The stroke running now: its number (1-based), when it started, how long it should take (s)."""

    number: int
    started_s: float
    expected_s: float
    fraction: float = 0.0
    message: str = ""


class SessionHub:
    def __init__(self):
        self.session = None  # the PanelSession in use (appliance.improvement / ui.improve_protocol)
        self.stroke: StrokeRun | None = None
        self._listeners: dict[int, Callable[[str], None]] = {}
        self._lock = threading.Lock()

    def listen(self, client_id: int, listener: Callable[[str], None]) -> None:
        with self._lock:
            self._listeners[client_id] = listener

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._listeners.pop(client_id, None)

    def use(self, session) -> None:
        self.session = session
        self.stroke = None
        self.notify("session")

    def notify(self, what: str, skip: int | None = None) -> None:
        with self._lock:
            listeners = [(cid, fn) for cid, fn in self._listeners.items() if cid != skip]
        for client_id, listener in listeners:
            try:
                listener(what)
            except Exception:  # noqa: BLE001 - one browser's failure must not keep the others stale
                log.exception("improve view of client %s failed to update", client_id)
