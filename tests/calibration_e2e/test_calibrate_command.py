"""`appliance calibrate` through the CLI, with the appliance replaced by the
in-process arm (the emulator run is in test_calibration_emulator.py)."""
from __future__ import annotations

import numpy as np
import pytest

import appliance.calibration_procedure as procedure
import appliance.commands.calibrate as command
from appliance.cli import main
from calibration.store import latest_calibration
from tests.support.fake_wrist_app import FRAMES, FakeWristApp


class _CliApp(FakeWristApp):
    instances: list["_CliApp"] = []
    extra_wrench_next: dict = {}
    wrist_frames = FRAMES

    def __init__(self, config, data_dir, lockstep=None):
        super().__init__(seed=3)
        self.lockstep = lockstep
        self.extra_wrench = dict(_CliApp.extra_wrench_next)
        _CliApp.instances.append(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None


@pytest.fixture
def fake_appliance(monkeypatch):
    _CliApp.instances = []
    _CliApp.extra_wrench_next = {}
    monkeypatch.setattr(command, "Appliance", _CliApp)
    monkeypatch.setattr(procedure, "emulator_wrist_frames", lambda scene: FRAMES)
    monkeypatch.setattr(command.CalibrationSettings, "__init__", _fast_settings(command.CalibrationSettings.__init__))
    return _CliApp


def _fast_settings(original):
    def init(self, *args, **kwargs):
        original(self, *args, **{"settle_s": 0.001, **kwargs})
    return init


def test_calibrate_prints_the_fit_and_the_saved_file(fake_appliance, tmp_path, capsys):
    code = main(["calibrate", "--data-dir", str(tmp_path), "--poses", "5", "--samples", "200"])
    out, err = capsys.readouterr()
    assert code == 0, err
    app = fake_appliance.instances[0]
    assert app.lockstep is True and app.modes == ["hold"]
    lines = out.strip().splitlines()
    saved = latest_calibration(tmp_path / "calibration")
    assert lines[-1] == str(saved.path)
    mass = float(next(line for line in lines if line.startswith("mass")).split()[1])
    assert mass == pytest.approx(app.tool.mass_kg, rel=2e-3)
    assert sum(1 for line in lines if line.split()[0] in {"start", "cone0", "cone4"}) == 3
    assert "calibrate [1/6] start:" in err and "calibrate [6/6] cone4:" in err


def test_a_refused_fit_exits_2_with_one_line_naming_why(fake_appliance, tmp_path, capsys):
    fake_appliance.extra_wrench_next = {2: np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0])}
    code = main(["calibrate", "--data-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 2
    last = err.strip().splitlines()[-1]
    assert last.startswith("appliance calibrate: calibration refused, not saved: force residual")
    assert "residual |f| N" in out  # the per-pose table is still shown
    assert not (tmp_path / "calibration").exists()


@pytest.mark.parametrize("argv,message", [
    (["--poses", "2"], "poses must be at least 3"),
    (["--tilt-deg", "95"], "tilt must be in"),
    (["--samples", "3"], "samples must be at least 10"),
])
def test_bad_options_exit_2_before_anything_starts(fake_appliance, tmp_path, capsys, argv, message):
    code = main(["calibrate", "--data-dir", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert fake_appliance.instances == []


def test_a_robot_without_an_earlier_calibration_needs_its_frames(fake_appliance, tmp_path, capsys):
    config = tmp_path / "appliance.toml"
    config.write_text('[robot]\nhardware = "krc"\n')
    code = main(["calibrate", "--data-dir", str(tmp_path), "--config", str(config)])
    err = capsys.readouterr().err
    assert code == 2 and "sensor's pose on the robot's reported frame is not known" in err
    assert fake_appliance.instances == []
