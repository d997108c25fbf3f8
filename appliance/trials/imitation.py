"""Imitation of a planing demonstration (LEARNING.md 1, thesis 3.4.3): pose and force DMPs.

One canonical system drives position (3 DMPs), orientation and normal force
(1 DMP), 14 kernels each. Orientation is a unit-quaternion DMP by default
("quaternion", Ude et al. 2014) or the thesis' four per-component DMPs
("per_component", normalised after integration; 3 + 4 + 1 = 8 DMPs). The
demonstration is resampled onto the control clock ``t = k / rate_hz`` first,
so a policy rollout has exactly the robot's cycle.

Quaternions are scalar-first (w, x, y, z) at this module's boundary, as the
stroke runner takes them; the learning core uses scalar-last internally.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt

from appliance.errors import UserError
from appliance.learning.dmp import DMP, fit_dmp
from appliance.learning.quaternion_dmp import (PerComponentQuaternionDMP, QuaternionDMP,
                                               fit_per_component_quaternion_dmp, fit_quaternion_dmp,
                                               quaternion_conjugate, quaternion_log, quaternion_multiply)
from appliance.trials.stroke_runner import StrokeRunnerError, validated_rollout

ORIENTATION_ENCODINGS = ("quaternion", "per_component")


class DemonstrationError(UserError):
    """A demonstration that cannot be imitated; the message names the problem."""


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float)[:, [1, 2, 3, 0]]


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float)[:, [3, 0, 1, 2]]


def resampled_demonstration(demo: dict, rate_hz: float) -> dict[str, np.ndarray]:
    """The demonstration (rollout keys) on the uniform clock k / rate_hz from its first sample."""
    try:
        arrays = validated_rollout(demo)
    except StrokeRunnerError as error:
        raise DemonstrationError(str(error).replace("policy rollout", "demonstration")) from None
    t = arrays["t_s"] - arrays["t_s"][0]
    if not rate_hz > 0:
        raise DemonstrationError(f"control rate must be positive, got {rate_hz}")
    count = int(np.floor(t[-1] * rate_hz + 1e-9)) + 1
    if count < 20:
        raise DemonstrationError(f"demonstration lasts {t[-1]:.3f} s: too short to imitate (fewer than 20 cycles)")
    grid = np.arange(count) / rate_hz
    quats = arrays["quaternion_wxyz"].copy()
    flips = np.cumsum(np.einsum("ij,ij->i", quats[1:], quats[:-1]) < 0) % 2
    quats[1:][flips == 1] *= -1.0
    quats = np.column_stack([np.interp(grid, t, quats[:, j]) for j in range(4)])
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    return {"t_s": grid,
            "position_m": np.column_stack([np.interp(grid, t, arrays["position_m"][:, j]) for j in range(3)]),
            "quaternion_wxyz": quats,
            "normal_force_n": np.interp(grid, t, arrays["normal_force_n"])}


@dataclass
class PlaningPolicy:
    """Position DMP (3-D, metres), orientation DMP, normal-force DMP (1-D, newtons) on one clock.

    dt_s, n_steps: the control period and the number of samples of a rollout.
    fit_rmse: reproduction errors of the imitation (position_m, orientation_rad, normal_force_n).
    """
    position: DMP
    orientation: QuaternionDMP | PerComponentQuaternionDMP
    force: DMP
    dt_s: float
    n_steps: int
    fit_rmse: dict[str, float]
    _pose: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def orientation_encoding(self) -> str:
        return "quaternion" if isinstance(self.orientation, QuaternionDMP) else "per_component"

    @property
    def n_dmps(self) -> int:
        """Number of DMPs (transform systems): 3 + 1 + 1 with the quaternion DMP, 3 + 4 + 1 per component."""
        return 3 + (1 if self.orientation_encoding == "quaternion" else 4) + 1

    @property
    def force_weights(self) -> np.ndarray:
        """The force DMP's weights (1, N): what PI2 explores."""
        return self.force.weights.copy()

    def rollout(self, force_weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """A stroke to execute (rollout keys); the force DMP with ``force_weights`` (1, N) if
        given. Negative forces (lift) are clipped to 0: the sole can only push."""
        pose, quats = self._pose_rollout()
        force = self.force.rollout(self.dt_s, n_steps=self.n_steps, weights=force_weights).positions[:, 0]
        return {"t_s": np.arange(self.n_steps) * self.dt_s, "position_m": pose.copy(),
                "quaternion_wxyz": quats.copy(), "normal_force_n": np.clip(force, 0.0, None)}

    def _pose_rollout(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (T, 3), quaternions wxyz (T, 4)): the pose DMPs replay noiseless, so once."""
        if self._pose is None:
            pose = self.position.rollout(self.dt_s, n_steps=self.n_steps).positions
            if isinstance(self.orientation, QuaternionDMP):
                quats = self.orientation.rollout(self.dt_s, n_steps=self.n_steps)[1]
            else:
                quats = self.orientation.rollout(self.dt_s)[1][: self.n_steps]
            self._pose = (pose, xyzw_to_wxyz(quats))
        return self._pose

    def to_dict(self) -> dict:
        orientation = self.orientation.to_dict() if isinstance(self.orientation, QuaternionDMP) \
            else self.orientation.dmp.to_dict()
        return {"position": self.position.to_dict(), "orientation_encoding": self.orientation_encoding,
                "orientation": orientation, "force": self.force.to_dict(), "dt_s": self.dt_s,
                "n_steps": self.n_steps, "fit_rmse": self.fit_rmse}

    @classmethod
    def from_dict(cls, data: dict) -> "PlaningPolicy":
        orientation = QuaternionDMP.from_dict(data["orientation"]) if data["orientation_encoding"] == "quaternion" \
            else PerComponentQuaternionDMP(DMP.from_dict(data["orientation"]))
        return cls(DMP.from_dict(data["position"]), orientation, DMP.from_dict(data["force"]),
                   float(data["dt_s"]), int(data["n_steps"]), dict(data["fit_rmse"]))


def imitate(demo: dict, n_kernels: int = 14, orientation: str = "quaternion",
            rate_hz: float = 1000.0) -> tuple[PlaningPolicy, dict[str, np.ndarray]]:
    """Fit the planing policy to one demonstration; returns (policy, the resampled demonstration)."""
    if orientation not in ORIENTATION_ENCODINGS:
        raise DemonstrationError(f"orientation encoding must be one of {ORIENTATION_ENCODINGS}, got {orientation!r}")
    if n_kernels < 2:
        raise DemonstrationError(f"n_kernels must be at least 2, got {n_kernels}")
    samples = resampled_demonstration(demo, rate_hz)
    t = samples["t_s"]
    if samples["normal_force_n"].max() <= 0.5:
        raise DemonstrationError("the demonstration never presses on the board (normal force stays below 0.5 N)")
    position = fit_dmp(t, samples["position_m"], n_kernels)
    quats = wxyz_to_xyzw(samples["quaternion_wxyz"])
    orientation_dmp = fit_quaternion_dmp(t, quats, n_kernels) if orientation == "quaternion" \
        else fit_per_component_quaternion_dmp(t, quats, n_kernels)
    force = fit_dmp(t, samples["normal_force_n"], n_kernels)
    policy = PlaningPolicy(position, orientation_dmp, force, 1.0 / rate_hz, t.size, {})
    policy.fit_rmse = reproduction_rmse(policy.rollout(), samples)
    return policy, samples


def reproduction_rmse(rollout: dict, demo: dict) -> dict[str, float]:
    """RMS errors of a rollout against the demonstration: position (m), orientation angle (rad),
    normal force (N; the demonstration's force clipped at 0 like the rollout's)."""
    position = float(np.sqrt(np.mean(np.sum((rollout["position_m"] - demo["position_m"]) ** 2, axis=1))))
    relative = quaternion_multiply(wxyz_to_xyzw(rollout["quaternion_wxyz"]),
                                   quaternion_conjugate(wxyz_to_xyzw(demo["quaternion_wxyz"])))
    angle = 2.0 * np.linalg.norm(quaternion_log(relative), axis=1)
    force = rollout["normal_force_n"] - np.clip(demo["normal_force_n"], 0.0, None)
    return {"position_m": position, "orientation_rad": float(np.sqrt(np.mean(angle ** 2))),
            "normal_force_n": float(np.sqrt(np.mean(force ** 2)))}


def _low_pass(values: np.ndarray, t_s: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """Zero-phase second-order Butterworth low-pass of a uniformly sampled signal."""
    if len(values) < 16 or len(t_s) < 2:
        return values
    rate_hz = 1.0 / float(np.median(np.diff(t_s)))
    if cutoff_hz >= 0.5 * rate_hz:
        return values
    b, a = butter(2, cutoff_hz / (0.5 * rate_hz))
    return filtfilt(b, a, values)


def demo_arrays_from_episode(episode, normal_force_sign: float = 1.0, contact_height_m: float = 0.002,
                             margin_s: float = 0.03, cutoff_hz: float = 10.0) -> dict[str, np.ndarray]:
    """A recorded demonstration (recorder.reader.Episode) as demonstration arrays.

    Pose: the measured TCP pose. Normal force: the compensated, Kalman-filtered F/T force
    along base z (the recording's ``/ft/wrench/filtered_base``), ``normal_force_sign * fz``
    clipped at 0. The sensor reports the load the tool exerts
    on it (calibration/tool_load.py), so the board pushing the plane up reads as +z in a
    z-up base: sign +1; pass -1 for a setup whose base z points down. The force is
    low-pass filtered (zero-phase, ``cutoff_hz``) first: contact chatter and sensor
    noise are not part of the skill, and the DMP fit differentiates.

    Only the stroke is imitated: the samples where the sole is within
    ``contact_height_m`` of its lowest height (on the board; the board is level),
    plus ``margin_s`` either side. Carrying the plane to the board and lifting it
    off are the operator's, not the skill; a force threshold would be fooled by
    the tool's inertia while it is carried.
    """
    t = np.asarray(episode.krc_t_s, dtype=float)  # the robot's clock (in lockstep the host's runs otherwise)
    force = np.clip(_low_pass(normal_force_sign * np.asarray(episode.wrench_ft_filtered_base)[:, 2], t, cutoff_hz), 0.0, None)
    height = np.asarray(episode.position_m, dtype=float)[:, 2]
    keep = slice(None)
    if len(height):
        on_board = np.flatnonzero(height <= height.min() + contact_height_m)
        first = int(np.searchsorted(t, t[on_board[0]] - margin_s))
        last = int(np.searchsorted(t, t[on_board[-1]] + margin_s, side="right"))
        keep = slice(first, last)
    if len(t[keep]) < 3 or not force[keep].max(initial=0.0) > 0.0:
        raise DemonstrationError("the demonstration has no stroke: the plane never pressed on the board")
    return {"t_s": t[keep] - t[keep][0], "position_m": np.asarray(episode.position_m, dtype=float)[keep],
            "quaternion_wxyz": xyzw_to_wxyz(episode.quaternion_xyzw)[keep], "normal_force_n": force[keep]}
