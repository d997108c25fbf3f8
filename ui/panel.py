"""The browser control panel: a Viser server in front of the appliance API.

``Panel(api, host, port, require_token, data_dir).start()`` serves it and
prints its URL; ``stop()`` ends it. Every client first passes the token gate
(``ui.access``), then gets its own controls (``client.gui``/``client.scene``):
the status bar and live view, take/release/request control, and the tabs.
Panel-wide: the live updater (one poll for every client), the event log,
the improvement session every client follows (``ui.session_hub``), and the
lists every client refreshes when the store changed.
"""
from __future__ import annotations

import datetime as _dt
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import viser

from appliance.errors import UserError
from ui.access import TokenGate, guard_websocket_origin, load_or_create_token, token_required
from ui.client_context import ClientContext, MotionTracker
from ui.control import ControlArbiter
from ui.live import LiveUpdater, LiveView
from ui.session_hub import SessionHub
from ui.viser_threads import protect_client, protect_server
from ui.tab_datasets import build_datasets_tab
from ui.tab_demos import build_demos_tab
from ui.tab_improve import build_improve_tab
from ui.tab_robot import build_robot_tab
from ui.tab_trials import build_trials_tab

log = logging.getLogger(__name__)

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "sim" / "models" / "scene_planing.xml"
LOGIN_FAILURE_DELAY_S = 1.0  # slows guessing; runs on the callback pool, not the event loop
STORE_EVENT_KINDS = ("recording", "store", "recovery", "session", "appliance")  # events after which lists are refreshed
STOP_NOTICE_S = 0.5  # time for the "appliance stopped" banner to reach the browsers before the server closes
NOTICE_S = 20.0  # how long a warning or an error (not an e-stop) is shown as a toast
REPEAT_NOTICE_S = 60.0  # the same message is not toasted again within this time


class PanelError(UserError):
    """The panel cannot start (bad model file, token file, ...)."""


