"""Run-time tool compensation: the contact wrench from the raw sensor wrench.

Per cycle, with the measured flange pose ``T_base_flange`` (from FRI's
``msrCartPos``, metres):

    R_base_sensor = R_base_flange R_flange_sensor
    g_s = R_base_sensor^T g_base
    f_contact = f - f_bias - m g_s
    t_contact = t - t_bias - c x (m g_s)

The model is static: the tool's inertial forces while the arm accelerates
are not removed (at 1 m/s^2 a 1.5 kg tool adds about 1.5 N).
Wrenches are ``[fx fy fz tx ty tz]`` in N and N*m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import CalibrationError
from calibration.frames import WristFrames, skew
from calibration.tool_load import ToolLoad


@dataclass(frozen=True)
class ContactWrench:
    """The same contact load in several frames (N, N*m).

    ``sensor``: sensor axes, torque about the sensor origin;
    ``tool``: tool axes, torque about the tool origin;
    ``base``: base axes, torque about the base origin;
    ``base_at_tool``: base axes, torque about the tool origin (what a
    force threshold along the table normal wants).
    """

    sensor: NDArray[np.float64]
    tool: NDArray[np.float64]
    base: NDArray[np.float64]
    base_at_tool: NDArray[np.float64]


class GravityCompensator:
    """Subtracts bias and tool weight; cheap enough for every 1 ms cycle
    (measured: about 4 us for the sensor frame, 20 us for all frames).
    :meth:`contact_wrench_batch` does N samples at once (the recorder's form).

    Inputs are not re-validated per cycle (frames and load are checked once
    at construction); only array shapes are checked.
    """

    def __init__(self, load: ToolLoad, frames: WristFrames) -> None:
        self._load = load
        self._frames = frames
        self._R_flange_sensor = frames.T_flange_sensor[:3, :3].copy()
        self._p_flange_sensor = frames.T_flange_sensor[:3, 3].copy()
        self._R_sensor_tool = frames.T_sensor_tool[:3, :3].copy()
        self._p_sensor_tool = frames.T_sensor_tool[:3, 3].copy()
        self._bias = np.concatenate((load.force_bias_n, load.torque_bias_nm))
        # np.cross costs ~10 us a call; products with fixed vectors go through skew matrices.
        self._p_sensor_tool_cross = skew(self._p_sensor_tool)

    @property
    def load(self) -> ToolLoad:
        return self._load

    @property
    def frames(self) -> WristFrames:
        return self._frames

    def contact_wrench_sensor(self, wrench_sensor: ArrayLike, R_base_sensor: ArrayLike) -> NDArray[np.float64]:
        """Contact wrench in the sensor frame from a raw wrench at a sensor orientation."""
        w = np.asarray(wrench_sensor, dtype=float)
        R = np.asarray(R_base_sensor, dtype=float)
        if w.shape != (6,) or R.shape != (3, 3):
            raise CalibrationError(
                f"need a 6-element wrench and a 3x3 rotation, got shapes {w.shape} and {R.shape}"
            )
        return w - self._bias - self._load.weight_wrench(R)

    def contact_wrench_batch(
        self, wrench_sensor: ArrayLike, R_base_flange: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """N samples: raw wrenches (N, 6) at flange orientations (N, 3, 3) to contact wrenches
        ``(sensor frame, base axes)`` (N, 6) each; the base-axes torque stays about the sensor origin."""
        w = np.asarray(wrench_sensor, dtype=float)
        R_bf = np.asarray(R_base_flange, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6 or R_bf.shape != (len(w), 3, 3):
            raise CalibrationError(f"need (N, 6) wrenches and (N, 3, 3) rotations, got shapes {w.shape} and {R_bf.shape}")
        R_base_sensor = R_bf @ self._R_flange_sensor
        sensor = w - self._bias - self._load.weight_wrench(R_base_sensor)
        return sensor, _rotated(sensor, R_base_sensor)

    def base_axes(self, wrench_sensor: ArrayLike, R_base_flange: ArrayLike) -> NDArray[np.float64]:
        """Sensor-frame wrenches (N, 6) re-expressed in base axes at flange orientations
        (N, 3, 3); the torque stays about the sensor origin."""
        return _rotated(np.asarray(wrench_sensor, dtype=float), np.asarray(R_base_flange, dtype=float) @ self._R_flange_sensor)

    def describe(self) -> dict:
        """The compensation's parameters as JSON values (for a recording's metadata)."""
        load = self._load
        return {
            "kind": "tool_load" if load.mass_kg != 0.0 else "bias_only",
            "mass_kg": float(load.mass_kg),
            "com_sensor_m": load.com_sensor_m.tolist(),
            "bias": self._bias.tolist(),
            "R_flange_sensor": self._R_flange_sensor.tolist(),
            "gravity_base_mps2": load.gravity_base_mps2.tolist(),
        }

    def contact_wrenches(self, wrench_sensor: ArrayLike, T_base_flange: ArrayLike) -> ContactWrench:
        """Contact wrench in sensor, tool and base frames from a raw wrench and the flange pose."""
        T = np.asarray(T_base_flange, dtype=float)
        if T.shape != (4, 4):
            raise CalibrationError(f"T_base_flange must be 4x4, got shape {T.shape}")
        R_base_sensor = T[:3, :3] @ self._R_flange_sensor
        p_base_sensor = T[:3, :3] @ self._p_flange_sensor + T[:3, 3]
        sensor = self.contact_wrench_sensor(wrench_sensor, R_base_sensor)
        f_s, t_s = sensor[:3], sensor[3:]
        # Torque about the tool origin, sensor axes: t_tool = t_s - p_sensor_tool x f_s.
        t_at_tool_s = t_s - self._p_sensor_tool_cross @ f_s
        tool = np.concatenate((self._R_sensor_tool.T @ f_s, self._R_sensor_tool.T @ t_at_tool_s))
        f_b = R_base_sensor @ f_s
        base = np.concatenate((f_b, R_base_sensor @ t_s + skew(p_base_sensor) @ f_b))
        base_at_tool = np.concatenate((f_b, R_base_sensor @ t_at_tool_s))
        return ContactWrench(sensor=sensor, tool=tool, base=base, base_at_tool=base_at_tool)


def _rotated(wrenches: NDArray[np.float64], rotations: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrenches (N, 6) re-expressed by rotations (N, 3, 3), same reference point."""
    return np.concatenate(
        (np.einsum("nij,nj->ni", rotations, wrenches[:, :3]), np.einsum("nij,nj->ni", rotations, wrenches[:, 3:])), axis=1
    )
