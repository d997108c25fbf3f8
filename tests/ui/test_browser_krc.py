"""The panel's Improve tab on hardware = "krc" against `appliance emulator --black-box` in another
process, in headless Chromium: register the board by guarded contacts for its plane (shown in the
3D view), start a session planing the board's typical stroke, run a stroke whose chips the MT-SICS
balance weighs. The default run takes the board's nominal size; the full one (`slow`, make soak)
teaches two corners in teach mode first (the lab operator's hand guides the plane, through the
black box's operator port, which the appliance never sees). The full session on a krc is the
command line's (tests/lab/test_improve_krc.py): the panel runs the same PanelSession one stroke at
a time, so one stroke shows the path."""
from pathlib import Path

import numpy as np
import pytest

from appliance.config import load_config
from appliance.service import Appliance
from tests.support.blackbox import (BOARD_CENTRE_XY_M, BOARD_LENGTH_M, BOARD_TOP_Z_M, BOARD_WIDTH_M,
                                    BlackBoxEmulator, OperatorHand, free_udp_port, krc_config)
from tests.support.browser import button, confirm_motion, open_panel, open_tab, take_control, wait_until
from tests.support.browser_extra import choose
from ui.tab_improve import TYPICAL_STROKE

pytestmark = pytest.mark.early  # minutes long: started first on the two workers (tests/conftest.py)

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "ui"


@pytest.fixture(scope="module")
def krc_appliance(tmp_path_factory):
    port = free_udp_port()
    emulator = BlackBoxEmulator(port, operator=True)  # the operator's hands, for the slow corners run
    root = tmp_path_factory.mktemp("krc")
    app = None
    try:
        app = Appliance(load_config(krc_config(root / "appliance.toml", port, emulator, scale=True)), root / "data")
        app.start()
        app.set_mode("hold")
        app.wait_connected(20.0)
        app.tare()
        yield app, emulator
    finally:
        if app is not None:
            port = app.chip_scale().scale.port if app._chip_scale is not None else None
            app.stop()
            assert port is None or not port.is_open, "the appliance left the balance's serial port open"
        emulator.stop()


def register_and_run_a_stroke(app, emulator, panel_factory, browser_context_factory, extent: str) -> None:
    """In the Improve tab: register the board (``extent`` "corners": taught by the operator's hand
    first; "nominal": the nominal size on the plane's contacts), start a session, run one stroke."""
    assert app.emulation is None and app.needs_board_registration
    x, y = BOARD_CENTRE_XY_M
    corners = ((x + BOARD_WIDTH_M / 2, y - BOARD_LENGTH_M / 2), (x - BOARD_WIDTH_M / 2, y + BOARD_LENGTH_M / 2))
    hand = OperatorHand(emulator) if extent == "corners" else None
    panel = panel_factory(app)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Improve")
        sessions_before = {s.session_id for s in app.improvement_sessions()}
        button(page, "Register board").click()
        if extent == "corners":
            button(page, "Teach corners").click()
            page.get_by_text("teach mode: guide the plane").wait_for(timeout=30_000)
            for number, (cx, cy) in enumerate(corners, start=1):
                hand.guide_to((cx, cy, BOARD_TOP_Z_M + 0.005))
                button(page, "Corner here").click()
                page.get_by_text(f"Corner {number} at").wait_for(timeout=30_000)
            hand.release()
        else:
            choose(page, "Extent", "nominal size")
        button(page, "Touch and register").click()
        page.get_by_text("Board registered: top face at z = ").wait_for(timeout=180_000)
        assert f"({extent}, " in page.get_by_text("Board registered: top face at z = ").inner_text()
        frame = app.board_frame
        assert frame.method == extent and abs(frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002 and frame.tilt_deg < 0.5
        if extent == "corners":
            assert abs(frame.length_m - BOARD_LENGTH_M) < 0.003 and abs(frame.width_m - BOARD_WIDTH_M) < 0.003
            assert np.allclose(frame.origin_m[:2], (x, y - BOARD_LENGTH_M / 2), atol=0.003)
        choose(page, "Demonstration", TYPICAL_STROKE)
        button(page, "Start session").click()
        page.get_by_text("strokes weighed").first.wait_for(timeout=30_000)
        session_id, = {s.session_id for s in app.improvement_sessions()} - sessions_before
        button(page, "Run next stroke").click()
        confirm_motion(page)
        page.get_by_text(f"Session {session_id}: 1 of ").first.wait_for(timeout=180_000)
        page.screenshot(path=str(ARTIFACTS / f"krc_improve_after_a_stroke_{extent}.png"))
        session = app.resume_improvement(session_id)
        weights = session.weights()
        assert [e.stroke_index for e in weights] == [0] and all(0.05 < e.grams < 2.0 for e in weights)
        stored = session.session.board_frame()
        assert stored is not None and np.allclose(stored.origin_m, app.board_frame.origin_m)
        entries = [e for e in app.store.current_operator_entries(kind="chip_weight") if e.session_id == session_id]
        assert [e.operator for e in entries] == ["scale"]
        # sessions weigh on the appliance's one balance connection (closed when it stops: the fixture)
        assert session.scale is app.chip_scale() and app.chip_scale().scale.port.is_open
    finally:
        if hand is not None:
            hand.close()
        page.close()


def test_improve_tab_registers_the_board_and_runs_a_stroke_on_a_krc(krc_appliance, panel_factory,
                                                                     browser_context_factory):
    app, emulator = krc_appliance
    register_and_run_a_stroke(app, emulator, panel_factory, browser_context_factory, "nominal")


@pytest.mark.slow
def test_improve_tab_registers_the_board_by_taught_corners_and_runs_a_stroke_on_a_krc(
        krc_appliance, panel_factory, browser_context_factory):
    app, emulator = krc_appliance
    register_and_run_a_stroke(app, emulator, panel_factory, browser_context_factory, "corners")
