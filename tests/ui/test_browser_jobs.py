"""Every user job from the panel, in real headless Chromium, against the REAL appliance
(appliance.service.Appliance on the lockstep emulator: real FRI datagrams, real CAN frames over
socketcand, the real store and recorder). One appliance, one panel and two pages for the module
(the browser in control, and a watcher from the session on): a page's first load waits for the
software renderer the other page's draws share, a minute or more on a loaded 2-core machine. The
tests run in file order and build on each other (a demonstration, then a session on it, ...).
Screenshots go to test-artifacts/ui/jobs_*.png.
"""
import csv
import dataclasses
import io
import re
import time
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

# Minutes of browser work (about 3 minutes of one worker on a 4 ms cycle): started first (early) in make test.
pytestmark = pytest.mark.early

from tests.support.browser import (
    button,
    click,
    confirm_motion,
    open_panel,
    open_tab,
    sign_in,
    take_control,
    wait_for_button,
    wait_until,
)
from tests.support.browser_extra import (
    aim_camera,
    checkbox,
    download_via,
    press_drag,
    scene_pixels,
    screenshot_on_failure,
)
from tests.support.browser import ARTIFACTS
from tests.support.panel_pages import (
    choose,
    disabled,
    event_log_text,
    field,
    fill_text,
    press,
    red_columns,
    red_extent,
    wait_enabled,
    wait_text,
)
from tests.support.origin_probe import PROBE_JS, foreign_site
from tests.support.real_appliance import appliance_config, bring_up

from appliance.service import Appliance
from recorder.export.common import load_for_export
from ui.access import POLICY_VIOLATION, TOKEN_FILE
from ui.panel import Panel

MOTION_BUTTONS = ("Hold", "Teach", "Monitor", "Guided calibration")
WINDOW_S = 10.0


def shot(page, name: str) -> None:
    page.screenshot(path=str(ARTIFACTS / f"jobs_{name}.png"))


PAGE_LOAD_MS = 600_000
# Viser's own development setting: the 3D view drawn at half the CSS resolution (a quarter of the
# pixels). Its software renderer otherwise takes most of a core while the arm moves, and every DOM
# action and mouse event waits for its frames.
LOW_DPR = "?fixedDpr=0.5"


# The guided calibration with its fewest orientations (the start and three on the cone) and a
# 5 cm lift: still a fit that passes the quality limits and is saved, in half the robot time.
CALIBRATION = {"poses": 3, "lift_m": 0.05}


@pytest.fixture(scope="module")
def rig(tmp_path_factory, browser_context_factory):
    """The module's appliance, panel and pages. The panel is up, and the controlling browser
    connected to it, BEFORE the appliance starts: the first test checks that client's live plots
    once samples come."""
    data_dir = tmp_path_factory.mktemp("appliance")
    config = appliance_config()
    for key, value in CALIBRATION.items():
        setattr(config.calibration, key, value)
    # The arm at its real speed (paced), on a 4 ms FRI cycle (a rate FRI offers, 1-100 ms): the
    # panel's jobs do not depend on the rate, and the emulator, the link and the recordings then
    # take a quarter of the CPU of 1 kHz, which the browser's software rendering needs on 2 cores
    # (the module took 320 s at 1 kHz, 163 s at 4 ms). The 1 kHz path: tests/appliance/. The
    # per-cycle steps scaled with the cycle, so the arm may move as fast as at 1 kHz (the default
    # 0.5 mm per 4 ms cycle allows 0.125 m/s: tests/appliance/test_slow_cycle_motion.py).
    config.emulator.paced = True
    config.robot.cycle_ms = 4.0
    config.limits = dataclasses.replace(config.limits, max_step_m=4 * config.limits.max_step_m,
                                        max_step_rad=4 * config.limits.max_step_rad)
    app = Appliance(config.validate(), data_dir, lockstep=True)
    # 15 Hz scene updates (the panel's default is 30): less for the software-rendered 3D views of
    # several browsers on a shared 2-core machine to draw.
    panel = Panel(app, port=0, data_dir=data_dir, print_fn=lambda *_a: None, scene_hz=15.0).start()
    owner = open_panel(browser_context_factory, panel.url + LOW_DPR, PAGE_LOAD_MS)
    wait_text(owner, "NO DATA", PAGE_LOAD_MS)
    rig = {"app": app, "panel": panel, "owner": owner, "watcher": None, "context": browser_context_factory,
           "data_dir": data_dir}
    try:
        yield rig
    finally:
        for page in browser_context_factory.pages:
            page.close()
        panel.stop()
        app.stop()


