"""The panel's Improve tab on hardware = "krc" against `appliance emulator --black-box` in another
process, in headless Chromium: register the board (guarded contacts; shown in the 3D view), start a
session planing the board's typical stroke, run two strokes whose chips the MT-SICS balance weighs."""
from pathlib import Path

import numpy as np
import pytest

from appliance.config import load_config
from appliance.service import Appliance
from tests.support.blackbox import BOARD_TOP_Z_M, BlackBoxEmulator, free_udp_port, krc_config
from tests.support.browser import button, confirm_motion, open_panel, open_tab, take_control, wait_until
from tests.support.browser_extra import choose
from ui.tab_improve import TYPICAL_STROKE

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "ui"


@pytest.fixture(scope="module")
def krc_appliance(tmp_path_factory):
    port = free_udp_port()
    emulator = BlackBoxEmulator(port)
    root = tmp_path_factory.mktemp("krc")
    app = None
    try:
        app = Appliance(load_config(krc_config(root / "appliance.toml", port, emulator, scale=True)), root / "data")
        app.start()
        app.set_mode("hold")
        app.wait_connected(20.0)
        app.tare()
        yield app
    finally:
        if app is not None:
            app.stop()
        emulator.stop()


def test_improve_tab_registers_the_board_and_runs_strokes_on_a_krc(krc_appliance, panel_factory,
                                                                    browser_context_factory):
    app = krc_appliance
    assert app.emulation is None and app.needs_board_registration
    panel = panel_factory(app)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Improve")
        button(page, "Register board").click()
        button(page, "Touch and register").click()
        page.get_by_text("Board registered: top face at z = ").wait_for(timeout=180_000)
        assert abs(app.board_frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002
        choose(page, "Demonstration", TYPICAL_STROKE)
        button(page, "Start session").click()
        page.get_by_text("strokes weighed").first.wait_for(timeout=30_000)
        session_id = app.improvement_sessions()[0].session_id
        for stroke in (1, 2):
            button(page, "Run next stroke").click()
            confirm_motion(page)
            page.get_by_text(f"Session {session_id}: {stroke} of ").first.wait_for(timeout=180_000)
        page.screenshot(path=str(ARTIFACTS / "krc_improve_after_strokes.png"))
        session = app.resume_improvement(session_id)
        weights = session.weights()
        assert [e.stroke_index for e in weights] == [0, 1] and all(0.05 < e.grams < 2.0 for e in weights)
        stored = session.session.board_frame()
        assert stored is not None and np.allclose(stored.origin_m, app.board_frame.origin_m)
        entries = [e for e in app.store.current_operator_entries(kind="chip_weight") if e.session_id == session_id]
        assert [e.operator for e in entries] == ["scale", "scale"]
    finally:
        page.close()
