"""Unit tests of the panel's parts that need no browser."""
import math
import os
import stat
import threading
import urllib.request

import numpy as np
import pytest

from appliance.api import LinkStatus, LiveState, MotionPreview
from appliance.errors import UserError
from tests.support.fake_appliance import FakeAppliance
from ui.access import AccessError, TokenGate, is_loopback, load_or_create_token, token_required
from ui.control import ControlArbiter
from appliance.api import supports_improvement
from ui.live import SlidingWindow, status_markdown
from ui.preview import motion_preview, preview_markdown
from ui.tab_datasets import archive_bytes
from ui.tab_demos import HAND_MAX_N, HAND_N_PER_M, episode_curves, hand_force
from ui.tab_improve import parse_grams, report_markdown


def test_token_is_created_once_with_owner_only_permissions(tmp_path):
    token, created = load_or_create_token(tmp_path)
    assert created and len(token) >= 32
    mode = stat.S_IMODE(os.stat(tmp_path / "panel_token").st_mode)
    assert mode == 0o600
    again, created_again = load_or_create_token(tmp_path)
    assert (again, created_again) == (token, False)


def test_token_file_readable_by_others_is_refused(tmp_path):
    load_or_create_token(tmp_path)
    os.chmod(tmp_path / "panel_token", 0o644)
    with pytest.raises(AccessError, match="readable by others"):
        load_or_create_token(tmp_path)


def test_token_required_off_loopback_always_and_on_loopback_when_configured():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("")
    assert token_required("0.0.0.0", False) and token_required("10.0.0.2", False)
    assert not token_required("127.0.0.1", False) and token_required("127.0.0.1", True)


def test_gate_admits_only_the_exact_token():
    gate = TokenGate("abc123")
    assert gate.required and gate.admits("abc123") and gate.admits(" abc123\n")
    assert not gate.admits("abc12") and not gate.admits("") and not gate.admits("abc1234")
    assert TokenGate(None).admits("") and not TokenGate(None).required


class _ModeApi:
    def __init__(self, mode):
        self.mode, self.calls = mode, []

    def link_status(self):
        return LinkStatus("CMD", "PERFECT", self.mode, True, 0, 0, 0.0, "ok", 0)

    def set_mode(self, mode):
        self.calls.append(mode)
        self.mode = mode


def test_one_controller_at_a_time_and_release():
    arbiter = ControlArbiter(_ModeApi("hold"))
    seen = []
    arbiter.on_change(seen.append)
    arbiter.take(1)
    with pytest.raises(UserError, match="another browser"):
        arbiter.take(2)
    with pytest.raises(UserError, match="does not have control"):
        arbiter.require(2)
    arbiter.require(1)
    arbiter.release(2)  # not the owner: nothing changes
    assert arbiter.owner == 1
    arbiter.release(1)
    arbiter.take(2)
    assert seen == [1, None, 2]


@pytest.mark.parametrize("mode, motion, held", [("teach", False, True), ("execute", False, True),
                                                 ("hold", True, True), ("hold", False, False), ("monitor", False, False)])
def test_controller_leaving_holds_only_while_the_robot_moves(mode, motion, held):
    api = _ModeApi(mode)
    arbiter = ControlArbiter(api, motion_running=lambda: motion)
    arbiter.take(7)
    assert arbiter.client_left(8) is False and api.calls == []  # a watcher leaving changes nothing
    assert arbiter.client_left(7) is held
    assert api.calls == (["hold"] if held else []) and arbiter.owner is None


def test_hand_force_is_proportional_and_capped():
    np.testing.assert_allclose(hand_force([0.01, 0.0, -0.02]), [HAND_N_PER_M * 0.01, 0.0, -HAND_N_PER_M * 0.02])
    big = hand_force([1.0, 1.0, 0.0])
    assert np.linalg.norm(big) == pytest.approx(HAND_MAX_N)
    np.testing.assert_allclose(big / np.linalg.norm(big), [math.sqrt(0.5), math.sqrt(0.5), 0.0])


def test_chip_weight_parsing_refuses_bad_values():
    assert parse_grams("0.83") == 0.83 and parse_grams(0) == 0.0 and parse_grams(500) == 500.0
    for bad in ("abc", None, -0.01, 500.01, float("nan"), float("inf")):
        with pytest.raises(UserError, match="chips weight"):
            parse_grams(bad)


