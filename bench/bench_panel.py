"""Panel responsiveness while the link runs at 1 kHz and the recorder writes (real Appliance on the emulator).

Measures, in headless Chromium, the time from a button click to its visible
answer (the confirmation modal in the DOM, timed inside the page), the live
scene's update rate, and the link's deadline misses during the clicks (a
demonstration is being recorded meanwhile) against an idle window of the
same length without browser activity (baseline). Two placements in one run:

* shared: browser, appliance, emulator and link on every core, as when the
  browser runs on the appliance PC itself (here: software WebGL);
* niced: the same, with the browser at nice 10, so the appliance's
  processes come first (a kiosk browser on the appliance PC, set up so).

(Pinning the browser to one core of two, as if it ran on another machine,
is not measurable here: software-WebGL Chromium on one core does not
complete a click within 60 s.)

Prints BENCH lines per placement. Needs the real appliance and /usr/bin/chromium.

    .venv/bin/python bench/bench_panel.py [--clicks 20] [--placement shared niced]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the repository root: tests.support

from tests.support.browser import CHROMIUM, CHROMIUM_ARGS, open_panel, take_control  # noqa: E402
from tests.support.real_appliance import start_appliance  # noqa: E402
from tests.support.scenarios import button_latencies_ms  # noqa: E402

from ui.panel import Panel  # noqa: E402

def measure(placement: str, clicks: int) -> dict:
    """One appliance + one browser, placed as ``placement`` says; the figures of the click window and the idle one."""
    from playwright.sync_api import sync_playwright

    data_dir = Path(tempfile.mkdtemp(prefix="bench-panel-"))
    with sync_playwright() as pw:
        app = start_appliance(data_dir)
        panel = Panel(app, port=0, data_dir=data_dir, print_fn=lambda *_a: None).start()
        try:
            executable = CHROMIUM
            if placement == "niced":
                executable = data_dir / "chromium-niced"
                executable.write_text(f'#!/bin/sh\nexec nice -n 10 {CHROMIUM} "$@"\n')
                executable.chmod(0o755)
            browser = pw.chromium.launch(executable_path=str(executable), args=CHROMIUM_ARGS, headless=True)
            page = open_panel(browser.new_context(viewport={"width": 1400, "height": 900}), panel.url)
            take_control(page)
            print(f"bench_panel [{placement}]: control taken, recording and clicking", file=sys.stderr, flush=True)
            app.start_recording("bench panel", "planing", "A")
            time.sleep(2.0)
            s0, u0, t0 = app.link_status(), panel.updater.scene_updates, time.monotonic()
            latencies = button_latencies_ms(page, clicks)
            s1, u1, t1 = app.link_status(), panel.updater.scene_updates, time.monotonic()
            page.close()
            browser.close()
            time.sleep(1.0)
            b0 = app.link_status()
            time.sleep(t1 - t0)
            b1 = app.link_status()
            info = app.stop_recording()
        finally:
            panel.stop()
            app.stop()
    return {
        "latencies": latencies,
        "scene_hz": (u1 - u0) / (t1 - t0),
        "link_hz": (s1.cycles - s0.cycles) / (t1 - t0),
        "misses_clicks": s1.deadline_misses - s0.deadline_misses,
        "misses_idle": b1.deadline_misses - b0.deadline_misses,
        "window_s": t1 - t0,
        "recorded_s": info.duration_s,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clicks", type=int, default=20)
    parser.add_argument("--placement", nargs="+", choices=("shared", "niced"), default=["shared", "niced"])
    args = parser.parse_args()
    print(f"# {len(os.sched_getaffinity(0))} cores; load average {os.getloadavg()[0]:.2f}")
    for placement in args.placement:
        r = measure(placement, args.clicks)
        lat = r["latencies"]
        print(f"BENCH panel_{placement}_button_latency_p50 {np.percentile(lat, 50):.1f} ms")
        print(f"BENCH panel_{placement}_button_latency_p99 {np.percentile(lat, 99):.1f} ms")
        print(f"BENCH panel_{placement}_button_latency_max {lat.max():.1f} ms")
        print(f"BENCH panel_{placement}_scene_update_rate {r['scene_hz']:.1f} Hz")
        print(f"BENCH panel_{placement}_link_cycle_rate {r['link_hz']:.0f} Hz")
        print(f"BENCH panel_{placement}_link_deadline_misses_during_clicks {r['misses_clicks']} count")
        print(f"BENCH panel_{placement}_link_deadline_misses_idle_baseline {r['misses_idle']} count")
        print(f"BENCH panel_{placement}_measure_window {r['window_s']:.1f} s (recording {r['recorded_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
