"""Panel responsiveness while the link runs at 1 kHz (real Appliance on the emulator).

Measures, in headless Chromium, the time from a button click to its visible
answer (the confirmation modal in the DOM, timed inside the page), the live
scene's update rate, and the link's deadline misses during the clicks
against an idle window of the same length without browser activity
(baseline). Prints BENCH lines. Falls back to nothing: it needs the real
appliance and /usr/bin/chromium.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "ui"))

from browser import open_panel, take_control  # noqa: E402
from conftest import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from real_appliance import start_appliance  # noqa: E402
from scenarios import button_latencies_ms  # noqa: E402

from ui.panel import Panel  # noqa: E402

CLICKS = 20


def main() -> int:
    from playwright.sync_api import sync_playwright

    data_dir = Path(tempfile.mkdtemp(prefix="bench-panel-"))
    app = start_appliance(data_dir)
    panel = Panel(app, port=0, data_dir=data_dir, print_fn=lambda *_a: None).start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            page = open_panel(browser.new_context(viewport={"width": 1400, "height": 900}), panel.url)
            print("bench_panel: panel loaded", file=sys.stderr, flush=True)
            take_control(page)
            print("bench_panel: control taken, clicking", file=sys.stderr, flush=True)
            time.sleep(2.0)
            s0, u0, t0 = app.link_status(), panel.updater.scene_updates, time.monotonic()
            latencies = button_latencies_ms(page, CLICKS)
            s1, u1, t1 = app.link_status(), panel.updater.scene_updates, time.monotonic()
            page.close()
            browser.close()
        time.sleep(1.0)
        b0 = app.link_status()
        time.sleep(t1 - t0)
        b1 = app.link_status()
    finally:
        panel.stop()
        app.stop()
    rate = (s1.cycles - s0.cycles) / (t1 - t0)
    print(f"BENCH panel_button_latency_p50 {np.percentile(latencies, 50):.1f} ms")
    print(f"BENCH panel_button_latency_p99 {np.percentile(latencies, 99):.1f} ms")
    print(f"BENCH panel_button_latency_max {latencies.max():.1f} ms")
    print(f"BENCH panel_scene_update_rate {(u1 - u0) / (t1 - t0):.1f} Hz")
    print(f"BENCH panel_link_cycle_rate {rate:.0f} Hz")
    print(f"BENCH panel_link_deadline_misses_during_clicks {s1.deadline_misses - s0.deadline_misses} count")
    print(f"BENCH panel_link_deadline_misses_idle_baseline {b1.deadline_misses - b0.deadline_misses} count")
    print(f"BENCH panel_measure_window {t1 - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
