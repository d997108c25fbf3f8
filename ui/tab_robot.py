"""Robot tab: modes (monitor / hold / teach, the active one highlighted), F/T tare and the guided calibration."""
from __future__ import annotations

from pathlib import Path

import viser

from ui.client_context import ClientContext
from ui.format import table_html
from ui.preview import motion_preview

MODES = ("monitor", "hold", "teach")
ACTIVE_COLOUR = "green"
IDLE_COLOUR = "gray"

_CALIBRATION_ROWS = (  # summary key, label with unit
    ("mass_kg", "tool mass (kg)"),
    ("com_sensor_mm", "centre of mass (mm, sensor frame)"),
    ("force_bias_n", "force bias (N)"),
    ("torque_bias_nm", "torque bias (N m)"),
    ("force_residual_rms_n", "force residual, rms (N)"),
    ("torque_residual_rms_nm", "torque residual, rms (N m)"),
    ("condition_number", "condition number"),
    ("pose_count", "orientations"),
    ("sensor_serial", "sensor serial"),
)


def calibration_html(result: dict) -> str:
    """The calibration summary as a table with units; keys it does not know are listed as they come."""
    known = {key for key, _ in _CALIBRATION_ROWS}
    rows = [(label, result.get(key)) for key, label in _CALIBRATION_ROWS]
    rows += [(key, value) for key, value in result.items() if key not in known and key != "file"]
    if result.get("file"):
        rows.append(("saved as", Path(result["file"]).name))
    return table_html(("quantity", "value"), rows, caption="Calibration result")


def build_robot_tab(ctx: ClientContext, tab) -> None:
    gui, api = ctx.client.gui, ctx.api
    buttons = {}
    with tab:
        gui.add_markdown("**Mode**")
        for mode in MODES:
            buttons[mode] = ctx.needs_control(gui.add_button(mode.capitalize(), color=IDLE_COLOUR), motion=True)
        buttons["monitor"].on_click(ctx.controlled(lambda: api.set_mode("monitor", who=ctx.who)))
        for mode in ("hold", "teach"):
            buttons[mode].on_click(
                ctx.confirm_motion(
                    f"{mode} mode",
                    lambda mode=mode: motion_preview(api, f"mode:{mode}"),
                    lambda mode=mode: api.set_mode(mode, who=ctx.who),
                )
            )
        gui.add_markdown("**Force/torque sensor**")
        tare = ctx.needs_control(gui.add_button("Tare F/T", hint="zero the F/T reading with the tool at rest"))
        tare.on_click(ctx.controlled(lambda: (api.tare(), ctx.client.add_notification("F/T", "tared", auto_close_seconds=3.0))))
        calibrate = ctx.needs_control(gui.add_button("Guided calibration"), motion=True)
        progress = gui.add_progress_bar(0.0, visible=False)
        result = gui.add_html("")

        def run_calibration() -> None:
            progress.visible = True
            progress.value = 0.0

            def report(fraction: float, message: str) -> None:
                progress.value = 100.0 * max(0.0, min(1.0, fraction))
                result.content = f"<i>calibrating ({progress.value:.0f} %): {message}</i>"

            try:
                outcome = api.calibrate(report)
            except Exception:
                result.content = "<i>calibration failed: see the event log</i>"
                raise
            finally:
                progress.visible = False
            result.content = calibration_html(outcome)

        calibrate.on_click(ctx.confirm_motion("guided calibration", lambda: motion_preview(api, "calibrate"), run_calibration))

    shown = {"mode": None}

    def highlight(mode: str) -> None:
        if mode == shown["mode"]:
            return
        shown["mode"] = mode
        for name, button in buttons.items():
            active = name == mode
            button.color = ACTIVE_COLOUR if active else IDLE_COLOUR
            button.icon = viser.Icon.CHECK if active else None
            button.hint = "the active mode" if active else None

    ctx.status_listeners.append(lambda status: highlight(status.mode))