def test_preview_falls_back_to_a_description_without_invented_numbers():
    class NoPreview:
        pass

    p = motion_preview(NoPreview(), "calibrate")
    assert "calibration" in p.description and math.isnan(p.duration_s) and math.isnan(p.peak_force_n)
    text = preview_markdown(p)
    assert text.count("not known") == 3
    shown = preview_markdown(MotionPreview("stroke 1", 2.5, 0.4321, 31.25))
    assert "2.5 s" in shown and "0.432 m" in shown and "31.2 N" in shown


def test_status_markdown_names_link_cycles_ft_mode_and_control():
    text = status_markdown(LinkStatus("CMD", "OK", "teach", True, 1234, 2, 310.4, "ok", 5, "refused: too fast"), "**you**")
    for part in ("`TEACH`", "CMD · OK · connected", "1234", "misses 2", "p99 310 µs", "missing 5", "refused: too fast", "**you**"):
        assert part in text, part
    assert "NO DATA" in status_markdown(LinkStatus("OFF", "BAD", "monitor", False, 0, 0, 0, "no sensor", 0), "nobody")


def test_sliding_window_keeps_the_last_seconds_relative_to_now():
    w = SlidingWindow(seconds=1.0, rate_hz=10.0)
    for i in range(30):
        w.add(LiveState(i * 0.1, np.zeros(7), np.eye(4), np.array([0, 0, float(i), 0, 0, 0]), 0.01 * i))
    t, wrench, v = w.arrays()
    assert len(t) == 11 and t[-1] == 0.0 and t[0] == pytest.approx(-1.0)
    np.testing.assert_allclose(wrench[:, 2], np.arange(19, 30))
    np.testing.assert_allclose(v, 0.01 * np.arange(19, 30))


def test_episode_curves_from_recorder_names_speed_by_differentiation():
    t = np.linspace(0.0, 1.0, 101)
    arrays = {"t_s": t + 5.0, "wrench_ft_base": np.tile([3.0, 4.0, 0.0, 0, 0, 0], (101, 1)),
              "position_m": np.stack([0.2 * t, np.zeros_like(t), np.zeros_like(t)], axis=1)}
    tt, force, speed_cm_s = episode_curves(arrays)
    assert tt[0] == 0.0 and tt[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(force, 5.0)
    np.testing.assert_allclose(speed_cm_s, 20.0, rtol=1e-9)


def test_archive_of_an_export_directory_is_a_zip_with_its_files(tmp_path):
    import io
    import zipfile

    out = tmp_path / "lerobot-1"
    (out / "meta").mkdir(parents=True)
    (out / "meta" / "info.json").write_text('{"fps": 1000}')
    name, content = archive_bytes(out)
    assert name == "lerobot-1.zip"
    with zipfile.ZipFile(io.BytesIO(content)) as z:
        assert z.read("lerobot-1/meta/info.json") == b'{"fps": 1000}'
    single = tmp_path / "x.csv"
    single.write_text("a\n")
    assert archive_bytes(single) == ("x.csv", b"a\n")
    with pytest.raises(UserError, match="does not exist"):
        archive_bytes(tmp_path / "missing")


def test_results_table_has_the_report_columns():
    text = report_markdown([{"board": "A", "IP": 0.87, "UP1": 0.91}])
    assert text.splitlines()[0] == "| board | IP | UP1 |" and "| A | 0.87 | 0.91 |" in text


def test_panel_binds_loopback_on_a_free_port_prints_its_url_and_serves_the_client(panel_factory, tmp_path):
    api = FakeAppliance()
    printed = []
    try:
        panel = panel_factory(api, port=0, print_fn=printed.append, require_token=True)
        assert panel.server.get_host() == "127.0.0.1" and panel.port > 0
        assert panel.url == f"http://127.0.0.1:{panel.port}/"
        assert any(panel.url in line for line in printed)
        assert sum("access token" in line and "shown once" in line for line in printed) == 1
        html = urllib.request.urlopen(panel.url, timeout=10).read()
        assert b"<html" in html.lower()
        assert supports_improvement(api) and not supports_improvement(object())
    finally:
        api.close()


def test_live_updater_reaches_30_hz(panel_factory):
    api = FakeAppliance()
    try:
        panel = panel_factory(api)
        start = panel.updater.scene_updates
        threading.Event().wait(1.0)
        assert panel.updater.scene_updates - start >= 27
    finally:
        api.close()