@pytest.fixture(autouse=True)
def screenshots_of_a_failure(request):
    """Every open page's screen when a test failed (test-artifacts/ui/jobs_FAILED_<test>_<page>.png)."""
    failed_before = request.session.testsfailed
    yield
    rig = (getattr(request.node, "funcargs", None) or {}).get("rig")
    if rig is None or request.session.testsfailed == failed_before:
        return
    for role in ("owner", "watcher"):
        page = rig.get(role)
        if page is not None and not page.is_closed():
            try:
                page.screenshot(path=str(ARTIFACTS / f"jobs_FAILED_{request.node.name}_{role}.png"), timeout=60_000)
            except Exception:  # noqa: BLE001 - a screenshot must not hide the failure itself
                pass


@pytest.fixture
def app(rig):
    """The module's appliance, started (the first test starts it) and not e-stopped."""
    a = rig["app"]
    if a.client is None:
        bring_up(a)
    if a.link_status().mode == "stopped":
        a.reset()
    a.wait_connected(60.0)  # a test that cut the link may have ended before it came back
    return a


def logged(page, text: str, timeout_s: float = 60.0) -> bool:
    """``text`` appears in the page's event log (the appliance's events reach every browser a moment later)."""
    return wait_until(lambda: text in event_log_text(page), timeout_s)


def has_control(page) -> bool:
    return button(page, "Release control").count() > 0 and button(page, "Release control").first.is_visible()


def owner_page(rig):
    """The module's controlling browser, in control (the panel keeps one controller at a time)."""
    page = rig["owner"]
    if not has_control(page):
        watcher = rig["watcher"]
        if watcher is not None and has_control(watcher):
            press(watcher, "Release control")
            wait_for_button(watcher, "Take control")
        wait_for_button(page, "Take control", PAGE_LOAD_MS)
        take_control(page)
    return page


def watcher_page(rig):
    """The module's second browser (opened once, without control)."""
    if rig["watcher"] is None:
        rig["watcher"] = open_panel(rig["context"], rig["panel"].url + LOW_DPR, PAGE_LOAD_MS)
        wait_for_button(rig["watcher"], "Request control", PAGE_LOAD_MS)
    return rig["watcher"]


# --- live views -----------------------------------------------------------------------------


def test_live_plots_of_a_client_connected_before_the_first_sample_roll_and_show_gaps(rig):
    page, app = rig["owner"], rig["app"]
    assert red_extent(red_columns(page, "Normal force (N)")) is None  # no sample yet: nothing drawn
    bring_up(app)

    def extent():
        return red_extent(red_columns(page, "Normal force (N)"))

    def seconds_drawn() -> bool:  # a block of samples at least a fifth of the 10 s window wide
        now = extent()
        return now is not None and now[1] - now[0] > 0.2

    assert wait_until(seconds_drawn, 120.0), ("nothing drawn", extent())
    # Cut the link (every FRI datagram dropped): in the plot of the browser that was there before
    # the first sample, the samples so far are a block that rolls to the left, with a gap (no
    # points, not zeros) growing on its right while no measurement comes.
    control = app.emulator_control()
    before = extent()
    control.set_fault("both", loss_pct=100.0)
    try:
        def rolled_left() -> bool:
            # the block's right edge moved left (no points at the right end now), and the samples
            # before the cut are still drawn, not dropped (they leave the window 10 s after the cut)
            now = extent()
            return now is not None and now[1] < min(0.8, before[1] - 0.15)

        assert wait_until(rolled_left, 60.0), (before, extent())
        shot(page, "plots_rolling_gap")
    finally:
        control.set_fault("both", loss_pct=0.0)
    assert wait_until(lambda: "the link to the robot is lost" in event_log_text(page), 60.0), event_log_text(page)
    wait_text(page, "the link to the robot was lost for", 120_000)

    def drawn_again() -> bool:  # samples again at the right end
        now = extent()
        return now is not None and now[1] > 0.9

    assert wait_until(drawn_again, 60.0), extent()
    shot(page, "plots_after_gap")


