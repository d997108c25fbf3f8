"""Unit tests of the panel's parts that need no browser."""
import math
import os
import stat
import threading
import urllib.request

import numpy as np
import pytest

from tests.support.fake_appliance import FakeAppliance
from appliance.api import LinkStatus, LiveState, MotionPreview
from appliance.errors import UserError
from ui.access import AccessError, TokenGate, is_loopback, load_or_create_token, token_required
from ui.control import ControlArbiter
from appliance.api import supports_improvement
from ui.format import cell, explain, sig, table_html
from ui.live import LiveUpdater, RollingWindow, events_html, status_html
from ui.preview import preview_html
from ui.tab_datasets import archive_bytes
from ui.tab_demos import HAND_MAX_N, HAND_N_PER_M, episode_curves, hand_force
from ui.tab_improve import far_from_median, parse_grams, report_html
from ui.tab_robot import calibration_html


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

    def set_mode(self, mode, who=""):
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


def test_a_watcher_asks_for_control_and_the_controller_grants_or_refuses_it():
    arbiter = ControlArbiter(_ModeApi("hold"))
    asked = []
    arbiter.request_listeners.append(lambda owner, requester: asked.append((owner, requester)))
    assert arbiter.request(1) is True and arbiter.owner == 1  # nobody had it: taken at once
    assert arbiter.request(2) is False and asked == [(1, 2)] and arbiter.requests == [2]
    arbiter.refuse(1, 2)
    assert arbiter.owner == 1 and arbiter.requests == []
    with pytest.raises(UserError, match="no longer asks"):
        arbiter.grant(1, 2)
    arbiter.request(3)
    with pytest.raises(UserError, match="does not have control"):
        arbiter.grant(2, 3)  # only the controlling browser can grant
    arbiter.grant(1, 3)
    assert arbiter.owner == 3 and arbiter.requests == []
    arbiter.request(4)
    arbiter.client_left(4)  # a requester that leaves is forgotten
    assert arbiter.requests == []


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


def test_chip_weight_parsing_refuses_bad_values_and_an_empty_field():
    assert parse_grams("0.83") == 0.83 and parse_grams("0,83") == 0.83 and parse_grams(0) == 0.0
    assert parse_grams(500) == 500.0
    for bad in ("abc", -0.01, 500.01, float("nan"), float("inf")):
        with pytest.raises(UserError, match="chips weight"):
            parse_grams(bad)
    for empty in ("", "  ", None):
        with pytest.raises(UserError, match="field is empty"):
            parse_grams(empty)


def test_an_entry_far_from_the_sessions_median_asks_for_a_second_look():
    earlier = [1.2, 1.3, 1.4]
    assert far_from_median(14.5, earlier).startswith("14.5 g is 11x the median")
    assert "quarter" in far_from_median(0.2, earlier)
    assert far_from_median(1.6, earlier) == "" and far_from_median(5.2, earlier) == ""  # 4x is still plausible
    assert far_from_median(14.5, []) == "" and far_from_median(3.0, [0.0, 0.0]) == ""


def test_preview_shows_numbers_and_says_in_words_what_depends_on_the_operator():
    shown = preview_html(MotionPreview("stroke 1", 2.5, 0.4321, 31.25))
    assert "2.50 s" in shown and "0.432 m" in shown and "31.2 N" in shown and "not known" not in shown
    teach = preview_html(MotionPreview("Teach", math.nan, math.nan, 0.0,
                                       details=(("duration", "as long as you guide it"), ("path", "where the hand takes it"),
                                                ("e-stop at", "200 N"))))
    assert "as long as you guide it" in teach and "where the hand takes it" in teach and "200 N" in teach
    assert "nan" not in teach.lower() and "not known" not in teach


def test_numbers_have_three_significant_digits_and_missing_ones_a_dash():
    assert sig(1.3766666666666667) == "1.38" and sig(0.000123456) == "0.000123" and sig(310.4) == "310"
    assert sig(None) == "-" and sig(float("nan")) == "-" and sig(12) == "12" and sig(0.0) == "0"
    assert cell([0.1234, 2.0, None]) == "(0.123, 2.00, -)" and cell("") == "-"
    html = table_html(("phase", "mean chips (g)"), [("IP", 0.87123), ("UP1", None)])
    assert "0.871" in html and ">-<" in html and "table-layout:fixed" in html
    assert '<abbr title="imitated policy' in html and '<abbr title="updated policy after PI2 round 1"' in html


def test_acronyms_are_explained_on_hover_and_text_is_escaped():
    text = explain("IP < UP1 via FRI <b>")
    assert text.count("<abbr") == 3 and "&lt;b&gt;" in text and "&lt; " in text
    assert explain("SHIP") == "SHIP"  # only whole words


def test_status_names_link_cycles_ft_share_mode_and_control():
    status = LinkStatus("CMD", "OK", "teach", True, 1234, 2, 310.4, "ok", 5, ft_valid_pct=61.4)
    text = status_html(status, "<b>you</b>")
    for part in ("TEACH", "</abbr> · OK · connected", '<abbr title="FRI command mode', "1234", "deadline misses 2", "310 µs", "61 %",
                 "since start 5", "<b>you</b>", '<abbr title="99th percentile'):
        assert part in text, part
    assert "NO DATA" in status_html(LinkStatus("OFF", "BAD", "monitor", False, 0, 0, 0, "no sensor", 0), "nobody")