class Panel:
    """The Viser panel for one appliance API."""

    def __init__(
        self,
        api,
        host: str = "127.0.0.1",
        port: int = 8080,
        require_token: bool = False,
        data_dir: str | Path = ".",
        model_path: str | Path = DEFAULT_MODEL,
        scene_hz: float = 30.0,
        print_fn=print,
    ):
        self.api = api
        self.host = host
        self.requested_port = port
        self.data_dir = Path(data_dir)
        self._print = print_fn
        try:
            self.model = mujoco.MjModel.from_xml_path(str(model_path))
        except (ValueError, FileNotFoundError) as exc:
            raise PanelError(f"cannot load the panel's model {model_path}: {exc}") from None
        token = None
        if token_required(host, require_token):
            token, created = load_or_create_token(self.data_dir)
            if created:
                self._print(f"panel access token (shown once, stored in {self.data_dir / 'panel_token'}): {token}")
        self.gate = TokenGate(token)
        self.motions = MotionTracker()
        self.arbiter = ControlArbiter(api, motion_running=lambda: self.motions.running)
        self.updater = LiveUpdater(api, scene_hz=scene_hz)
        self.updater.on_events = self._events_arrived
        self.hub = SessionHub()
        self._sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self.server: viser.ViserServer | None = None
        self._held = 0
        self._refresher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="panel-lists")
        self.stopping = False

    @property
    def port(self) -> int:
        if self.server is None:
            raise PanelError("the panel is not started")
        return self.server.get_port()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    @property
    def held_on_disconnect(self) -> int:
        """How many times a controlling client left mid-motion and the robot was put into hold."""
        return self._held

    def start(self) -> "Panel":
        self.server = viser.ViserServer(host=self.host, port=self.requested_port, label="Skill appliance", verbose=False)
        protect_server(self.server)
        guard_websocket_origin(self.server, self.host)
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.server.initial_camera.position = (1.4, -1.2, 1.0)
        self.server.initial_camera.look_at = (0.4, 0.0, 0.3)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.arbiter.on_change(self._control_changed)
        self.arbiter.request_listeners.append(self._control_requested)
        self.updater.start()
        self._print(f"panel: {self.url}" + (" (access token required)" if self.gate.required else ""))
        return self

    def stop(self) -> None:
        """Tell every browser the appliance stopped, then end the updater and the server."""
        if self.stopping:
            return
        self.stopping = True
        self.updater.stop()
        at = _dt.datetime.now().strftime("%H:%M:%S")
        for session in self.sessions():
            try:
                session.appliance_stopped(at)
            except Exception:  # noqa: BLE001 - a browser going away must not stop the shutdown
                log.debug("could not tell client %s", session.client.client_id, exc_info=True)
        self._refresher.shutdown(wait=True, cancel_futures=True)
        if self.server is not None:
            if self._sessions:
                time.sleep(STOP_NOTICE_S)
            self.server.stop()

    def sessions(self) -> list["ClientSession"]:
        with self._lock:
            return list(self._sessions.values())

    def _events_arrived(self, new) -> None:
        """New events from the appliance: warnings and errors are told to every browser at once;
        after a change of the store, every browser's lists are refreshed (off the updater's thread)."""
        for event in new:
            if event.level != "info":
                for session in self.sessions():
                    session.tell(event)
        if any(e.kind in STORE_EVENT_KINDS for e in new) and not self.stopping:
            self._refresher.submit(self._refresh_lists)

    def _refresh_lists(self) -> None:
        for session in self.sessions():
            if self.stopping:
                return
            session.refresh_lists()

    def _control_requested(self, owner: int, requester: int) -> None:
        session = self._sessions.get(owner)
        if session is not None:
            session.ask_to_grant(requester)

    def session(self, client_id: int) -> "ClientSession | None":
        return self._sessions.get(client_id)

    def _connect(self, client: viser.ClientHandle) -> None:
        protect_client(client)  # before anything is pushed to it from several threads
        session = ClientSession(self, client)
        with self._lock:
            self._sessions[client.client_id] = session
        session.begin()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self._sessions.pop(client.client_id, None)
        if session is not None and session.trials_tab is not None:
            session.trials_tab.close()
        self.updater.remove(client.client_id)
        self.hub.forget(client.client_id)
        if self.stopping:
            # The server's stop disconnects every browser, and its callbacks may run after the
            # appliance has stopped too (its link and rings closed): nothing to hold then.
            return
        try:
            if self.arbiter.client_left(client.client_id):
                self._held += 1
                log.warning("controlling client %s left during a motion: robot put into hold", client.client_id)
        except Exception:  # noqa: BLE001 - logged; the link's own watchdog still holds
            log.exception("could not put the robot into hold after client %s left", client.client_id)

    def _control_changed(self, _owner) -> None:
        for session in self.sessions():
            session.control_changed()


