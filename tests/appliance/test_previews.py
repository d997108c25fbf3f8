"""Every motion preview the panel shows before a confirmation, from the REAL appliance on the
lockstep emulator: each action has one, with numbers from the plan it runs (a preview that
raises would leave its panel button without a confirmation dialog)."""
import math

import pytest

from appliance.errors import UserError
from appliance.previews import ACTIONS
from tests.support.real_appliance import start_appliance


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    a = start_appliance(tmp_path_factory.mktemp("appliance"), lockstep=True)
    yield a
    a.stop()


@pytest.mark.parametrize("action", ACTIONS)
def test_every_action_has_a_preview(app, action):
    preview = app.preview_action(action)
    assert preview.description and "not known" not in preview.description


def test_the_calibration_preview_is_the_default_plan(app):
    preview = app.preview_action("calibrate")
    assert "tilt the tool through 6 orientations (up to 40 deg)" in preview.description, preview.description
    assert preview.path_length_m == pytest.approx(0.30)  # lifted 15 cm and lowered again
    # 7 windows of 300 samples at 1 ms after a 0.6 s settle, plus the moves
    assert 7 * 0.9 < preview.duration_s < 60.0 and math.isfinite(preview.duration_s)


def test_a_demonstrator_preview_for_an_unknown_board_is_refused_in_words(app):
    with pytest.raises(UserError, match="board"):
        app.preview_action("scripted_demonstrator", board="Z")
