"""Improve tab: the supervised planing improvement session, step by step.

Start (or resume) a session from a demonstration, run each stroke after
confirming its preview, enter the chips weight in the dialog that follows
(unless the lab balance gave it), correct an entry, watch the round's
progress, and show the results table (Table 3.1 columns) with box plots of
the weights per phase. On a real robot the board is registered first
(guarded contacts, appliance/trials/board_registration.py) and shown in the
3D view; a session may then plane the board's typical stroke.
"""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from appliance.api import ChipEntry, StrokeRequest, supports_improvement  # noqa: E402
from appliance.errors import UserError  # noqa: E402
from ui.client_context import ClientContext  # noqa: E402

MAX_GRAMS = 500.0
TYPICAL_STROKE = "typical stroke on the registered board"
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
    """A chips weight from the dialog, in grams; UserError when it is not 0..MAX_GRAMS."""
    try:
        grams = float(value)
    except (TypeError, ValueError):
        raise UserError(f"chips weight must be a number of grams, got {value!r}") from None
    if not math.isfinite(grams) or not 0.0 <= grams <= MAX_GRAMS:
        raise UserError(f"chips weight must be between 0 and {MAX_GRAMS:.0f} g, got {value}")
    return grams


def weights_markdown(entries: list[ChipEntry]) -> str:
    if not entries:
        return "_no chips weights yet_"
    rows = "\n".join(
        f"| {e.stroke_index + 1} | {e.phase} | {e.grams:.2f} | {e.correction_reason or ''} |" for e in entries
    )
    return f"| stroke | phase | chips (g) | correction |\n|---|---|---|---|\n{rows}"


def report_markdown(rows: list[dict]) -> str:
    if not rows:
        return "_no results yet_"
    keys = list(rows[0])
    head = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys)
    body = "\n".join("| " + " | ".join(str(r.get(k, "")) for k in keys) + " |" for r in rows)
    return f"{head}\n{body}"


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


def build_improve_tab(ctx: ClientContext, tab) -> None:
    gui, api = ctx.client.gui, ctx.api
    if not supports_improvement(api):
        with tab:
            gui.add_markdown("Improvement sessions are not available in this appliance yet.")
        return
    state: dict = {"session": None}
    registering = bool(getattr(api, "needs_board_registration", False))
    with tab:
        with gui.add_folder("Session"):
            demo = gui.add_dropdown("Demonstration", ["(none)"])
            board = gui.add_text("Board", "A")
            if registering:
                register = ctx.needs_control(gui.add_button("Register board"))
                registration = gui.add_markdown("_board not registered_")
            start = ctx.needs_control(gui.add_button("Start session"))
            sessions = gui.add_dropdown("Earlier session", ["(none)"])
            resume = ctx.needs_control(gui.add_button("Resume session"))
            refresh = gui.add_button("Refresh")
        with gui.add_folder("Round"):
            status = gui.add_markdown("_no session_")
            progress = gui.add_progress_bar(0.0)
            run = ctx.needs_control(gui.add_button("Run next stroke", color="green"))
            weights = gui.add_markdown("")
        with gui.add_folder("Correct an entry", expand_by_default=False):
            fix_stroke = gui.add_number("Stroke", 1, min=1, step=1)
            fix_grams = gui.add_number("Chips (g) ", 0.0, min=0.0, max=MAX_GRAMS, step=0.01)
            fix_reason = gui.add_text("Reason", "")
            fix = ctx.needs_control(gui.add_button("Save correction"))
        with gui.add_folder("Results", expand_by_default=False):
            show = gui.add_button("Show results")
            table = gui.add_markdown("")
            image = gui.add_image(box_plot_image([]), format="png")

    def session():
        if state["session"] is None:
            raise UserError("start or resume a session first")
        return state["session"]

    def refresh_lists() -> None:
        demos = [f"{e.episode_id}: {e.name}" for e in api.episodes("demonstration")]
        if registering and getattr(api, "board_frame", None) is not None:
            demos.append(TYPICAL_STROKE)
        demo.options = demos or ["(none)"]
        earlier = [
            f"{s.session_id}: board {s.board}, {s.strokes_done}/{s.strokes_total}{' done' if s.finished else ''}"
            for s in api.improvement_sessions()
        ]
        sessions.options = earlier or ["(none)"]

    def show_progress() -> None:
        s = session()
        p = s.progress()
        progress.value = 100.0 * p.strokes_done / max(1, p.strokes_total)
        waiting = s.request()
        next_text = "finished" if p.finished else f"next: {p.phase}"
        status.content = f"Session {s.session_id}: {p.strokes_done} of {p.strokes_total} strokes weighed · {next_text}"
        if waiting is not None:
            status.content += f" · stroke {waiting.stroke_index + 1} waits for its chips weight"
        weights.content = weights_markdown(s.weights())
        run.disabled = p.finished or not ctx.has_control
        refresh_lists()

    def use(new_session) -> None:
        state["session"] = new_session
        show_progress()
        if new_session.request() is not None:
            ask_weight(new_session.request())

    def start_session() -> None:
        if demo.value == TYPICAL_STROKE:
            use(api.start_improvement(None, board.value.strip()))
        elif ":" not in demo.value:
            raise UserError("record a demonstration first")
        else:
            use(api.start_improvement(int(demo.value.split(":")[0]), board.value.strip()))
        refresh_lists()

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

    def ask_weight(request: StrokeRequest) -> None:
        modal = gui.add_modal(f"Chips weight of stroke {request.stroke_index + 1}")
        with modal:
            gui.add_markdown(
                f"Phase **{request.phase}** ({request.phase_index + 1} of {request.phase_total}). "
                "Weigh the chips of this stroke and enter the weight in grams."
            )
            grams = gui.add_number("Chips (g)", 0.0, step=0.01)  # no clamping: an out-of-range entry is refused with a message
            error = gui.add_markdown("")
            save = gui.add_button("Save weight", color="green")

        def store() -> None:
            try:
                session().enter_weight(parse_grams(grams.value))
            except UserError as exc:
                error.content = f"**Not saved:** {exc}"
                return
            modal.close()
            show_progress()

        save.on_click(ctx.controlled(store))

    def run_stroke() -> None:
        s = session()
        waiting = s.run_next_stroke()
        told = getattr(s, "last_message", "")
        if waiting is not None:
            ask_weight(waiting)
        show_progress()
        if told:
            status.content += f"\n\n**{told}**"

    def correct() -> None:
        session().correct_weight(int(fix_stroke.value) - 1, parse_grams(fix_grams.value), fix_reason.value.strip())
        show_progress()

    def show_results() -> None:
        s = session()
        table.content = report_markdown(s.report().rows)
        image.image = box_plot_image(s.weights())

    start.on_click(ctx.controlled(start_session))
    if registering:
        register.on_click(ctx.guard(ask_register))
        if getattr(api, "board_frame", None) is not None:
            show_board_frame(ctx.client.scene, api.board_frame)
    resume.on_click(ctx.controlled(resume_session))
    refresh.on_click(ctx.guard(refresh_lists))
    run.on_click(ctx.confirm_motion("next stroke", lambda: session().preview_next(), run_stroke))
    fix.on_click(ctx.controlled(correct))
    show.on_click(ctx.guard(show_results))
    ctx.episode_listeners.append(ctx.guard(refresh_lists))
    ctx.guard(refresh_lists)()