class ClientSession:
    """One browser: the login form, then (once admitted) its panel."""

    def __init__(self, panel: Panel, client: viser.ClientHandle):
        self.panel = panel
        self.client = client
        self.ctx: ClientContext | None = None
        self.view: LiveView | None = None
        self._take = None
        self._release = None
        self.trials_tab = None
        self._request = None
        self._requested = False
        self._told: dict[str, float] = {}  # message -> when it was last toasted here

    @property
    def admitted(self) -> bool:
        return self.ctx is not None

    def begin(self) -> None:
        if self.panel.gate.required:
            self._show_login()
        else:
            self._build()

    def _show_login(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Sign in") as form:
            gui.add_markdown("This panel needs its **access token** (printed when the appliance first started).")
            token = gui.add_text("Access token", "")
            enter = gui.add_button("Sign in")
            error = gui.add_markdown("")

        def attempt(_event) -> None:
            if self.panel.gate.admits(token.value):
                form.remove()
                self._build()
            else:
                time.sleep(LOGIN_FAILURE_DELAY_S)
                error.content = "**Wrong token.**"

        enter.on_click(attempt)

    def _build(self) -> None:
        panel, client = self.panel, self.client
        ctx = ClientContext(client, panel.api, panel.arbiter, panel.motions, panel.data_dir)
        gui = client.gui
        view = LiveView(ctx, panel.model, panel.updater.window.seconds)
        ctx.after_action = lambda: panel.updater.refresh_status(view)
        ctx.hub = panel.hub
        with gui.add_folder("Control", order=0.5):
            self._control_text = gui.add_markdown("")
            self._take = gui.add_button("Take control")
            self._request = gui.add_button("Request control", visible=False,
                                           hint="ask the browser in control to hand it over")
            self._release = gui.add_button("Release control", visible=False)
        self._take.on_click(ctx.guard(lambda: panel.arbiter.take(client.client_id)))
        self._request.on_click(ctx.guard(self._ask_for_control))
        self._release.on_click(ctx.guard(lambda: panel.arbiter.release(client.client_id)))
        tabs = gui.add_tab_group(order=2)
        build_robot_tab(ctx, tabs.add_tab("Robot"))
        build_demos_tab(ctx, tabs.add_tab("Demonstrations"), view)
        build_improve_tab(ctx, tabs.add_tab("Improve"))
        build_datasets_tab(ctx, tabs.add_tab("Datasets"))
        self.trials_tab = build_trials_tab(ctx, tabs.add_tab("Trials"))
        self.ctx, self.view = ctx, view
        self.control_changed()
        panel.updater.add(client.client_id, view)
        panel.updater.refresh_status(view)

    def _ask_for_control(self) -> None:
        if self.panel.arbiter.request(self.client.client_id):
            return
        self._requested = True
        self.control_changed()
        self.client.add_notification("Control", f"asked browser {self.panel.arbiter.owner} for control",
                                     auto_close_seconds=5.0)

    def ask_to_grant(self, requester: int) -> None:
        """The controlling browser: a watcher asks for control."""
        gui = self.client.gui
        modal = gui.add_modal(f"Browser {requester} asks for control")
        with modal:
            gui.add_markdown(f"Browser {requester} asks to take over control of the robot. Granting it makes "
                             "this browser read-only.")
            grant = gui.add_button("Grant control", color="green")
            refuse = gui.add_button("Keep control")

        def do_grant() -> None:
            modal.close()
            self.panel.arbiter.grant(self.client.client_id, requester)
            self.panel.api.log_event("control", f"control handed to browser {requester}", who=self.ctx.who)

        def do_refuse() -> None:
            modal.close()
            self.panel.arbiter.refuse(self.client.client_id, requester)

        grant.on_click(self.ctx.guard(do_grant))
        refuse.on_click(self.ctx.guard(do_refuse))

    def control_changed(self) -> None:
        if self.ctx is None:
            return
        arbiter = self.panel.arbiter
        mine = self.ctx.has_control
        if mine or arbiter.owner is None or self.client.client_id not in arbiter.requests:
            self._requested = False
        self._take.visible = arbiter.owner is None
        self._request.visible = arbiter.owner is not None and not mine
        self._request.disabled = self._requested
        self._release.visible = mine
        text = ("This browser has control." if mine else
                "Nobody has control: take it to operate the robot." if arbiter.owner is None else
                f"Browser {arbiter.owner} has control; this browser watches"
                + (" (control requested)." if self._requested else "."))
        if self._control_text.content != text:
            self._control_text.content = text
        self.ctx.control_changed()

    def tell(self, event) -> None:
        """A warning or an error from the appliance, told to this browser at once."""
        if self.ctx is None:
            return
        now = time.monotonic()
        if now - self._told.get(event.message, -1e9) < REPEAT_NOTICE_S:
            return  # the same words again (a link that keeps dropping): the event log counts them
        self._told[event.message] = now
        title = "E-STOP" if event.kind == "estop" else ("Error" if event.level == "error" else "Warning")
        # An e-stop stays until closed; the rest close after a while (the event log keeps everything).
        self.client.add_notification(title, event.message, color="red" if event.level == "error" else "orange",
                                     with_close_button=True,
                                     auto_close_seconds=None if event.kind == "estop" else NOTICE_S)

    def refresh_lists(self) -> None:
        if self.ctx is None:
            return
        for listener in list(self.ctx.episode_listeners):
            listener()

    def appliance_stopped(self, at: str) -> None:
        if self.view is None:
            return
        self.view.stopped_at = at
        self.view.show_banner()
        self.ctx.set_stopped(True)
        for handle in (self._take, self._request, self._release, self.view.stop):
            handle.disabled = True
        # Out of Viser's send window now: the server closes STOP_NOTICE_S later, and a loaded host's
        # windowed send may come after that (the banner was lost at load 20, the buttons greyed).
        self.client.flush()
