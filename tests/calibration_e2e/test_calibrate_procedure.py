"""The guided procedure's logic against an in-process arm with a known tool
(fake_wrist_app.py): plan, moves, static windows, fit, refusal, saving."""
from __future__ import annotations

import numpy as np
import pytest

from appliance.calibration_procedure import (
    CalibrationRefused,
    CalibrationSettings,
    calibration_dir,
    run_calibration,
)
from appliance.errors import UserError
from appliance.motion import rotation_angle_deg
from calibration.poses import plan_orientations
from calibration.store import latest_calibration
from drivers.fri.codec import frame_to_matrix
from tests.support.fake_wrist_app import FRAMES, FakeWristApp

FAST = dict(settle_s=0.001, timeout_s=2.0)


def _run(app, tmp_path, **settings):
    events = []
    result = run_calibration(app, FRAMES, tmp_path, CalibrationSettings(**{**FAST, **settings}), progress=events.append)
    return result, events


def _sensor_tilt_deg(pose: np.ndarray, start: np.ndarray) -> float:
    R_s = FRAMES.T_flange_sensor[:3, :3]
    return rotation_angle_deg(start[:3, :3] @ R_s, pose[:3, :3] @ R_s)


def test_recovers_the_tool_and_saves_a_dated_file(tmp_path):
    app = FakeWristApp(seed=1)
    result, events = _run(app, tmp_path)
    load, tool = result.tool_load, app.tool
    # 7 windows of 300 samples with Mini45 noise: mass to 0.1 %, centre of mass to 0.5 mm.
    assert abs(load.mass_kg - tool.mass_kg) / tool.mass_kg < 1e-3
    assert np.linalg.norm(load.com_sensor_m - tool.com_sensor_m) < 5e-4
    assert np.allclose(load.force_bias_n, tool.force_bias_n, atol=0.02)
    assert np.allclose(load.torque_bias_nm, tool.torque_bias_nm, atol=1e-3)
    assert load.pose_count == 7 and [p.label for p in result.poses][:2] == ["start", "cone0"]
    assert all(p.wrench.count == 300 for p in result.poses)
    saved = latest_calibration(calibration_dir(tmp_path))
    assert saved.path == result.record.path and saved.path.parent == tmp_path / "calibration"
    assert saved.sensor_serial == "FT-FAKE-1"
    assert saved.tool_load.mass_kg == pytest.approx(load.mass_kg)
    assert np.allclose(saved.frames.T_flange_sensor, FRAMES.T_flange_sensor)
    assert [e.stage for e in events][0] == "plan" and events[-1].stage == "saved"
    fractions = [e.fraction for e in events]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert app.reloaded == 1  # the appliance picks the new file up at once
    summary = result.summary()
    assert summary["file"] == str(saved.path) and summary["pose_count"] == 7
    assert summary["com_sensor_mm"] == pytest.approx(list(1000 * load.com_sensor_m))


def test_moves_lift_tilt_and_return_to_the_start_pose(tmp_path):
    app = FakeWristApp()
    start = app.pose.copy()
    _run(app, tmp_path, poses=5, tilt_deg=35.0, lift_m=0.1)
    ends = [frame_to_matrix(points["cart_pos"][-1]) for points in app.executed]
    # lift, 5 cone poses, back up to the lifted pose, down to the start
    assert len(ends) == 1 + 5 + 2
    assert np.allclose(ends[0][:3, 3], start[:3, 3] + [0, 0, 0.1]) and np.allclose(ends[0][:3, :3], start[:3, :3])
    for end in ends[1:6]:
        assert _sensor_tilt_deg(end, start) == pytest.approx(35.0, abs=1e-6)
        assert np.allclose(end[:3, 3], ends[0][:3, 3])  # tilting about the TCP
    assert np.allclose(ends[-1], start)
    for points in app.executed:  # every move is a rest-to-rest trajectory at the hold stiffness
        assert np.allclose(points["cart_stiffness"], [2000, 2000, 2000, 200, 200, 200])
        assert np.allclose(points["cart_pos"][0], points["cart_pos"][1], atol=1e-6)