def test_rolling_window_spans_its_seconds_from_the_start_with_gaps_where_no_fresh_sample_came():
    now = [100.0]
    w = RollingWindow(seconds=1.0, rate_hz=10.0, clock=lambda: now[0])
    t, wrench, v = w.arrays()
    assert len(t) == 10 and t[0] == pytest.approx(-1.0) and t[-1] == pytest.approx(-0.1)
    assert np.isnan(wrench).all() and np.isnan(v).all()  # a full window of gaps before the first sample
    for i in range(20):
        now[0] += 0.1
        sample = LiveState(i * 0.1, np.zeros(7), np.eye(4), np.array([0, 0, float(i), 0, 0, 0]), 0.01 * i,
                           wrench_valid=(i != 15))  # no F/T reading in poll 15
        w.add(None if i == 17 else sample)  # no sample at all in poll 17
        if i == 18:
            now[0] += 0.1
            w.add(sample)  # the same sample again: nothing fresh, a gap
    t, wrench, v = w.arrays()
    assert len(t) == 11 and t[-1] == 0.0 and t[0] == pytest.approx(-1.0)
    fz = wrench[:, 2]
    expected = [10, 11, 12, 13, 14, None, 16, None, 18, None, 19]
    assert [None if np.isnan(x) else int(x) for x in fz] == expected
    assert np.isnan(v).sum() == 2  # no sample, and the stale repeat; an F/T dropout keeps the speed


def test_event_log_is_newest_first_coloured_by_level_and_names_who():
    from appliance.events import EventLog

    log = EventLog(size=3)
    for i in range(5):
        log.add("mode", f"event {i}", "warning" if i == 3 else "info", who="browser 2" if i == 4 else "")
    kept = log.since(0)
    assert [e.seq for e in kept] == [3, 4, 5] and log.since(4)[0].message == "event 4"
    html = events_html(kept)
    assert html.index("event 4") < html.index("event 3") < html.index("event 2")
    assert "(browser 2)" in html and "#b35c00" in html


def test_calibration_result_table_has_units_and_three_digits():
    html = calibration_html({"mass_kg": 1.4911453261793999, "com_sensor_mm": [-0.000175, 2.16029, 59.5507],
                             "force_bias_n": [2.43, -1.72, 5.26], "condition_number": 3.98, "pose_count": 7,
                             "file": "/data/calibration/ft_calibration_x.json", "torque_residual_rms_nm": None})
    for part in ("tool mass (kg)", "1.49", "(-0.000175, 2.16, 59.6)", "condition number", ">7<",
                 "ft_calibration_x.json", "torque residual, rms (N m)"):
        assert part in html, part
    assert "1.4911" not in html and "None" not in html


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


def test_results_are_two_narrow_tables_with_units_and_dashes_for_what_is_not_known_yet():
    html = report_html([{"board": "A", "IP": 1.3766666666666667, "n_IP": 3, "EXP1": None, "n_EXP1": 0,
                         "UP1": None, "n_UP1": 0, "p(IP<UP1)": None, "p(IP<UP2)": 0.0021, "UP2>IP at 1%": False}])
    assert "Board A" in html and "mean chips (g)" in html and "1.38" in html and "1.3766" not in html
    assert "p (Mann-Whitney U)" in html and "0.00210" in html and ">-<" in html and "None" not in html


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


class _StatusView:
    """What LiveUpdater needs of a LiveView."""

    def update_status(self, status, estop=None):
        self.status = status

    def update_events(self, events):
        self.events = list(events)


def test_events_polled_by_an_action_s_status_refresh_still_reach_every_browser(fake_api):
    """An action's own status refresh (ClientContext.after_action) may poll the events before the
    periodic update does: whoever polls them hands them on, once (the lists follow the store)."""
    updater = LiveUpdater(fake_api)  # not started: the test makes the polls
    delivered = []
    updater.on_events = lambda new: delivered.extend(e.message for e in new)
    fake_api.log_event("recording", "saved episode 7 (0.7 s)")
    updater.refresh_status(_StatusView())
    assert delivered == ["saved episode 7 (0.7 s)"]
    updater._tick()
    updater._tick()
    assert delivered == ["saved episode 7 (0.7 s)"]  # not twice


def test_live_updater_reaches_30_hz(panel_factory):
    api = FakeAppliance()
    try:
        panel = panel_factory(api)
        start = panel.updater.scene_updates
        threading.Event().wait(1.0)
        assert panel.updater.scene_updates - start >= 27
    finally:
        api.close()


def test_an_event_set_off_its_loop_still_wakes_its_waiter_through_the_threadsafe_call():
    import asyncio

    from ui.viser_threads import make_event_thread_safe

    async def run() -> str:
        event = asyncio.Event()
        make_event_thread_safe(event)
        make_event_thread_safe(event)  # idempotent
        loop = asyncio.get_running_loop()

        async def waiter() -> str:
            await event.wait()
            return "woken"

        task = asyncio.create_task(waiter())
        await asyncio.sleep(0.01)
        # what Viser's AsyncMessageBuffer.push does from another thread: set(), then set() through the loop
        pusher = threading.Thread(target=lambda: (event.set(), loop.call_soon_threadsafe(event.set)))
        pusher.start()
        result = await asyncio.wait_for(task, 2.0)
        pusher.join()
        return result

    # In a thread of its own: the browser tests' Playwright sync API leaves an event loop running in this one.
    results: list[str] = []
    runner = threading.Thread(target=lambda: results.append(asyncio.run(run())))
    runner.start()
    runner.join(10.0)
    assert results == ["woken"]
