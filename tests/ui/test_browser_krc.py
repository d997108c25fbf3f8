"""The panel's Improve tab on hardware = "krc" against `appliance emulator --black-box` in another
process, in headless Chromium: register the board (guarded contacts; shown in the 3D view), start a
session planing the board's typical stroke, run two strokes whose chips the MT-SICS balance weighs."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.append(str(Path(__file__).resolve().parents[1] / "lab"))

from blackbox import BOARD_TOP_Z_M, BlackBoxEmulator, free_udp_port, krc_config  # noqa: E402
from browser import confirm_motion, open_panel, open_tab, take_control  # noqa: E402
from panel_pages import choose, press, wait_text  # noqa: E402

from appliance.config import load_config  # noqa: E402
from appliance.service import Appliance  # noqa: E402
from ui.tab_improve import TYPICAL_STROKE  # noqa: E402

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
        press(page, "Register board")  # DOM clicks: a loaded machine answers mouse input in minutes
        press(page, "Touch and register")
        wait_text(page, "Board registered: top face at z = ", 180_000)
        assert abs(app.board_frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002
        choose(page, "Demonstration", TYPICAL_STROKE)
        press(page, "Start session")
        wait_text(page, "strokes weighed", 120_000)
        session_id = app.improvement_sessions()[0].session_id
        for stroke in (1, 2):
            press(page, "Run next stroke")
            confirm_motion(page)
            wait_text(page, f"Session {session_id}: {stroke} of ", 180_000)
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