def test_axes_pattern_keeps_only_the_reachable_axes(tmp_path):
    app = FakeWristApp()
    result, _ = _run(app, tmp_path, pattern="axes", tilt_deg=90.0, lift_m=0.0)
    # gravity along sensor +z at the start: +-x and +-y need 90 deg, -z (upside down) 180 deg
    assert [p.label for p in result.poses] == ["start", "+x", "-x", "+y", "-y"]
    assert result.tool_load.condition_number < 3.0


def test_a_plan_that_cannot_identify_the_tool_is_refused_before_moving(tmp_path):
    app = FakeWristApp()
    with pytest.raises(UserError, match=r"planned calibration poses cannot identify the tool \(7 orientations, "
                       r"pattern cone, tilt 3 deg\): only 1 distinct gravity direction"):
        _run(app, tmp_path, tilt_deg=3.0)
    with pytest.raises(UserError, match=r"\(1 orientations, pattern axes.*needs at least 3 static orientations"):
        _run(app, tmp_path, pattern="axes", tilt_deg=45.0)  # no axis within 45 deg: only the start
    assert app.executed == []
    assert not calibration_dir(tmp_path).exists()


def test_a_disturbed_pose_is_refused_with_the_residual_named_and_nothing_saved(tmp_path):
    app = FakeWristApp()
    app.extra_wrench[3] = np.array([1.5, 0.0, 0.0, 0.0, 0.03, 0.0])  # something touching the tool at cone1
    with pytest.raises(CalibrationRefused, match=r"refused, not saved: force residual .* N rms exceeds 0.25 N") as info:
        _run(app, tmp_path)
    refusal = info.value
    assert refusal.tool_load is not None and len(refusal.poses) == 7
    worst = int(np.argmax(np.linalg.norm(refusal.tool_load.pose_residuals[:, :3], axis=1)))
    assert refusal.poses[worst].label == "cone1"
    assert f"worst at pose {worst}" in str(refusal)
    assert not calibration_dir(tmp_path).exists()
    assert np.allclose(app.pose, app.start_pose)  # returned before refusing


def test_an_inverted_sensor_is_refused_for_its_negative_mass(tmp_path):
    app = FakeWristApp()
    app.tool.mass_kg = -1.5
    with pytest.raises(CalibrationRefused, match="fitted mass -1.5.* is not positive"):
        _run(app, tmp_path)


def test_an_arm_that_never_comes_to_rest_is_reported(tmp_path):
    app = FakeWristApp()
    app.wobble_rad = np.radians(0.5)
    with pytest.raises(UserError, match=r"pose start: no static window of 300 F/T samples within 0.5 s .* limits 0.2 deg"):
        _run(app, tmp_path, timeout_s=0.5)
    assert np.allclose(app.pose, app.start_pose)


def test_saturation_and_a_missing_sensor_are_refused(tmp_path):
    app = FakeWristApp()
    app.saturated = 1
    with pytest.raises(UserError, match="F/T sensor saturated"):
        _run(app, tmp_path)
    app = FakeWristApp()
    app.ft_connected = False
    with pytest.raises(UserError, match="no F/T sensor on the link"):
        _run(app, tmp_path)
    assert app.executed == []


def test_a_rejected_move_names_the_pose_and_the_limit_and_the_arm_returns(tmp_path):
    app = FakeWristApp()
    app.refuse_move_number = 2  # lift, cone0, then cone1 is refused
    with pytest.raises(UserError, match="move to pose cone1 failed: motion refused: .*workspace z max"):
        _run(app, tmp_path)
    assert np.allclose(app.pose, app.start_pose)


