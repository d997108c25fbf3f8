import json
from datetime import datetime, timezone

import numpy as np
import pytest

from calibration.errors import CalibrationFileError, FitQualityError
from calibration.frames import WristFrames
from calibration.store import latest_calibration, load_calibration, save_calibration
from calibration.tare import average_window
from calibration.poses import suggested_orientations
from calibration.tool_load import QualityLimits, fit_tool_load

WHEN = datetime(2026, 12, 13, 10, 15, 30, 123456, tzinfo=timezone.utc)


def _fit(wrist, seed=0, disturb_n=0.0):
    rng = np.random.default_rng(seed)
    poses = np.array([o.rotation_base_sensor for o in suggested_orientations(wrist.random_rotations(1, rng)[0])])
    wrenches = np.array([average_window(wrist.noisy_samples(R, 300, rng)).mean for R in poses])
    wrenches[2, 0] += disturb_n
    return fit_tool_load(poses, wrenches)


def _frames(wrist):
    return WristFrames(T_flange_sensor=wrist.T_FLANGE_SENSOR, T_sensor_tool=wrist.T_SENSOR_TOOL)


def test_round_trip_keeps_every_value(tmp_path, wrist):
    load = _fit(wrist)
    saved = save_calibration(tmp_path / "cal", load, _frames(wrist), "FT24092", description="plane No.4", created_utc=WHEN)
    assert saved.path.name == "ft_calibration_20261213T101530Z.json"
    assert saved.calibration_id == "ft_calibration_20261213T101530Z"
    back = load_calibration(saved.path)
    assert back.created_utc == WHEN
    assert back.sensor_serial == "FT24092" and back.description == "plane No.4"
    assert back.software_version == saved.software_version != ""
    assert back.quality_limits == QualityLimits()
    for name in ("mass_kg", "force_residual_rms_n", "torque_residual_rms_nm", "condition_number"):
        assert getattr(back.tool_load, name) == getattr(load, name)
    for name in ("com_sensor_m", "force_bias_n", "torque_bias_nm", "pose_residuals", "gravity_base_mps2"):
        np.testing.assert_array_equal(getattr(back.tool_load, name), getattr(load, name))
    np.testing.assert_array_equal(back.frames.T_sensor_tool, wrist.T_SENSOR_TOOL)
    np.testing.assert_array_equal(back.frames.T_flange_sensor, wrist.T_FLANGE_SENSOR)
    document = json.loads(saved.path.read_text())
    assert document["units"]["torque"] == "N*m" and document["fit"]["pose_count"] == 6


def test_refuses_a_fit_with_large_residuals_and_writes_nothing(tmp_path, wrist):
    bad = _fit(wrist, disturb_n=3.0)
    with pytest.raises(FitQualityError, match=r"refusing to save the calibration: force residual .* exceeds 0.25 N"):
        save_calibration(tmp_path, bad, _frames(wrist), "FT24092", created_utc=WHEN)
    assert list(tmp_path.iterdir()) == []
    # Explicitly looser limits are recorded with the file.
    loose = QualityLimits(max_force_residual_rms_n=5.0)
    saved = save_calibration(tmp_path, bad, _frames(wrist), "FT24092", limits=loose, created_utc=WHEN)
    assert load_calibration(saved.path).quality_limits == loose


def test_same_second_gets_a_new_name_never_overwrites(tmp_path, wrist):
    first = save_calibration(tmp_path, _fit(wrist, 1), _frames(wrist), "A", created_utc=WHEN)
    second = save_calibration(tmp_path, _fit(wrist, 2), _frames(wrist), "A", created_utc=WHEN)
    assert second.path.name == "ft_calibration_20261213T101530Z_2.json"
    assert load_calibration(first.path).tool_load.mass_kg != load_calibration(second.path).tool_load.mass_kg
    assert latest_calibration(tmp_path).path == second.path
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.path.name, second.path.name]


def test_latest_per_sensor(tmp_path, wrist):
    save_calibration(tmp_path, _fit(wrist), _frames(wrist), "A", created_utc=WHEN)
    later = WHEN.replace(hour=11)
    save_calibration(tmp_path, _fit(wrist), _frames(wrist), "B", created_utc=later)
    assert latest_calibration(tmp_path).sensor_serial == "B"
    assert latest_calibration(tmp_path, sensor_serial="A").created_utc == WHEN
    with pytest.raises(CalibrationFileError, match="no calibration file for sensor C"):
        latest_calibration(tmp_path, sensor_serial="C")


def test_empty_serial_is_refused(tmp_path, wrist):
    with pytest.raises(CalibrationFileError, match="serial"):
        save_calibration(tmp_path, _fit(wrist), _frames(wrist), "  ")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("tool_load"), "missing field 'tool_load.mass_kg'"),
        (lambda d: d.update(format="other"), "not a calibration file"),
        (lambda d: d.update(format_version=99), "format version 99"),
        (lambda d: d["tool_load"].update(com_sensor_m=[1, 2]), r"com_sensor_m' has shape \(2,\)"),
        (lambda d: d["frames"].update(T_sensor_tool=np.diag([1, 1, 3, 1]).tolist()), "malformed"),
    ],
)
def test_damaged_files_are_reported(tmp_path, wrist, mutate, message):
    saved = save_calibration(tmp_path, _fit(wrist), _frames(wrist), "A", created_utc=WHEN)
    document = json.loads(saved.path.read_text())
    mutate(document)
    saved.path.write_text(json.dumps(document))
    with pytest.raises(CalibrationFileError, match=message):
        load_calibration(saved.path)


def test_unreadable_files_are_reported(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(CalibrationFileError, match="not valid JSON"):
        load_calibration(tmp_path / "x.json")
    with pytest.raises(CalibrationFileError, match="cannot read"):
        load_calibration(tmp_path / "missing.json")
