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
from ui.preview import preview_html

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
        self._controlled: list = []  # (handle, is_motion, extra condition for being enabled)
        self.stopped = False  # the e-stop is latched: every motion button is disabled
        self.after_action: Callable[[], None] = lambda: None
        self.episode_listeners: list[Callable[[], None]] = []  # called when the episode list changed
        self.status_listeners: list[Callable[[object], None]] = []  # called with each LinkStatus (10 Hz)
        self.hub = None  # the panel's SessionHub (ui.session_hub)

    @property
    def client_id(self) -> int:
        return self.client.client_id

    @property
    def has_control(self) -> bool:
        return self.arbiter.is_controller(self.client_id)

    @property
    def who(self) -> str:
        """This client as the event log names it."""
        return f"browser {self.client_id}"

    def notify_error(self, title: str, exc: Exception) -> None:
        """Tell this client at once; the toast stays until closed (the event log keeps robot refusals)."""
        self.client.add_notification(title, str(exc), color="red", with_close_button=True)

    def guard(self, fn: Callable[[], None], title: str = "Refused", *, keep: bool = False) -> Callable[[object], None]:
        """A GUI callback that runs ``fn()`` and shows a refusal instead of raising; with ``keep``
        (robot actions) the refusal also goes into the appliance's event log, which every client sees."""

        def callback(_event=None) -> None:
            try:
                fn()
            except UserError as exc:
                self.notify_error(title, exc)
                if keep:
                    self._keep(f"{title.lower()}: {exc}", "warning")
            except Exception as exc:  # noqa: BLE001 - an unexpected failure must reach the operator, not vanish in a pool
                log.exception("panel action failed")
                self.notify_error("Internal error", exc)
                self._keep(f"internal error (a bug; the appliance's log has the details): {exc}", "error")
            finally:
                self.after_action()

        return callback

    def _keep(self, message: str, level: str) -> None:
        try:
            self.api.log_event("refusal", message, level, who=self.who)
        except Exception:  # noqa: BLE001 - the appliance may be stopping; the toast was shown
            log.exception("could not log the refusal")

    def controlled(self, fn: Callable[[], None], title: str = "Refused") -> Callable[[object], None]:
        """Like ``guard``, but only for the client that has control."""

        def checked() -> None:
            self.arbiter.require(self.client_id)
            fn()

        return self.guard(checked, title, keep=True)

    def needs_control(self, handle, *, motion: bool = False, enabled_if: Callable[[], bool] | None = None):
        """Register a GUI handle that is enabled only while this client has control (and, for a
        ``motion`` button, while the e-stop is not latched; and while ``enabled_if()`` holds)."""
        self._controlled.append((handle, motion, enabled_if))
        self._apply(handle, motion, enabled_if)
        return handle

    def _apply(self, handle, motion: bool, enabled_if) -> None:
        enabled = self.has_control and not (motion and self.stopped) and (enabled_if is None or enabled_if())
        if handle.disabled == enabled:
            handle.disabled = not enabled

    def control_changed(self) -> None:
        for handle, motion, enabled_if in self._controlled:
            self._apply(handle, motion, enabled_if)

    def set_stopped(self, stopped: bool) -> None:
        if stopped != self.stopped:
            self.stopped = stopped
            self.control_changed()

    def require_not_stopped(self) -> None:
        info = self.api.estop_info()
        if info is not None:
            raise UserError(f"the e-stop is latched ({info.why}, by {info.who}): check the robot, then reset it")

    def confirm_motion(self, title: str, preview: Callable[[], MotionPreview], action: Callable[[], None]) -> Callable[[object], None]:
        """A callback that shows ``preview()`` in a modal and runs ``action()`` on Confirm."""

        def ask() -> None:
            self.arbiter.require(self.client_id)
            self.require_not_stopped()
            shown = preview()
            modal = self.client.gui.add_modal(f"Confirm: {title}")
            with modal:
                self.client.gui.add_html(preview_html(shown))
                go = self.client.gui.add_button("Confirm motion", color="green")
                cancel = self.client.gui.add_button("Cancel")

            def run() -> None:
                modal.close()
                self.arbiter.require(self.client_id)
                self.require_not_stopped()
                with self.motions.motion():
                    action()

            go.on_click(self.guard(run, keep=True))
            cancel.on_click(lambda _e: modal.close())

        return self.guard(ask, keep=True)