# --- demonstrations -------------------------------------------------------------------------


def test_scripted_demonstration_is_recorded_under_its_name_replayed_as_a_replay(rig, app):
    page = owner_page(rig)
    open_tab(page, "Demonstrations")
    fill_text(page, "Name", "first pass")
    choose(page, "Board", "B")
    press(page, "Run scripted demonstrator")
    wait_text(page, "trajectory length", 120_000)
    preview = page.locator(".mantine-Modal-body").first.inner_text()
    assert "not known" not in preview and "board B" in preview and " s" in preview, preview
    confirm_motion(page)
    wait_text(page, "scripted demonstrator:", 120_000)  # its progress, phase by phase
    wait_text(page, "saved episode", 120_000)
    new = [e for e in app.episodes("demonstration") if e.name == "first pass"]
    assert len(new) == 1 and new[0].board == "B" and not new[0].flags, new
    assert new[0].duration_s > 0.5 and new[0].peak_force_n > 1.0
    page.get_by_role("cell", name="first pass", exact=True).first.wait_for(timeout=120_000)
    shot(page, "demonstration_saved")

    press(page, "Replay in 3D")
    wait_text(page, f"REPLAY of episode {new[0].episode_id}", 120_000)  # labelled as a replay while it runs
    shot(page, "replay")
    press(page, "Stop replay")
    assert wait_until(lambda: page.get_by_text("REPLAY of episode").count() == 0, 60.0)  # live again
    assert logged(page, "saved episode")


HAND_OFFSET_M = (0.0, -0.6, 0.2)


# Every mouse event on the 3D view waits for the software renderer's frames (drawn at half
# resolution, LOW_DPR): three mouse moves, about 20 s in all beside another worker.
def test_a_demonstration_recorded_by_dragging_the_hand_moves_the_arm(rig, app):
    page = owner_page(rig)
    panel = rig["panel"]
    try:
        open_tab(page, "Robot")
        press(page, "Teach")
        wait_text(page, "as long as you guide it", 120_000)  # the preview says what depends on the operator
        confirm_motion(page)
        assert wait_until(lambda: app.link_status().mode == "teach", 60.0)
        open_tab(page, "Demonstrations")
        fill_text(page, "Name", "by hand")
        click(page.get_by_text("Teach with the hand (emulator)", exact=True))
        client_id = panel.arbiter.owner
        client = panel.server.get_clients()[client_id]
        gizmo = client.scene.get_handle_by_name("/hand")
        assert wait_until(lambda: gizmo.visible, 60.0)
        press(page, "Start recording")
        wait_text(page, "recording episode", 120_000)
        # the Record folder's line (the event log says "recording episode N" too, for every recording)
        episode_id = int(page.get_by_text("● recording episode").first.inner_text().split()[-1])
        start_tcp = app.live_state().tcp_pose[:3, 3].copy()
        with screenshot_on_failure(page, ARTIFACTS / "jobs_hand_drag_failed.png"):
            centre = np.asarray(gizmo.position, dtype=float).copy()
            aimed_at = client.camera.update_timestamp
            pose = aim_camera(client, centre, HAND_OFFSET_M)
            assert wait_until(lambda: client.camera.update_timestamp > aimed_at, 60.0), "the camera was not moved"
            press_drag(page, scene_pixels(page, pose, centre + 0.08 * np.eye(3)[0]),
                       scene_pixels(page, pose, centre + 0.12 * np.eye(3)[0]))
            moved = wait_until(lambda: np.linalg.norm(app.live_state().tcp_pose[:3, 3] - start_tcp) > 0.01, 40.0)
            page.mouse.up()
            assert moved, "the arm did not follow the dragged hand"
        press(page, "Stop recording")
        wait_text(page, f"saved episode {episode_id} (", 120_000)  # not the log line of an earlier one
        info = app.episode_info(episode_id)
        assert not info.flags, info.flags  # the arm stayed in teach mode throughout
        arrays = app.episode_arrays(info.episode_id)
        path = np.ptp(arrays.position_m, axis=0)
        assert np.linalg.norm(path) > 0.01, path
        shot(page, "hand_recorded")
        app.set_mode("hold")  # leaving teach mode puts the hand away: unticked, its gizmo gone
        assert wait_until(lambda: not gizmo.visible, 60.0), "the hand stayed after teach mode ended"
        assert wait_until(lambda: not checkbox(page, "Teach with the hand (emulator)").is_checked(), 60.0)
    finally:
        app.set_mode("hold")


