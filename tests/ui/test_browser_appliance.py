"""The must-show scenarios in real headless Chromium against the REAL
appliance (appliance.service.Appliance running the emulator at 1 kHz).

Each test names the API methods it needs and is skipped, saying which are
missing, while the service does not have them yet."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import scenarios  # noqa: E402
from conftest import ARTIFACTS  # noqa: E402
from real_appliance import missing_api_methods, start_appliance  # noqa: E402

from ui.access import TOKEN_FILE  # noqa: E402
from ui.improve_protocol import supports_improvement  # noqa: E402

# Minutes of browser + emulator time: run with `pytest -m slow tests/ui` (make soak).
pytestmark = pytest.mark.slow

_MISSING = set(missing_api_methods())
_PANEL_BASICS = ("link_status", "live_state", "episodes", "set_mode", "estop", "reset")


def needs(*methods):
    missing = sorted(m for m in set(methods) | set(_PANEL_BASICS) if m in _MISSING) or sorted(
        m for m in _MISSING if m.startswith("(")
    )
    return pytest.mark.skipif(bool(missing), reason=f"appliance.service.Appliance lacks {', '.join(missing)} (needed here)")


@pytest.fixture(scope="module")
def appliance(tmp_path_factory):
    app = start_appliance(tmp_path_factory.mktemp("appliance"))
    yield app
    app.stop()


@needs()
def test_login_with_token_and_refusal_without(appliance, panel_factory, browser_context_factory, tmp_path):
    panel = panel_factory(appliance, require_token=True, data_dir=tmp_path)
    scenarios.login_gate(browser_context_factory, panel.url, (tmp_path / TOKEN_FILE).read_text().strip())


@needs("run_scripted_demonstrator", "episode_arrays")
def test_scripted_demonstration_is_recorded(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.scripted_demo_is_recorded(browser_context_factory, panel.url, appliance, ARTIFACTS, "appliance")


@needs("run_scripted_demonstrator")
def test_first_strokes_with_chip_weights_are_stored(appliance, panel_factory, browser_context_factory):
    if not supports_improvement(appliance):
        pytest.skip("the appliance has no improvement sessions yet (start_improvement / improvement_sessions / resume_improvement)")
    panel = panel_factory(appliance)
    scenarios.first_strokes_with_chip_weights(browser_context_factory, panel.url, appliance, ARTIFACTS, "appliance")


@needs()
def test_second_client_without_control_cannot_start_motion(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.second_client_cannot_start_motion(browser_context_factory, panel.url, appliance, lambda: 0)


@needs()
def test_closing_the_controlling_client_in_teach_holds_the_robot(appliance, panel_factory, browser_context_factory):
    appliance.set_mode("hold")
    panel = panel_factory(appliance)
    scenarios.closing_controller_mid_motion_holds(browser_context_factory, panel.url, appliance, panel, motion="teach")


@needs("run_scripted_demonstrator")
def test_closing_the_controlling_client_mid_demonstration_holds_the_robot(appliance, panel_factory, browser_context_factory):
    appliance.set_mode("hold")
    panel = panel_factory(appliance)
    scenarios.closing_controller_mid_motion_holds(browser_context_factory, panel.url, appliance, panel)


@needs()
def test_buttons_answer_within_200_ms_with_zero_deadline_misses(appliance, panel_factory, browser_context_factory):
    panel = panel_factory(appliance)
    scenarios.panel_stays_responsive(browser_context_factory, panel.url, appliance, clicks=10)
