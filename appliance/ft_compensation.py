"""The F/T sensor's mounting, tool-load calibration and gravity compensation of a running
appliance (appliance/service.py Appliance, whose ``tare`` sets the bias used here): the
sensor frames, the newest calibration file, the compensator the recorder uses, and the
guided calibration."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from appliance.api import Progress
from appliance.calibration_procedure import robot_wrist_frames
from appliance.errors import UserError
from calibration.errors import CalibrationError
from calibration.frames import WristFrames
from calibration.store import latest_calibration
from calibration.gravity_compensation import GravityCompensator
from calibration.tool_load import bias_only_load


class FtCompensation:
    """Part of :class:`appliance.service.Appliance` (its config, data directory, calibration, bias and recorder)."""

    @property
    def wrist_frames(self) -> WristFrames:
        """The sensor's mounting in the frame the robot reports (flange -> sensor -> tool)."""
        return self._wrist

    def _wrist_frames(self) -> WristFrames:
        if self.emulation is not None:
            return self.emulation.wrist_frames()
        try:
            return robot_wrist_frames(self.config, self.data_dir)
        except UserError as exc:
            print(f"appliance: warning: {exc}; base-frame wrenches assume the sensor axes are the robot's", file=sys.stderr)
            return WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.eye(4))

    def load_calibration(self) -> None:
        """Use the newest calibration file under data_dir/calibration (if any)."""
        try:
            self.calibration = latest_calibration(self.data_dir / "calibration")
        except CalibrationError:
            self.calibration = None
            return
        load = self.calibration.tool_load
        self.ft_bias = np.concatenate([load.force_bias_n, load.torque_bias_nm])
        if self.recorder is not None:
            self.recorder.compensator = self._compensator()

    def _compensator(self) -> GravityCompensator:
        if self.calibration is None:
            # No tool load yet: remove the tare only, but turn the wrench into
            # base axes with the sensor's true mounting.
            return GravityCompensator(bias_only_load(self.ft_bias), self._wrist)
        load = dataclasses.replace(self.calibration.tool_load, force_bias_n=self.ft_bias[:3].copy(),
                                   torque_bias_nm=self.ft_bias[3:].copy())
        return GravityCompensator(load, self.calibration.frames)

    def calibrate(self, progress: Progress | None = None) -> dict:
        """The guided tool-load calibration (appliance/calibration_procedure.py) with the [calibration] settings."""
        from appliance.calibration_procedure import run_calibration

        self._require_running()
        report = (lambda event: progress(event.fraction, event.message)) if progress else None
        try:
            summary = run_calibration(self, self._wrist, self.data_dir, self.config.calibration_settings(),
                                      progress=report).summary()
        except UserError as exc:
            self.event_log.add("calibration", f"calibration failed: {exc}", "error")
            raise
        self.event_log.add("calibration", f"calibration saved: tool {summary['mass_kg']:.3g} kg "
                                          f"({Path(summary['file']).name})")
        return summary
