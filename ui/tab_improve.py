"""Improve tab: the supervised planing improvement session, step by step.

Start (or resume) a session from a demonstration, run each stroke after
confirming its preview (a progress bar while it runs), enter the chips
weight in the dialog that follows (the stroke's force profile beside the
field; a value far from the session's median asks to be confirmed; skipped
when the lab balance gave it), undo the last entry, correct one (confirmed
with the old and new value), watch the session's progress and the weights'
history, and show the results (Table 3.1 columns) with box plots of the
weights per phase. On a real robot the board is registered first (guarded
contacts, appliance/trials/board_registration.py) and shown in the 3D view;
a session may then plane the board's typical stroke.

Every browser follows the same session (ui.session_hub): watchers see its
progress, the running stroke and the chip dialog read-only.
"""
from __future__ import annotations

import math
import threading
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import viser.uplot  # noqa: E402

from appliance.api import ChipEntry, StrokeRequest, supports_improvement  # noqa: E402
from appliance.errors import UserError  # noqa: E402
from ui.client_context import ClientContext  # noqa: E402
from ui.format import explain, sig, table_html  # noqa: E402
from ui.session_hub import StrokeRun  # noqa: E402
from ui.tab_demos import BoardChoice  # noqa: E402

MAX_GRAMS = 500.0
TYPICAL_STROKE = "typical stroke on the registered board"
FAR_FROM_MEDIAN = 4.0  # an entry more than 4x (or less than 1/4 of) the session's median asks for confirmation
STROKE_TICK_S = 0.25
STROKE_OVERHEAD_S = 6.0  # approach and lift around the stroke's own duration, until one stroke was timed
# The Register dialog's extent choices (appliance/trials/board_registration.py EXTENTS).
REGISTRATION_EXTENTS = {"probe the edges": "probe", "taught corners": "corners", "nominal size": "nominal"}


def show_board_frame(scene, frame) -> None:
    """The registered board in the 3D view: its top face as a thin box, and its frame's axes."""
    from scipy.spatial.transform import Rotation

    T = frame.pose()
    xyzw = Rotation.from_matrix(T[:3, :3]).as_quat()
    wxyz = (float(xyzw[3]), float(xyzw[0]), float(xyzw[1]), float(xyzw[2]))
    centre = frame.origin_m + 0.5 * frame.length_m * frame.along_axis - 0.002 * frame.up_axis
    scene.add_box("/registered_board", color=(214, 170, 110), dimensions=(frame.length_m, frame.width_m, 0.004),
                  wxyz=wxyz, position=tuple(map(float, centre)), opacity=0.6)
    scene.add_frame("/registered_board_frame", axes_length=0.06, axes_radius=0.003, wxyz=wxyz,
                    position=tuple(map(float, frame.origin_m)))



def parse_grams(value) -> float:
    """A chips weight from the dialog, in grams; UserError when it is empty or not 0..MAX_GRAMS."""
    if value is None or (isinstance(value, str) and not value.strip()):
        raise UserError("enter the chips weight in grams (the field is empty)")
    try:
        grams = float(str(value).strip().replace(",", "."))
    except (TypeError, ValueError):
        raise UserError(f"chips weight must be a number of grams, got {value!r}") from None
    if not math.isfinite(grams) or not 0.0 <= grams <= MAX_GRAMS:
        raise UserError(f"chips weight must be between 0 and {MAX_GRAMS:.0f} g, got {value}")
    return grams


def far_from_median(grams: float, earlier: list[float]) -> str:
    """Why ``grams`` needs a second look against the session's entries so far ("" when it does not)."""
    if not earlier:
        return ""
    median = float(np.median(earlier))
    if median <= 0.0:
        return ""
    if grams > FAR_FROM_MEDIAN * median:
        return f"{sig(grams)} g is {grams / median:.0f}x the median of this session so far ({sig(median)} g)"
    if grams < median / FAR_FROM_MEDIAN:
        return f"{sig(grams)} g is less than a quarter of the median of this session so far ({sig(median)} g)"
    return ""


def weights_html(entries: list[ChipEntry]) -> str:
    if not entries:
        return "<i>no chips weights yet</i>"
    rows = [(e.stroke_index + 1, e.phase, e.grams, e.correction_reason or "-") for e in entries]
    return table_html(("stroke", "phase", "chips (g)", "correction"), rows)