def test_a_move_the_link_aborted_is_retried_after_re_entering_hold(tmp_path):
    app = FakeWristApp()
    app.link_abort_move_numbers = {1, 4}  # cone0's first attempt, then cone2's
    events = []
    result = run_calibration(app, FRAMES, tmp_path, CalibrationSettings(**FAST), progress=events.append)
    assert result.tool_load.pose_count == 7 and app.modes == ["hold", "hold"]
    retries = [e for e in events if "trying again" in e.message]
    assert [e.label for e in retries] == ["cone0", "cone2"]


def test_a_krc_that_left_cmd_while_measuring_is_brought_back_before_the_next_move(tmp_path):
    app = FakeWristApp()
    events = []
    original = app.client.samples

    def samples_then_drop_cmd():
        if app.moves_done == 2:  # while averaging at cone0
            app.commanding = False
        return original()

    app.client.samples = samples_then_drop_cmd
    run_calibration(app, FRAMES, tmp_path, CalibrationSettings(**FAST), progress=events.append)
    assert app.modes == ["hold"]
    assert [e.label for e in events if "re-entering hold" in e.message] == ["cone1"]


def test_a_link_that_keeps_failing_gives_up_after_the_retries(tmp_path):
    app = FakeWristApp()
    app.link_abort_move_numbers = {1, 2, 3}
    with pytest.raises(UserError, match=r"move to pose cone0 failed: motion stopped early \(aborted_fri\)"):
        _run(app, tmp_path)
    assert app.modes == ["hold", "hold", "hold"]  # twice for cone0, once before the return


def test_a_move_that_stops_short_is_repeated_from_where_the_arm_stopped(tmp_path):
    app = FakeWristApp()
    app.short_move_numbers = {2}  # cone1's first attempt ends half way
    result, events = _run(app, tmp_path)
    corrections = [e for e in events if "short of pose cone1: moving again" in e.message]
    assert len(corrections) == 1
    assert 18.0 < float(corrections[0].message.split()[0]) < 21.0  # half of the ~39 deg step cone0 -> cone1
    assert result.poses[2].target_error_deg < 1e-3
    assert len(app.executed) == 1 + 6 + 2 + 1


def test_an_arm_that_cannot_reach_the_pose_is_reported_and_not_measured(tmp_path):
    app = FakeWristApp()
    app.blocked = True
    # 150 mm halved four times: about 9 mm short
    with pytest.raises(UserError, match=r"move to the lifted start pose \(0.15 m up\): the arm stopped 0.0 deg / "
                                        r"9.\d mm from the target after 3 corrections"):
        _run(app, tmp_path)
    assert not calibration_dir(tmp_path).exists()


def test_a_failed_return_is_reported_with_the_first_failure(tmp_path):
    app = FakeWristApp()
    app.refuse_move_number = 2
    app.refuse_repeatedly = True
    with pytest.raises(UserError, match="move to pose cone1 failed.*; and the return to the start pose failed too"):
        _run(app, tmp_path)


@pytest.mark.parametrize(
    "settings,message",
    [
        (dict(poses=2), "poses must be at least 3"),
        (dict(tilt_deg=120.0), "tilt must be in"),
        (dict(samples=5), "samples must be at least 10"),
        (dict(lift_m=-0.1), "lift must be 0..0.5 m"),
        (dict(pattern="spiral"), "pattern must be one of cone, axes"),
        (dict(speed_rad_s=0.0), "speed_rad_s must be a positive number"),
    ],
)
def test_bad_settings_are_refused_by_name(tmp_path, settings, message):
    app = FakeWristApp()
    with pytest.raises(UserError, match=message):
        _run(app, tmp_path, **settings)
    assert app.executed == []


def test_plan_orientations_are_the_cone_around_the_start():
    R0 = FRAMES.T_flange_sensor[:3, :3]
    planned = plan_orientations(R0, "cone", tilt_deg=30.0, count=4)
    assert len(planned) == 4
    for o in planned:
        assert rotation_angle_deg(R0, o.rotation_base_sensor) == pytest.approx(30.0)
