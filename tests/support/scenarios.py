"""Browser scenarios against the real appliance on the real-time emulator (make soak:
tests/ui/test_browser_appliance.py); the default suite's browser tests of every user job run on the
lockstep emulator (tests/ui/test_browser_jobs.py)."""
from __future__ import annotations

import time

import numpy as np

from tests.support.browser import (
    button,
    confirm_motion,
    fill_number,
    open_panel,
    open_tab,
    take_control,
    wait_for_button,
    wait_until,
)
from tests.support.panel_pages import choose

MOVING = ("teach", "execute")


def record_scripted_demo(page, board: str = "A", timeout_ms: int = 60_000) -> None:
    open_tab(page, "Demonstrations")
    choose(page, "Board", board)
    button(page, "Run scripted demonstrator").click()
    confirm_motion(page)
    page.get_by_text("saved episode").first.wait_for(timeout=timeout_ms)


def scripted_demo_is_recorded(context, url: str, api, artifacts, prefix: str) -> None:
    before = {e.episode_id for e in api.episodes("demonstration")}
    page = open_panel(context, url)
    try:
        take_control(page)
        record_scripted_demo(page)
        new = [e for e in api.episodes("demonstration") if e.episode_id not in before]
        assert len(new) == 1, new
        assert new[0].duration_s > 0.5 and new[0].peak_force_n > 1.0 and new[0].board == "A"
        page.get_by_role("cell", name=new[0].name, exact=True).first.wait_for(timeout=5_000)
        for tab in ("Robot", "Demonstrations", "Improve", "Datasets"):
            open_tab(page, tab)
            time.sleep(0.7)
            page.screenshot(path=str(artifacts / f"{prefix}_tab_{tab.lower()}.png"))
    finally:
        page.close()


def first_strokes_with_chip_weights(context, url: str, api, artifacts, prefix: str, grams=(0.83, 0.91)) -> None:
    page = open_panel(context, url)
    try:
        take_control(page)
        record_scripted_demo(page)
        open_tab(page, "Improve")
        button(page, "Start session").click()
        page.get_by_text("strokes weighed").first.wait_for(timeout=20_000)
        session_id = api.improvement_sessions()[0].session_id
        for stroke, g in enumerate(grams, start=1):
            button(page, "Run next stroke").click()
            confirm_motion(page)
            page.get_by_text(f"Chips weight of stroke {stroke}").wait_for(timeout=60_000)
            fill_number(page, "Chips (g)", 900)  # out of range: refused in the dialog
            button(page, "Save weight").click()
            page.get_by_text("Not saved:").wait_for(timeout=10_000)
            fill_number(page, "Chips (g)", g)
            button(page, "Save weight").click()
            page.get_by_text(f"{stroke} of ").first.wait_for(timeout=10_000)
            wait_until(lambda: len(api.resume_improvement(session_id).weights()) == stroke, 10.0)
        page.screenshot(path=str(artifacts / f"{prefix}_improve_after_strokes.png"))
        stored = api.resume_improvement(session_id).weights()
        assert [(e.stroke_index, e.grams) for e in stored] == [(i, g) for i, g in enumerate(grams)]
    finally:
        page.close()


def second_client_cannot_start_motion(context, url: str, api, motion_calls) -> None:
    owner = open_panel(context, url)
    watcher = open_panel(context, url)
    try:
        take_control(owner)
        watcher.bring_to_front()
        mode_before = api.link_status().mode
        episodes_before = len(api.episodes())
        wait_for_button(watcher, "Request control")
        assert button(watcher, "Take control").is_hidden()
        open_tab(watcher, "Demonstrations")
        assert button(watcher, "Run scripted demonstrator").is_disabled()
        open_tab(watcher, "Robot")
        for name in ("Hold", "Teach", "Guided calibration", "Reset e-stop"):
            assert button(watcher, name).is_disabled(), name
        button(watcher, "Teach").click(force=True)  # a click on the disabled button goes nowhere
        time.sleep(0.5)
        assert api.link_status().mode == mode_before and len(api.episodes()) == episodes_before
        assert motion_calls() == 0
    finally:
        owner.close()
        watcher.close()


def closing_controller_mid_motion_holds(context, url: str, api, panel, motion: str = "demonstrator") -> None:
    """Start a motion (the scripted demonstrator, or teach mode), close the page, expect hold."""
    page = open_panel(context, url)
    take_control(page)
    if motion == "demonstrator":
        open_tab(page, "Demonstrations")
        button(page, "Run scripted demonstrator").click()
    else:
        open_tab(page, "Robot")
        button(page, "Teach").click()
    confirm_motion(page)
    assert wait_until(lambda: api.link_status().mode in MOVING, 20.0), api.link_status().mode
    page.close()
    assert wait_until(lambda: api.link_status().mode == "hold", 10.0), api.link_status().mode
    assert panel.held_on_disconnect == 1 and panel.arbiter.owner is None


_CLICK_UNTIL_TEXT_JS = """([label, text]) => new Promise((resolve, reject) => {
  const button = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === label);
  if (!button) { reject(new Error('no button ' + label)); return; }
  const seen = () => [...document.querySelectorAll('h2, .mantine-Modal-title')].some(e => e.textContent.includes(text));
  const t0 = performance.now();
  const observer = new MutationObserver(() => {
    if (seen()) { observer.disconnect(); resolve(performance.now() - t0); }
  });
  observer.observe(document.body, {childList: true, subtree: true, characterData: true});
  button.click();
  setTimeout(() => { observer.disconnect(); reject(new Error('no answer within 5 s')); }, 5000);
})"""


def button_latencies_ms(page, clicks: int) -> np.ndarray:
    """Click 'Hold' and time, inside the page, until its confirmation modal is in the DOM; cancel; repeat.

    The clock runs in the browser (performance.now from the click event to the
    DOM change), so Playwright's own overhead is not counted."""
    open_tab(page, "Robot")
    out = []
    for _ in range(clicks):
        out.append(page.evaluate(_CLICK_UNTIL_TEXT_JS, ["Hold", "Confirm: hold mode"]))
        button(page, "Cancel").click()
        page.get_by_text("Confirm: hold mode").wait_for(state="hidden", timeout=5_000)
    return np.array(out)


def panel_stays_responsive(context, url: str, api, clicks: int = 15) -> np.ndarray:
    """Buttons answer within 200 ms (p99), and clicking adds no link deadline misses.

    A shared machine (a VM losing its cores to the hypervisor for milliseconds)
    makes any 1 kHz loop miss now and then, panel or not; so the misses while
    clicking are compared with those of an equally long window right after,
    panel open, nobody clicking (bench/bench_robot_path.py measures the host's
    own rate with a bare timer loop)."""
    page = open_panel(context, url)
    try:
        take_control(page)
        misses_before, t0 = api.link_status().deadline_misses, time.monotonic()
        latencies = button_latencies_ms(page, clicks)
        misses_clicking, window_s = api.link_status().deadline_misses - misses_before, time.monotonic() - t0
        idle_before = api.link_status().deadline_misses
        time.sleep(window_s)
        misses_idle = api.link_status().deadline_misses - idle_before
        assert misses_clicking <= 2 * misses_idle + 3, (misses_clicking, misses_idle)
        assert np.percentile(latencies, 99) < 200.0, latencies
        return latencies
    finally:
        page.close()