def test_a_recording_that_is_not_in_teach_mode_is_flagged_at_once_left_out_of_defaults_and_deleted(rig, app):
    page = owner_page(rig)
    try:
        open_tab(page, "Demonstrations")
        fill_text(page, "Name", "still arm")
        press(page, "Start recording")
        wait_text(page, "recorded while the arm was in hold mode", 120_000)  # told at once, not at the end
        recorded_from = app.live_state().t_s
        assert wait_until(lambda: app.live_state().t_s > recorded_from + 0.3, 60.0)  # 0.3 s of cycles recorded
        press(page, "Stop recording")
        # the saved line (case-sensitive: the event log already says "flagged" since the start)
        wait_text(page, re.compile(r"saved episode \d+ .*FLAGGED: "), 120_000)
        info = next(e for e in app.episodes("demonstration") if e.name == "still arm")
        assert info.flags and "hold mode" in info.flags[0]
        open_tab(page, "Datasets")
        label = f"{info.episode_id}: still arm (flagged)"
        wait_text(page, label, 120_000)
        assert not checkbox(page, label).is_checked()  # exported only when chosen
        open_tab(page, "Improve")
        assert page.get_by_role("option", name=f"{info.episode_id}: still arm (flagged)").count() == 0
        shot(page, "flagged")

        # A scripted demonstration stopped half-way (STOP pressed): kept, flagged, said at once.
        open_tab(page, "Demonstrations")
        fill_text(page, "Name", "interrupted")
        press(page, "Run scripted demonstrator")
        confirm_motion(page)
        # STOP at its first progress line: the whole demonstration lasts seconds in lockstep, and a
        # click waits for the browser (a later phase may be over before the click lands).
        wait_text(page, re.compile("scripted demonstrator:|the scripted demonstration failed"), 120_000)
        # A host that starves the lockstep emulator for a second loses the link: the arm holds and
        # the demonstration fails before its first progress line (said plainly, not waited out).
        line = page.get_by_text(re.compile("scripted demonstrator:|the scripted demonstration failed")).filter(visible=True).first.inner_text()
        assert "failed" not in line, f"the demonstration failed before it could be stopped: {line}"
        press(page, "STOP")
        wait_text(page, "the scripted demonstration failed", 120_000)
        failed = next(e for e in app.episodes("demonstration") if e.name == "interrupted")
        assert failed.flags, failed
        assert logged(page, "flagged")
        assert page.get_by_text("scripted demonstrator running").count() == 0
        shot(page, "failed_demonstration")

        # Deleted from the list (soft: the file stays), in every view and the event log.
        choose(page, "Episode", f"{failed.episode_id}: interrupted (flagged)")
        press(page, "Delete episode")
        press(page, "Delete")
        assert wait_until(lambda: all(e.episode_id != failed.episode_id for e in app.episodes()), 60.0)
        assert wait_until(lambda: page.get_by_role("cell", name="interrupted", exact=True).count() == 0, 60.0)
        assert Path(failed.path).exists()
        assert logged(page, f"deleted episode {failed.episode_id}")
    finally:
        if app.link_status().mode == "stopped":
            app.reset()


# --- the improvement session ---------------------------------------------------------------


