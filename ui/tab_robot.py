"""Robot tab: modes (monitor / hold / teach), F/T tare and the guided calibration."""
from __future__ import annotations

import json

from ui.client_context import ClientContext
from ui.preview import motion_preview


def _calibration_markdown(result: dict) -> str:
    rows = "\n".join(f"| {k} | {json.dumps(v) if not isinstance(v, float) else f'{v:.4g}'} |" for k, v in result.items())
    return f"**Calibration result**\n\n| quantity | value |\n|---|---|\n{rows}"


def build_robot_tab(ctx: ClientContext, tab) -> None:
    gui, api = ctx.client.gui, ctx.api
    with tab:
        gui.add_markdown("**Mode**")
        monitor = ctx.needs_control(gui.add_button("Monitor"))
        hold = ctx.needs_control(gui.add_button("Hold"))
        teach = ctx.needs_control(gui.add_button("Teach"))
        monitor.on_click(ctx.controlled(lambda: api.set_mode("monitor")))
        for button, mode in ((hold, "hold"), (teach, "teach")):
            button.on_click(
                ctx.confirm_motion(
                    f"{mode} mode",
                    lambda mode=mode: motion_preview(api, f"mode:{mode}"),
                    lambda mode=mode: api.set_mode(mode),
                )
            )
        gui.add_markdown("**Force/torque sensor**")
        tare = ctx.needs_control(gui.add_button("Tare F/T"))
        tare.on_click(ctx.controlled(lambda: (api.tare(), ctx.client.add_notification("F/T", "tared", auto_close_seconds=3.0))))
        calibrate = ctx.needs_control(gui.add_button("Guided calibration"))
        progress = gui.add_progress_bar(0.0, visible=False)
        result = gui.add_markdown("")

        def run_calibration() -> None:
            progress.visible = True
            progress.value = 0.0

            def report(fraction: float, message: str) -> None:
                progress.value = 100.0 * max(0.0, min(1.0, fraction))
                result.content = f"calibrating: {message}"

            try:
                outcome = api.calibrate(report)
            finally:
                progress.visible = False
            result.content = _calibration_markdown(outcome)

        calibrate.on_click(ctx.confirm_motion("guided calibration", lambda: motion_preview(api, "calibrate"), run_calibration))
