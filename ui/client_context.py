"""What every tab of one browser client shares: the API, control ownership,
error reporting and the motion-confirmation modal."""
from __future__ import annotations

import contextlib
import logging
import threading
from typing import Callable

import viser

from appliance.api import MotionPreview
from appliance.errors import UserError
from ui.control import ControlArbiter
from ui.preview import preview_markdown

log = logging.getLogger(__name__)


class MotionTracker:
    """Counts motions the panel started that are still running (any client)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._running = 0

    @property
    def running(self) -> bool:
        return self._running > 0

    @contextlib.contextmanager
    def motion(self):
        with self._lock:
            self._running += 1
        try:
            yield
        finally:
            with self._lock:
                self._running -= 1


class ClientContext:
    """One admitted browser client and the panel-wide objects it uses."""

    def __init__(self, client: viser.ClientHandle, api, arbiter: ControlArbiter, motions: MotionTracker, data_dir):
        self.client = client
        self.api = api
        self.arbiter = arbiter
        self.motions = motions
        self.data_dir = data_dir
        self._controlled: list = []
        self.after_action: Callable[[], None] = lambda: None
        self.episode_listeners: list[Callable[[], None]] = []  # called when the episode list changed

    @property
    def client_id(self) -> int:
        return self.client.client_id

    @property
    def has_control(self) -> bool:
        return self.arbiter.is_controller(self.client_id)

    def notify_error(self, title: str, exc: Exception) -> None:
        self.client.add_notification(title, str(exc), color="red", auto_close_seconds=8.0)

    def guard(self, fn: Callable[[], None], title: str = "Refused") -> Callable[[object], None]:
        """A GUI callback that runs ``fn()`` and shows a refusal instead of raising."""

        def callback(_event=None) -> None:
            try:
                fn()
            except UserError as exc:
                self.notify_error(title, exc)
            except Exception as exc:  # noqa: BLE001 - an unexpected failure must reach the operator, not vanish in a pool
                log.exception("panel action failed")
                self.notify_error("Internal error", exc)
            finally:
                self.after_action()

        return callback

    def controlled(self, fn: Callable[[], None], title: str = "Refused") -> Callable[[object], None]:
        """Like ``guard``, but only for the client that has control."""

        def checked() -> None:
            self.arbiter.require(self.client_id)
            fn()

        return self.guard(checked, title)

    def needs_control(self, handle):
        """Register a GUI handle that is enabled only while this client has control."""
        self._controlled.append(handle)
        handle.disabled = not self.has_control
        return handle

    def control_changed(self) -> None:
        disabled = not self.has_control
        for handle in self._controlled:
            handle.disabled = disabled

    def confirm_motion(self, title: str, preview: Callable[[], MotionPreview], action: Callable[[], None]) -> Callable[[object], None]:
        """A callback that shows ``preview()`` in a modal and runs ``action()`` on Confirm."""

        def ask() -> None:
            self.arbiter.require(self.client_id)
            shown = preview()
            modal = self.client.gui.add_modal(f"Confirm: {title}")
            with modal:
                self.client.gui.add_markdown(preview_markdown(shown))
                go = self.client.gui.add_button("Confirm motion", color="green")
                cancel = self.client.gui.add_button("Cancel")

            def run() -> None:
                modal.close()
                self.arbiter.require(self.client_id)
                with self.motions.motion():
                    action()

            go.on_click(self.guard(run))
            cancel.on_click(lambda _e: modal.close())

        return self.guard(ask)