def report_html(rows: list[dict]) -> str:
    """Table 3.1's row as two narrow tables: the phases (strokes, mean chips) and the tests."""
    if not rows:
        return "<i>no results yet</i>"
    row = rows[0]
    phases = [p for p in ("IP", "EXP1", "UP1", "EXP2", "UP2") if p in row]
    phase_rows = [(p, row.get(f"n_{p}"), row.get(p)) for p in phases]
    tests = [k for k in row if k.startswith("p(")]
    test_rows = [(k[2:-1].replace("<", " < "), row[k],
                  "-" if row[k] is None else ("yes" if row[k] < 0.01 else "no")) for k in tests]
    html = table_html(("phase", "strokes", "mean chips (g)"), phase_rows, caption=f"Board {row.get('board', '-')}")
    html += table_html(("one-sided test", "p (Mann-Whitney U)", "significant at 1 %"), test_rows)
    return html


def box_plot_image(entries: list[ChipEntry]) -> np.ndarray:
    """An RGB image (H, W, 3 uint8) of chips weight box plots per phase."""
    phases: dict[str, list[float]] = {}
    for e in entries:
        phases.setdefault(e.phase, []).append(e.grams)
    fig, ax = plt.subplots(figsize=(4.0, 2.6), dpi=100)
    if phases:
        ax.boxplot(list(phases.values()), tick_labels=list(phases))
    ax.set_ylabel("chips (g)")
    ax.set_title("Chips weight per phase")
    fig.tight_layout()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    plt.close(fig)
    return image


def _history(entries: list[ChipEntry]) -> tuple[np.ndarray, np.ndarray]:
    if not entries:
        return np.array([1.0, 2.0]), np.full(2, np.nan)
    x = np.array([e.stroke_index + 1 for e in entries], dtype=float)
    y = np.array([e.grams for e in entries], dtype=float)
    if len(x) == 1:
        return np.array([x[0], x[0] + 1]), np.array([y[0], np.nan])
    return x, y


def _dots(label: str, color: str) -> viser.uplot.Series:
    return viser.uplot.Series(label=label, stroke=color, width=1,
                              points={"show": True, "size": 5, "stroke": color, "fill": color})