def test_three_strokes_with_the_chip_dialog_a_watcher_an_estop_and_a_handover(rig, app):
    demo = next(e for e in app.episodes("demonstration") if e.name == "first pass")
    owner = owner_page(rig)
    watcher = watcher_page(rig)
    open_tab(owner, "Improve")
    open_tab(watcher, "Improve")
    choose(owner, "Demonstration", f"{demo.episode_id}: first pass")
    choose(owner, "Board", "B")
    press(owner, "Start session")
    wait_text(owner, "0 of 70 strokes weighed", 120_000)
    wait_text(watcher, "0 of 70 strokes weighed", 120_000)  # the watcher follows the session
    session_id = app.improvement_sessions()[0].session_id
    # read-only for the watcher (its hidden Robot tab's buttons are not in the page's accessibility tree)
    assert disabled(watcher, "Run next stroke") and disabled(watcher, "Start session")

    def run_stroke(number: int) -> None:
        press(owner, "Run next stroke")
        confirm_motion(owner)
        wait_text(watcher, f"stroke {number} running", 120_000)  # progress of the running stroke
        wait_text(owner, f"Chips weight of stroke {number}", 120_000)

    run_stroke(1)
    wait_text(watcher, "Chips weight of stroke 1", 120_000)
    assert field(watcher, "Chips (g)").is_disabled()  # read-only for the watcher
    assert watcher.get_by_role("button", name="Save weight").count() == 0
    assert field(owner, "Chips (g)").input_value() == ""  # starts empty, not 0
    # the stroke's force profile beside the entry: asserted in the next test (a known defect)
    rig["profile_shown"] = owner.get_by_text("measured normal force (N)").count() > 0
    shot(owner, "chip_dialog")
    shot(watcher, "chip_dialog_watcher")
    press(owner, "Save weight")
    wait_text(owner, "the field is empty", 120_000)
    fill_text(owner, "Chips (g)", "1.3")
    press(owner, "Save weight")
    wait_text(owner, "1 of 70 strokes weighed", 120_000)
    wait_text(watcher, "1 of 70 strokes weighed", 120_000)

    run_stroke(2)
    fill_text(owner, "Chips (g)", "14.5")
    press(owner, "Save weight")
    wait_text(owner, "14.5 g is 11x the median", 120_000)  # asks before saving a doubtful value
    press(owner, "Change the value")
    fill_text(owner, "Chips (g)", "1.2")
    press(owner, "Save weight")
    wait_text(owner, "2 of 70 strokes weighed", 120_000)

    press(owner, "Undo last entry")
    wait_text(owner, "Enter stroke 2's weight again", 120_000)
    fill_text(owner, "Chips (g)", "1.25")
    press(owner, "Save weight")
    wait_text(owner, "stroke 2 corrected: 1.20 g -> 1.25 g", 120_000)  # confirmed with old and new

    run_stroke(3)
    fill_text(owner, "Chips (g)", "1.4")
    press(owner, "Save weight")
    wait_text(owner, "3 of 70 strokes weighed", 120_000)
    click(owner.get_by_text("Correct an entry"))
    fill_text(owner, "Corrected chips (g)", "1.35")
    fill_text(owner, "Reason", "re-weighed")
    press(owner, "Save correction")
    wait_text(owner, "stroke 1 corrected: 1.30 g -> 1.35 g (re-weighed)", 120_000)
    stored = [(w.stroke_index, w.grams) for w in app.resume_improvement(session_id).weights()]
    assert stored == [(0, 1.35), (1, 1.25), (2, 1.4)], stored
    wait_text(watcher, "3 of 70 strokes weighed", 120_000)
    shot(owner, "after_three_strokes")

    # The watcher latches the e-stop: the controlling browser is told who, why and when,
    # and every motion button is disabled until it resets.
    press(watcher, "STOP")
    wait_text(owner, "E-STOP latched at", 120_000)
    banner = owner.get_by_text("E-STOP latched at").first.inner_text()
    assert "by browser" in banner and "the STOP button" in banner, banner
    assert wait_until(lambda: disabled(owner, "Run next stroke"), 60.0)
    open_tab(owner, "Robot")
    for name in MOTION_BUTTONS:
        assert disabled(owner, name), name
    assert not disabled(owner, "Reset e-stop")
    shot(owner, "estop_banner")
    assert logged(watcher, "E-STOP")
    press(owner, "Reset e-stop")
    assert wait_until(lambda: owner.get_by_text("E-STOP latched at").count() == 0, 60.0)
    assert wait_enabled(owner, "Teach", timeout_s=60.0)
    assert app.link_status().mode == "hold"

    # The watcher asks for control; the controlling browser grants it.
    press(watcher, "Request control")
    wait_text(owner, "asks for control", 120_000)
    press(owner, "Grant control")
    wait_for_button(watcher, "Release control", 120_000)
    wait_for_button(owner, "Request control", 120_000)
    open_tab(watcher, "Improve")
    assert wait_enabled(watcher, "Run next stroke", timeout_s=60.0)
    click(watcher.get_by_text("Results", exact=True))
    press(watcher, "Show results")
    wait_text(watcher, "mean chips (g)", 120_000)
    results = watcher.locator("table").filter(has_text="mean chips (g)").first.inner_text()
    assert "1.33" in results and "None" not in results, results  # mean of 1.35, 1.25, 1.4 to 3 digits
    shot(watcher, "results")


