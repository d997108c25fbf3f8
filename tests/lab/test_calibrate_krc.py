"""`appliance calibrate` on hardware = "krc" against the black-box emulator in another process: the
sensor's mounting from [sensor] pose_in_robot_frame (the lab's drawing), every move over FRI, the
F/T sensor over socketcand; the fitted tool mass matches the emulated tool's. By default three
orientations around the cone (the fewest the fit accepts) besides the start, the fit itself being
unit-tested in tests/calibration; the slow run (make soak) takes the command's default six."""
import subprocess
import sys

import numpy as np
import pytest

from calibration.store import latest_calibration
from sim.arm_physics import ArmPhysics
from tests.support.blackbox import ROOT, krc_config, sensor_pose_in_robot_frame

pytestmark = pytest.mark.early  # minutes long: started first on the two workers (tests/conftest.py)


@pytest.mark.parametrize("poses", [3, pytest.param(6, marks=pytest.mark.slow, id="default-6-poses")])
def test_calibrate_on_a_krc(black_box, tmp_path, poses):
    emulator, port = black_box
    config = krc_config(tmp_path / "appliance.toml", port, emulator, scale=False)
    done = subprocess.run([sys.executable, "-m", "appliance.cli", "calibrate", "--poses", str(poses), "--samples", "200",
                           "--config", str(config), "--data-dir", str(tmp_path / "data")],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    record = latest_calibration(tmp_path / "data" / "calibration")
    assert done.stdout.strip().splitlines()[-1] == str(record.path)
    assert record.tool_load.mass_kg == pytest.approx(ArmPhysics("planing").tool_mass_kg(), rel=0.03)
    pose = np.asarray(sensor_pose_in_robot_frame())
    assert np.allclose(record.frames.T_flange_sensor[:3, 3], pose[:3], atol=1e-6)
    assert f"calibrate [{poses + 1}/{poses + 1}]" in done.stderr
