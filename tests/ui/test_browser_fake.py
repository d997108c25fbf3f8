"""The must-show scenarios in real headless Chromium against the FAKE appliance
(a test double, tests/ui/fake_appliance.py); the same scenarios run against
the real appliance in test_browser_appliance.py."""

import pytest

from tests.support import scenarios
from tests.support.browser import ARTIFACTS
from tests.support.fake_appliance import FakeAppliance
from ui.access import TOKEN_FILE

MOTION_CALLS = ("set_mode", "run_scripted_demonstrator", "calibrate", "start_improvement")


def test_token_gate_shows_login_only_until_the_right_token(fake_api, panel_factory, browser_context_factory, tmp_path):
    panel = panel_factory(fake_api, require_token=True)
    scenarios.login_gate(browser_context_factory, panel.url, (tmp_path / TOKEN_FILE).read_text().strip())


def test_scripted_demonstration_is_recorded_and_every_tab_is_captured(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    scenarios.scripted_demo_is_recorded(browser_context_factory, panel.url, fake_api, ARTIFACTS, "fake")
    assert ("run_scripted_demonstrator", "A") in fake_api.calls


def test_first_strokes_with_chip_weights_entered_in_the_dialog_are_stored(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    scenarios.first_strokes_with_chip_weights(browser_context_factory, panel.url, fake_api, ARTIFACTS, "fake")
    assert [e.phase for e in fake_api.resume_improvement(1).weights()] == ["IP", "IP"]


def test_second_client_without_control_cannot_start_motion(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    scenarios.second_client_cannot_start_motion(
        browser_context_factory, panel.url, fake_api, lambda: sum(c[0] in MOTION_CALLS for c in fake_api.calls)
    )


def test_closing_the_controlling_client_mid_motion_puts_the_robot_into_hold(panel_factory, browser_context_factory):
    api = FakeAppliance(demo_s=20.0)
    try:
        panel = panel_factory(api)
        scenarios.closing_controller_mid_motion_holds(browser_context_factory, panel.url, api, panel)
        assert ("set_mode", "hold") in api.calls
    finally:
        api.close()


# A timing target: measured by bench/bench_panel.py; here only on demand (make soak),
# since a loaded 2-core CI machine says nothing about the panel's own cost.
@pytest.mark.slow
def test_buttons_answer_within_200_ms(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    scenarios.panel_stays_responsive(browser_context_factory, panel.url, fake_api, clicks=10)