def test_the_chip_dialog_showed_the_strokes_force_profile(rig):
    assert rig.get("profile_shown"), "the chip dialog of stroke 1 showed no measured normal force"


# --- datasets ---------------------------------------------------------------------------------


def _unzip(download, into: Path) -> Path:
    with zipfile.ZipFile(Path(download.path())) as z:
        z.extractall(into)
    (root,) = [p for p in into.iterdir() if p.is_dir()]
    return root


def test_export_in_each_format_downloads_a_dataset_that_loads(rig, app, tmp_path):
    demo = next(e for e in app.episodes("demonstration") if e.name == "first pass")
    items, fps = load_for_export([Path(demo.path)], None)
    expected = items[0].episode
    page = owner_page(rig)
    open_tab(page, "Datasets")
    mine = f"{demo.episode_id}: first pass"
    wait_text(page, mine, 120_000)
    # the session's strokes are listed too (the checklist followed the store): choose the demonstration only
    rollouts = page.locator("label").filter(has_text=" · rollout").all_inner_texts()
    assert len(rollouts) == 3, rollouts
    listed = [text for text in page.locator("label").all_inner_texts() if re.match(r"\d+: ", text)]
    for label in listed:  # the rollouts and the hand-dragged demonstration ticked; the flagged ones not
        if label != mine and checkbox(page, label).is_checked():
            # the checklist's label (the dropdowns of other tabs list the same text as options)
            click(page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$")).first)
            assert wait_until(lambda label=label: not checkbox(page, label).is_checked(), 60.0), label
    assert checkbox(page, mine).is_checked()
    # the count comes from the appliance's side: a tick sent after the click on Export would be missed
    wait_text(page, f"1 of {len(listed)} episode(s) chosen", 120_000)
    frames = {}
    for fmt in ("lerobot", "hdf5", "csv"):
        choose(page, "Format", fmt)
        press(page, "Export")
        wait_text(page, f"exported 1 episode(s) to", 120_000)
        page.get_by_text(f"/exports/{fmt}-").first.wait_for(timeout=120_000)
        download = download_via(page, "Download export")
        root = _unzip(download, tmp_path / fmt)
        if fmt == "csv":
            (table,) = root.glob("episode-*.csv")
            rows = list(csv.DictReader(io.StringIO(table.read_text())))
            # "ft_base": the compensated, Kalman-filtered base wrench; "ft_base_unfiltered": the raw one
            np.testing.assert_allclose([float(r["ft_base_fz_n"]) for r in rows],
                                       expected.wrench_ft_filtered_base[:, 2], atol=1e-6)
            np.testing.assert_allclose([float(r["ft_base_unfiltered_fz_n"]) for r in rows],
                                       expected.wrench_ft_base[:, 2], atol=1e-6)
            frames[fmt] = len(rows)
        elif fmt == "hdf5":
            with h5py.File(root / "data.hdf5") as f:
                (demo_group,) = [f["data"][k] for k in f["data"]]
                frames[fmt] = len(demo_group["actions"])
        else:
            table = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
            frames[fmt] = table.num_rows
        wait_text(page, f"exported 1 episode(s) as {fmt}", 120_000)  # in the event log
    shot(page, "export")
    assert frames == {fmt: len(expected) for fmt in frames}, (frames, len(expected), fps)


# --- calibration ------------------------------------------------------------------------------


def test_guided_calibration_from_the_panel_saves_a_file_and_shows_a_readable_table(rig, app):
    page = owner_page(rig)
    open_tab(page, "Robot")
    press(page, "Guided calibration")
    wait_text(page, "tilt the tool through", 120_000)
    preview = page.locator(".mantine-Modal-body").filter(has_text="trajectory length").first.inner_text()
    assert "not known" not in preview and f"{2 * CALIBRATION['lift_m']:.3f} m" in preview, preview  # up and down
    confirm_motion(page)
    wait_text(page, "calibrating (", 120_000)
    wait_text(page, "Calibration result", 120_000)
    table = page.locator("table").filter(has_text="tool mass (kg)").first.inner_text()
    assert "None" not in table and "condition number" in table
    mass = table.split("tool mass (kg)")[1].split()[0]
    assert len(mass.replace(".", "").lstrip("0")) <= 3, mass  # 3 significant digits
    assert table.split("orientations")[1].split()[0] == str(CALIBRATION["poses"] + 1)  # [calibration]: the start and 3
    files = list((rig["data_dir"] / "calibration").glob("*.json"))
    assert len(files) == 1 and files[0].name in table
    shot(page, "calibration")


# --- access and shutdown ----------------------------------------------------------------------


def test_a_websocket_from_another_origin_is_refused_the_panels_own_page_is_served(rig):
    """A page of another origin, open in the operator's browser, cannot talk to the panel: its
    websocket is closed before a single message; the same probe from the panel's page is served."""
    ws_url = f"ws://127.0.0.1:{rig['panel'].port}/"
    with foreign_site() as url:
        stranger = rig["context"].new_page()
        try:
            stranger.goto(url)
            result = stranger.evaluate(PROBE_JS, ws_url)
        finally:
            stranger.close()
    assert result["messages"] == 0 and result["code"] == POLICY_VIOLATION, result
    own = owner_page(rig).evaluate(PROBE_JS, ws_url)
    assert own["opened"] and own["messages"] >= 1, own


@pytest.mark.slow  # a third page load (half a minute): make soak; the token gate's rules: tests/ui/test_panel_units.py
def test_login_with_token_and_refusal_without(rig, app, tmp_path):
    panel = Panel(app, port=0, data_dir=tmp_path, require_token=True, print_fn=lambda *_a: None).start()
    # A page of its own, closed after: one page load (sending the watcher there and back again was
    # two, and the reload's first draw held up the other page for tens of seconds).
    page = open_panel(rig["context"], panel.url + LOW_DPR, PAGE_LOAD_MS)
    try:
        wait_for_button(page, "Sign in", PAGE_LOAD_MS)
        assert button(page, "STOP").count() == 0
        sign_in(page, "not-the-token")
        wait_text(page, "Wrong token.", 120_000)
        assert button(page, "STOP").count() == 0 and button(page, "Take control").count() == 0
        sign_in(page, (tmp_path / TOKEN_FILE).read_text().strip())
        wait_for_button(page, "STOP", PAGE_LOAD_MS)
    finally:
        page.close()
        panel.stop()


def test_closing_the_controlling_browser_in_teach_mode_holds_the_robot(rig, app):
    panel = rig["panel"]
    page = owner_page(rig)
    held = panel.held_on_disconnect
    open_tab(page, "Robot")
    press(page, "Teach")
    confirm_motion(page)
    assert wait_until(lambda: app.link_status().mode == "teach", 60.0)
    page.close()
    assert wait_until(lambda: app.link_status().mode == "hold", 60.0)
    # counted once the hold returned (ui/panel.py _disconnect): the mode may read "hold" a moment before
    assert wait_until(lambda: panel.held_on_disconnect == held + 1, 10.0), panel.held_on_disconnect
    assert panel.arbiter.owner is None


def test_stopping_tells_every_browser_and_leaves_no_traceback(rig, caplog):
    page = watcher_page(rig)
    wait_for_button(page, "Take control", PAGE_LOAD_MS)
    rig["panel"].stop()
    wait_text(page, "The appliance stopped at", 120_000)
    shot(page, "stopped")
    rig["app"].stop()
    tracebacks = [r for r in caplog.records if r.exc_info]
    assert not tracebacks, [r.getMessage() for r in tracebacks]
