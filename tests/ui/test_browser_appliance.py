"""The must-show scenarios in real headless Chromium against the REAL
appliance (appliance.service.Appliance running the emulator at 1 kHz)."""

import pytest

from tests.support import scenarios
from tests.support.browser import ARTIFACTS
from tests.support.real_appliance import start_appliance
from ui.access import TOKEN_FILE
from appliance.api import supports_improvement

# The longer scenarios (minutes of browser + emulator time) are `slow`: `make soak`.
# The default suite runs every user job on the lockstep emulator: test_browser_jobs.py.


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    app = start_appliance(tmp_path_factory.mktemp("appliance"))
    yield app
    app.stop()


@pytest.fixture
def appliance(robot):
    """The shared appliance, its e-stop cleared: each scenario starts from a held robot."""
    if robot.link_status().mode == "stopped":
        robot.reset()
    return robot


@pytest.mark.slow  # a real-time demonstration: minutes on a loaded 2-core machine
def test_scripted_demonstration_is_recorded(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.scripted_demo_is_recorded(browser_context_factory, panel.url, appliance, ARTIFACTS, "appliance")


@pytest.mark.slow
def test_first_strokes_with_chip_weights_are_stored(appliance, panel_factory, browser_context_factory):
    assert supports_improvement(appliance)
    panel = panel_factory(appliance)
    scenarios.first_strokes_with_chip_weights(browser_context_factory, panel.url, appliance, ARTIFACTS, "appliance")


@pytest.mark.slow
def test_second_client_without_control_cannot_start_motion(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.second_client_cannot_start_motion(browser_context_factory, panel.url, appliance, lambda: 0)


@pytest.mark.slow  # timing of a real-time robot and a browser on a shared 2-core machine
def test_closing_the_controlling_client_in_teach_holds_the_robot(appliance, panel_factory, browser_context_factory):
    appliance.set_mode("hold")
    panel = panel_factory(appliance)
    scenarios.closing_controller_mid_motion_holds(browser_context_factory, panel.url, appliance, panel, motion="teach")


@pytest.mark.slow
def test_closing_the_controlling_client_mid_demonstration_holds_the_robot(appliance, panel_factory, browser_context_factory):
    appliance.set_mode("hold")
    panel = panel_factory(appliance)
    scenarios.closing_controller_mid_motion_holds(browser_context_factory, panel.url, appliance, panel)


@pytest.mark.slow
def test_buttons_answer_within_200_ms_and_clicking_adds_no_deadline_misses(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.panel_stays_responsive(browser_context_factory, panel.url, appliance, clicks=10)