def build_improve_tab(ctx: ClientContext, tab) -> None:
    gui, api, hub = ctx.client.gui, ctx.api, ctx.hub
    if not supports_improvement(api):
        with tab:
            gui.add_markdown("Improvement sessions are not available in this appliance yet.")
        return
    dialog: dict = {"modal": None, "stroke": None}
    # One thread at a time builds or closes this client's chip dialog: the hub's notifications
    # (the session's thread) and the browser's clicks both do, and a dialog closed by one while
    # the other filled it failed with viser's KeyError of the removed container.
    dialog_lock = threading.RLock()
    registering = bool(getattr(api, "needs_board_registration", False))

    def session():
        if hub.session is None:
            raise UserError("start or resume a session first")
        return hub.session

    def can_run() -> bool:
        s = hub.session
        return s is not None and hub.stroke is None and s.request() is None and not s.progress().finished

    with tab:
        with gui.add_folder("Session"):
            demo = gui.add_dropdown("Demonstration", ["(none)"], hint="the demonstration the session imitates")
            include_flagged = gui.add_checkbox("Include flagged", False,
                                               hint="list flagged demonstrations too (arm left teach, failed)")
            board = BoardChoice(gui, api.board_presets())
            if registering:
                register = ctx.needs_control(gui.add_button("Register board"))
                registration = gui.add_markdown("_board not registered_")
            start = ctx.needs_control(gui.add_button("Start session"))
            sessions = gui.add_dropdown("Earlier session", ["(none)"])
            resume = ctx.needs_control(gui.add_button("Resume session"))
            refresh = gui.add_button("Refresh")
        with gui.add_folder("Round"):
            status = gui.add_html("<i>no session</i>")
            gui.add_markdown("Session")
            progress = gui.add_progress_bar(0.0)
            stroke_text = gui.add_markdown("", visible=False)
            stroke_bar = gui.add_progress_bar(0.0, visible=False, animated=True)
            run = ctx.needs_control(gui.add_button("Run next stroke", color="green"), motion=True, enabled_if=can_run)
            weigh = ctx.needs_control(gui.add_button("Enter chips weight", visible=False))
            undo = ctx.needs_control(gui.add_button("Undo last entry", hint="enter the last weighed stroke's weight again"))
            weights = gui.add_html("")
            history = gui.add_uplot(_history([]), (viser.uplot.Series(label="stroke"), _dots("chips (g)", "#1864ab")),
                                    title="Chips weight per stroke (g)", aspect=2.0,
                                    scales={"x": {"time": False}})
        with gui.add_folder("Correct an entry", expand_by_default=False):
            fix_stroke = gui.add_number("Stroke", 1, min=1, step=1)
            fix_grams = gui.add_text("Corrected chips (g)", "")
            fix_reason = gui.add_text("Reason", "")
            fix = ctx.needs_control(gui.add_button("Save correction"))
        with gui.add_folder("Results", expand_by_default=False):
            show = gui.add_button("Show results")
            table = gui.add_html("")
            image = gui.add_image(box_plot_image([]), format="png")

    def refresh_lists() -> None:
        shown = [e for e in api.episodes("demonstration") if include_flagged.value or not e.flags]
        demos = [f"{e.episode_id}: {e.name}" + (" (flagged)" if e.flags else "") for e in shown]
        if registering and getattr(api, "board_frame", None) is not None:
            demos.append(TYPICAL_STROKE)
        options = demos or ["(none)"]
        if tuple(demo.options) != tuple(options):
            current = demo.value
            demo.options = options
            demo.value = current if current in options else options[-1]
        earlier = [
            f"{s.session_id}: board {s.board}, {s.strokes_done}/{s.strokes_total}{' done' if s.finished else ''}"
            for s in api.improvement_sessions()
        ] or ["(none)"]
        if tuple(sessions.options) != tuple(earlier):
            sessions.options = earlier

    def show_progress() -> None:
        s = hub.session
        if s is None:
            return
        p = s.progress()
        waiting = s.request()
        progress.value = 100.0 * p.strokes_done / max(1, p.strokes_total)
        next_text = "finished" if p.finished else f"next: {p.phase}"
        text = f"Session {s.session_id}: {p.strokes_done} of {p.strokes_total} strokes weighed · {next_text}"
        if waiting is not None:
            text += f" · stroke {waiting.stroke_index + 1} waits for its chips weight"
        status.content = f'<div style="font-size:0.9em">{explain(text)}</div>'
        entries = s.weights()
        weights.content = weights_html(entries)
        history.data = _history(entries)
        weigh.visible = waiting is not None
        ctx.control_changed()

    def show_stroke() -> None:
        run_ = hub.stroke
        stroke_text.visible = stroke_bar.visible = run_ is not None
        if run_ is not None:
            stroke_bar.value = 100.0 * run_.fraction
            stroke_text.content = f"stroke {run_.number} running: {run_.message}"
        ctx.control_changed()

    def on_hub(what: str) -> None:
        with dialog_lock:
            update_from_hub(what)

    def update_from_hub(what: str) -> None:
        if what == "stroke":
            show_stroke()
            return
        if what == "session":
            close_dialog()
            show_stroke()
        show_progress()
        s = hub.session
        waiting = s.request() if s is not None else None
        if waiting is None:
            close_dialog()
        elif what in ("request", "session") and dialog["stroke"] != waiting.stroke_index:
            ask_weight(waiting)

    def use(new_session) -> None:
        hub.use(new_session)
        refresh_lists()

    def start_session() -> None:
        if demo.value == TYPICAL_STROKE:
            use(api.start_improvement(None, board.value))
        elif ":" not in demo.value:
            raise UserError("record a demonstration first")
        else:
            use(api.start_improvement(int(demo.value.split(":")[0]), board.value))
        api.log_event("session", f"improvement session {hub.session.session_id} started on board {board.value}",
                      who=ctx.who)

    def register_board(extent: str) -> None:
        frame = api.register_board(board.value.strip(), extent=extent)
        registration.content = (f"Board registered: top face at z = {1000 * frame.origin_m[2]:.1f} mm, tilt "
                                f"{frame.tilt_deg:.2f} deg, flat within {1000 * frame.flatness_m:.2f} mm, "
                                f"{1000 * frame.length_m:.0f} x {1000 * frame.width_m:.0f} mm ({extent}, "
                                f"{len(frame.points_m)} contacts)")
        show_board_frame(ctx.client.scene, frame)
        refresh_lists()

    def ask_register() -> None:
        ctx.arbiter.require(ctx.client_id)
        modal = gui.add_modal("Register the board")
        with modal:
            gui.add_markdown(f"Clamp board **{board.value.strip()}**, park the plane over its middle (sole down, toe "
                             "along the grain), then register: the arm touches the board's surface at four points, "
                             "then finds its edges by touching near them. Or teach two opposite corners first: "
                             "**Teach corners** puts the arm in teach mode; guide the plane's tcp mark over a "
                             "corner, hold it still, **Corner here**; then the opposite corner.")
            teach = gui.add_button("Teach corners")  # first: the dialog focuses it, not the dropdown
            corner = gui.add_button("Corner here", disabled=True)
            taught = gui.add_markdown("")
            extent = gui.add_dropdown("Extent", list(REGISTRATION_EXTENTS), initial_value="probe the edges")
            go = gui.add_button("Touch and register", color="green")
            cancel = gui.add_button("Cancel")

        def start_teaching() -> None:
            api.set_mode("teach")
            corner.disabled = False
            extent.value = "taught corners"
            taught.content = "_teach mode: guide the plane's tcp mark over a corner, hold it still_"

        def keep_corner() -> None:
            where = api.teach_board_corner()
            count = len(api.taught_corners)
            taught.content = (f"Corner {count} at {np.round(1000 * where).astype(int).tolist()} mm"
                              + (": now the opposite corner" if count < 2 else ": let go of the plane and register"))

        def run() -> None:
            modal.close()
            register_board(REGISTRATION_EXTENTS[extent.value])

        teach.on_click(ctx.controlled(start_teaching))
        corner.on_click(ctx.controlled(keep_corner))
        go.on_click(ctx.controlled(run))
        cancel.on_click(lambda _event: modal.close())

    def resume_session() -> None:
        if ":" not in sessions.value:
            raise UserError("there is no earlier session")
        use(api.resume_improvement(int(sessions.value.split(":")[0])))

    # --- the chip dialog -----------------------------------------------------------
    def close_dialog() -> None:
        with dialog_lock:
            modal, dialog["modal"], dialog["stroke"] = dialog["modal"], None, None
            if modal is not None:
                modal.close()

    def ask_weight(request: StrokeRequest, correcting: ChipEntry | None = None) -> None:
        """The chips weight dialog of ``request``'s stroke; ``correcting``: re-enter (undo) that entry."""
        with dialog_lock:
            build_weight_dialog(request, correcting)

    def build_weight_dialog(request: StrokeRequest, correcting: ChipEntry | None) -> None:
        close_dialog()
        s = session()
        editable = ctx.has_control
        number = request.stroke_index + 1
        title = f"Chips weight of stroke {number}" if correcting is None else f"Enter stroke {number}'s weight again"
        modal = gui.add_modal(title)
        dialog["modal"], dialog["stroke"] = modal, request.stroke_index
        with modal:
            phase = explain(request.phase)
            count = f" ({request.phase_index + 1} of {request.phase_total})" if request.phase_total else ""
            gui.add_html(f"<div>Phase <b>{phase}</b>{count}. "
                         + ("Weigh the chips of this stroke and enter the weight in grams.</div>" if editable else
                            "The browser in control enters the weight (read-only here).</div>"))
            problem = s.stroke_problem(request.stroke_index)
            if problem:
                gui.add_html(f'<div style="color:#b35c00">{explain(problem)}</div>')
            profile = s.stroke_profile(request.stroke_index)
            if profile is not None and len(profile[0]) >= 2:
                t, f = profile
                step = max(1, len(t) // 600)
                gui.add_uplot((t[::step], f[::step]),
                              (viser.uplot.Series(label="t (s)"),
                               viser.uplot.Series(label="normal force (N)", stroke="red", width=2)),
                              title=f"Stroke {number}: measured normal force (N)", aspect=2.5,
                              scales={"x": {"time": False}})
            else:
                gui.add_html("<div>No force profile for this stroke: its recording shows no pressing on the board.</div>")
            if correcting is not None:
                gui.add_markdown(f"Entered before: **{sig(correcting.grams)} g** (kept in the audit trail).")
            grams = gui.add_text("Chips (g)", "", disabled=not editable, hint="grams, e.g. 0.85")
            error = gui.add_markdown("")
            if editable:
                save = gui.add_button("Save weight", color="green")
                confirm = gui.add_button("Save anyway", color="orange", visible=False)
                change = gui.add_button("Change the value", visible=False)
            else:
                done = gui.add_button("Close")
                done.on_click(lambda _e: close_dialog())
                return

        def earlier() -> list[float]:
            return [e.grams for e in s.weights() if e.stroke_index != request.stroke_index]

        def store(checked: bool) -> None:
            try:
                value = parse_grams(grams.value)
                doubt = "" if checked else far_from_median(value, earlier())
                if doubt:
                    error.content = f"**Please check:** {doubt}. Save it anyway?"
                    confirm.label = f"Save {sig(value)} g anyway"
                    confirm.visible = change.visible = True
                    save.visible = False
                    return
                if correcting is None:
                    s.enter_weight(value)
                    api.log_event("session", f"session {s.session_id}: stroke {number} weighs {sig(value)} g",
                                  who=ctx.who)
                else:
                    s.correct_weight(request.stroke_index, value, f"undo: re-entered, was {sig(correcting.grams)} g")
                    confirm_correction(number, correcting.grams, value, "undo of the last entry")
            except UserError as exc:
                error.content = f"**Not saved:** {exc}"
                return
            close_dialog()
            hub.notify("weights")

        def change_value() -> None:
            error.content = ""
            confirm.visible = change.visible = False
            save.visible = True

        save.on_click(ctx.controlled(lambda: store(False)))
        confirm.on_click(ctx.controlled(lambda: store(True)))
        change.on_click(ctx.guard(change_value))

    def confirm_correction(number: int, old: float, new: float, reason: str) -> None:
        message = f"stroke {number} corrected: {sig(old)} g -> {sig(new)} g ({reason})"
        ctx.client.add_notification("Correction saved", message, color="green", auto_close_seconds=10.0)
        api.log_event("session", f"session {session().session_id}: {message}", who=ctx.who)

    # --- strokes -------------------------------------------------------------------
    def run_stroke() -> None:
        s = session()
        if not can_run():
            raise UserError("the session has no stroke to run now (a stroke runs or waits for its weight)")
        preview = s.preview_next()
        number = s.progress().strokes_done + 1
        expected = preview.duration_s + hub_overhead["s"]
        hub.stroke = StrokeRun(number, time.monotonic(), expected, 0.0, "starting")
        hub.notify("stroke")
        done = threading.Event()

        def tick() -> None:
            while not done.wait(STROKE_TICK_S):
                run_ = hub.stroke
                if run_ is None:
                    return
                elapsed = time.monotonic() - run_.started_s
                run_.fraction = min(0.97, elapsed / max(run_.expected_s, 0.1))
                run_.message = f"{elapsed:.0f} s of about {run_.expected_s:.0f} s"
                hub.notify("stroke")

        threading.Thread(target=tick, daemon=True, name="panel-stroke-progress").start()
        started = time.monotonic()
        try:
            s.run_next_stroke()
            told = getattr(s, "last_message", "")  # the lab balance's refusal, a weighing that failed
            if told:
                api.log_event("session", f"stroke {number}: {told}", "warning", who=ctx.who)
        finally:
            done.set()
            hub_overhead["s"] = max(0.0, time.monotonic() - started - preview.duration_s)
            hub.stroke = None
            hub.notify("stroke")
        hub.notify("request")

    hub_overhead = {"s": STROKE_OVERHEAD_S}

    def open_weight_dialog() -> None:
        waiting = session().request()
        if waiting is None:
            raise UserError("no stroke waits for its chips weight")
        ask_weight(waiting)

    def undo_last() -> None:
        s = session()
        entries = s.weights()
        if not entries:
            raise UserError("no entry to undo")
        last = max(entries, key=lambda e: e.stroke_index)
        ask_weight(StrokeRequest(s.session_id, last.stroke_index, last.phase, 0, 0), correcting=last)

    def correct() -> None:
        s = session()
        index = int(fix_stroke.value) - 1
        old = next((e.grams for e in s.weights() if e.stroke_index == index), None)
        if old is None:
            raise UserError(f"stroke {index + 1} has no chips weight to correct")
        value = parse_grams(fix_grams.value)
        reason = fix_reason.value.strip()
        s.correct_weight(index, value, reason)
        confirm_correction(index + 1, old, value, reason)
        fix_grams.value, fix_reason.value = "", ""
        hub.notify("weights")

    def show_results() -> None:
        s = session()
        table.content = report_html(s.report().rows)
        image.image = box_plot_image(s.weights())

    start.on_click(ctx.controlled(start_session))
    if registering:
        register.on_click(ctx.guard(ask_register))
        if getattr(api, "board_frame", None) is not None:
            show_board_frame(ctx.client.scene, api.board_frame)
    resume.on_click(ctx.controlled(resume_session))
    refresh.on_click(ctx.guard(refresh_lists))
    include_flagged.on_update(ctx.guard(refresh_lists))
    run.on_click(ctx.confirm_motion("next stroke", lambda: session().preview_next(), run_stroke))
    weigh.on_click(ctx.controlled(open_weight_dialog))
    undo.on_click(ctx.controlled(undo_last))
    fix.on_click(ctx.controlled(correct))
    show.on_click(ctx.guard(show_results))
    ctx.episode_listeners.append(ctx.guard(refresh_lists))
    hub.listen(ctx.client_id, on_hub)
    ctx.guard(refresh_lists)()
    if hub.session is not None:  # a browser that connects mid-session follows it at once
        on_hub("session")
