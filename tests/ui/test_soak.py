"""Soak (make soak): `appliance serve` on the emulator for SOAK_MINUTES (default 30) with
two browsers connected, the one in control running planing strokes through the panel and entering
their chips weights, the other watching. At the end Ctrl-C (SIGINT to the process group): the
browsers are told the appliance stopped, the log has no traceback, and the appliance process's
memory stayed flat. Prints SOAK lines with the figures (resident memory per minute, strokes run).
"""
import os
import random
import re
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest


from tests.support import browser
from tests.support.browser import click, confirm_motion, open_panel, open_tab, take_control, wait_for_button, wait_until
from tests.support.browser_extra import checkbox
from tests.support.browser import ARTIFACTS
from tests.support.real_appliance import serve_process
from tests.support.panel_pages import field, fill_text, press, wait_text

SOAK_MINUTES = float(os.environ.get("SOAK_MINUTES", "30"))
# Lockstep by default: on a shared 2-core machine under load the real-time link loses measurements
# for 0.1 s every few seconds, which ends teach mode and aborts strokes (told and flagged, but then
# the soak runs no strokes). SOAK_REALTIME=1 soaks the real-time emulator.
REALTIME = os.environ.get("SOAK_REALTIME", "") == "1"
SAMPLE_S = 15.0
PAGE_LOAD_MS = 600_000
MAX_GROWTH_MB = 30.0  # resident memory of the appliance process, second half of the soak, fitted line


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` (MiB), 0 when it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0.0
    found = re.search(r"VmRSS:\s+(\d+) kB", text)
    return int(found.group(1)) / 1024.0 if found else 0.0


def pss_mb(pid: int) -> float:
    """Proportional set size of process ``pid`` (MiB: its shared pages divided among their users,
    so a process tree's figures add up), 0 when it is gone."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return 0.0
    found = re.search(r"^Pss:\s+(\d+) kB", text, re.MULTILINE)
    return int(found.group(1)) / 1024.0 if found else 0.0


def browser_mb() -> float:
    """The headless Chromium of this test run (every chromium process below this pytest), PSS MiB."""
    total = 0.0
    for pid in descendants(os.getpid()):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"chromium" in cmdline.split(b"\0")[0]:
            total += pss_mb(pid)
    return total


def _stat_fields(pid: int) -> list[str] | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``, oldest first (by start time)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        fields = _stat_fields(int(stat.parent.name))
        if fields is not None:
            parents[int(stat.parent.name)] = (int(fields[1]), int(fields[19]))  # ppid, start time (ticks)
    below, frontier = [], [pid]
    while frontier:
        frontier = [p for p, (ppid, _t) in parents.items() if ppid in frontier]
        below += frontier
    return sorted(below, key=lambda p: parents[p][1])


def role(pid: int, order: int) -> str:
    """A short name for a process of the appliance: multiprocessing's spawned children all run
    spawn_main, so they are named by start order (Appliance.start starts the emulator, then the link)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
    except OSError:
        return f"pid {pid}"
    if "resource_tracker" in cmdline:
        return "resource tracker"
    if "spawn_main" in cmdline:
        return {0: "emulator", 1: "fri-link"}.get(order, f"child {order}")
    return cmdline.split()[0].rsplit("/", 1)[-1] if cmdline.strip() else f"pid {pid}"


class MemoryLog(threading.Thread):
    """Resident memory of the appliance process and each of its descendants every SAMPLE_S."""

    def __init__(self, pid: int):
        super().__init__(daemon=True, name="soak-memory")
        self.pid = pid
        self.samples: list[tuple[float, float, float, float]] = []  # (s, main, all descendants, browser) MiB
        self.per_process: dict[str, list[tuple[float, float]]] = {}  # role -> (s since start, MiB)
        self.stop = threading.Event()
        self.t0 = time.monotonic()

    def sample(self) -> None:
        now = time.monotonic() - self.t0
        main = rss_mb(self.pid)
        self.per_process.setdefault("appliance serve", []).append((now, main))
        kids, spawned = 0.0, 0
        for pid in descendants(self.pid):
            name = role(pid, spawned)
            spawned += name in ("emulator", "fri-link") or name.startswith("child ")
            mb = rss_mb(pid)
            kids += mb
            self.per_process.setdefault(f"{name} ({pid})", []).append((now, mb))
        self.samples.append((now, main, kids, browser_mb()))

    def run(self) -> None:
        self.sample()
        while not self.stop.wait(SAMPLE_S):
            self.sample()


def close_toasts(page) -> None:
    for close in page.locator(".mantine-Notification-closeButton").all():
        close.dispatch_event("click")
    wait_until(lambda: page.locator(".mantine-Notification-closeButton").count() == 0, 30.0)


def run_one_stroke(owner, number: int, grams: float) -> bool:
    """Run stroke ``number`` from the panel and enter its weight; False when the stroke was refused."""
    close_toasts(owner)  # a refusal shown from here on is this stroke's
    press(owner, "Run next stroke")
    confirm_motion(owner)
    dialog = owner.get_by_text(f"Chips weight of stroke {number}")
    refused = owner.get_by_text("Refused")
    assert wait_until(lambda: dialog.count() > 0 or refused.count() > 0, 300.0), f"stroke {number} never ended"
    if dialog.count() == 0:
        return False
    fill_text(owner, "Chips (g)", f"{grams:.2f}")
    press(owner, "Save weight")
    wait_text(owner, f"{number} of 70 strokes weighed", 120_000)
    return True


@pytest.mark.slow
def test_soak_two_browsers_strokes_for_half_an_hour(tmp_path, browser_context_factory, monkeypatch):
    # Every page step may wait minutes on a loaded 2-core machine (the soak measures memory, not speed).
    monkeypatch.setattr(browser, "LOAD_TIMEOUT_MS", PAGE_LOAD_MS)
    proc, log, url = serve_process(tmp_path, lockstep=not REALTIME)
    memory = MemoryLog(proc.pid)
    strokes = refused = sessions = pages_open_at = 0
    owner = None
    try:
        memory.start()
        # One page after the other, each given minutes: a page's first load waits for the software
        # renderer that the other page's draws share (a minute or more on a loaded 2-core machine).
        owner = open_panel(browser_context_factory, url, PAGE_LOAD_MS)
        wait_for_button(owner, "Take control", PAGE_LOAD_MS)
        take_control(owner)
        watcher = open_panel(browser_context_factory, url, PAGE_LOAD_MS)
        wait_for_button(watcher, "Request control", PAGE_LOAD_MS)
        memory.sample()  # both pages loaded: the browser's starting figure
        pages_open_at = len(memory.samples) - 1
        open_tab(owner, "Demonstrations")
        fill_text(owner, "Name", "soak demonstration")
        press(owner, "Run scripted demonstrator")
        confirm_motion(owner)
        wait_text(owner, "saved episode", 180_000)
        deadline = time.monotonic() + 60.0 * SOAK_MINUTES
        rng = random.Random(0)
        open_tab(owner, "Improve")
        open_tab(watcher, "Improve")
        while time.monotonic() < deadline:
            # the dropdown shows the newest demonstration: the one just recorded, flagged too (a busy host's
            # link losses end teach mode, which flags it)
            if not checkbox(owner, "Include flagged").is_checked():
                click(owner.get_by_text("Include flagged", exact=True))
            assert wait_until(lambda: "soak demonstration" in field(owner, "Demonstration").input_value(), 120.0)
            press(owner, "Start session")
            wait_text(owner, "0 of 70 strokes weighed", 300_000)
            sessions += 1
            number = 1
            while number <= 70 and time.monotonic() < deadline:
                if run_one_stroke(owner, number, rng.uniform(0.6, 1.2)):
                    strokes += 1
                    number += 1
                    if number % 10 == 0:
                        wait_text(watcher, f"{number - 1} of 70 strokes weighed", 60_000)  # the watcher follows
                else:
                    refused += 1
        owner.screenshot(path=str(ARTIFACTS / "soak_owner_end.png"))
        watcher.screenshot(path=str(ARTIFACTS / "soak_watcher_end.png"))
        memory.stop.set()
        os.killpg(proc.pid, signal.SIGINT)
        wait_text(watcher, "The appliance stopped at", 30_000)
        proc.wait(timeout=60)
    except Exception:
        if owner is not None:
            owner.screenshot(path=str(ARTIFACTS / "soak_failed.png"))
        raise
    finally:
        memory.stop.set()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    output = log.read_text()
    samples = np.array(memory.samples)
    minutes = samples[:, 0] / 60.0
    main, kids, chromium = samples[:, 1], samples[:, 2], samples[:, 3]
    half = minutes >= minutes[-1] / 2
    slope_mb_per_min = float(np.polyfit(minutes[half], main[half], 1)[0]) if half.sum() >= 3 else float("nan")
    print(f"SOAK minutes {minutes[-1]:.1f} strokes {strokes} refused {refused} sessions {sessions}")
    print(f"SOAK appliance_rss_mb first {main[0]:.1f} max {main.max():.1f} last {main[-1]:.1f} "
          f"second_half_slope {slope_mb_per_min:.3f} MB/min")
    print(f"SOAK children_rss_mb first {kids[0]:.1f} max {kids.max():.1f} last {kids[-1]:.1f}")
    print(f"SOAK browser_pss_mb pages_loaded {chromium[pages_open_at]:.1f} max {chromium.max():.1f} "
          f"last {chromium[-1]:.1f}")
    for name, series in memory.per_process.items():
        mb = [m for _t, m in series]
        print(f"SOAK process {name.replace(' ', '_')} rss_mb start {mb[0]:.1f} end {mb[-1]:.1f} max {max(mb):.1f} "
              f"samples {len(mb)}")
    print("SOAK rss_per_minute_mb " + " ".join(f"{m:.0f}:{r:.0f}" for m, r in zip(minutes[::4], main[::4])))
    (ARTIFACTS / "soak_memory.csv").write_text(
        "t_s,appliance_rss_mb,children_rss_mb,browser_pss_mb\n"
        + "\n".join(f"{t:.0f},{a:.1f},{c:.1f},{b:.1f}" for t, a, c, b in samples))
    assert proc.returncode == 0, output[-3000:]
    assert "stopped cleanly" in output
    assert "Traceback" not in output, output[-5000:]
    assert strokes >= 3, (strokes, refused)
    assert slope_mb_per_min * (minutes[-1] / 2) < MAX_GROWTH_MB, (slope_mb_per_min, main.tolist())
