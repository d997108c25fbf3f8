"""Tool-load identification on the wrist (Kubus, Kroeger, Wahl, IROS 2008).

Static model in the sensor frame, for a pose with base->sensor rotation
``R_base_sensor`` (from the measured flange pose and the fixed flange->sensor
rotation, see :class:`calibration.frames.WristFrames`):

    g_s = R_base_sensor^T g_base                 (gravity, m/s^2)
    f   = f_bias + m g_s                         (N)
    t   = t_bias + c x (m g_s) = t_bias - [g_s]x (m c)   (N*m, about the sensor origin)

which is linear in ``x = [m, m cx, m cy, m cz, fbx, fby, fbz, tbx, tby, tbz]``:
one 6x10 regressor per static pose, stacked over poses, solved by least
squares. ``m`` in kg, ``c`` (centre of mass, sensor frame) in metres. The
model is static: hold each pose still while averaging.

Sign convention: the sensor reports the load the tool exerts on it, so a
hanging mass reads ``+m g_s``. A sensor wired or configured the other way
fits a negative mass; :func:`check_known_mass` catches that.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import CalibrationError, FitQualityError
from calibration.frames import skew

STANDARD_GRAVITY_MPS2 = 9.80665
GRAVITY_BASE_MPS2 = (0.0, 0.0, -STANDARD_GRAVITY_MPS2)  # base z normal to the table, up

# Poses whose gravity directions (sensor frame) differ by less than this count as one.
DEFAULT_MIN_DIRECTION_SEPARATION_DEG = 10.0
# Condition number of the column-normalised stacked regressor: the six
# +-axis poses give 1.0, three orthogonal ones 2.4, six poses tilted 30 deg
# around a cone 5.1, 10 deg 16, 5 deg 32 (mass and force bias, centre of
# mass and torque bias then become hard to tell apart).
DEFAULT_MAX_CONDITION_NUMBER = 20.0


@dataclass(frozen=True)
class ToolLoad:
    """Identified tool load, all in the sensor frame.

    ``force_residual_rms_n`` / ``torque_residual_rms_nm``: root mean square
    over poses of the magnitude of the force / torque residual of the fit;
    ``pose_residuals`` holds each pose's residual ``[fx .. tz]`` (N, N*m).
    ``condition_number``: of the column-normalised stacked regressor.
    ``gravity_base_mps2``: the gravity vector in the base frame used in the fit.
    """

    mass_kg: float
    com_sensor_m: NDArray[np.float64]
    force_bias_n: NDArray[np.float64]
    torque_bias_nm: NDArray[np.float64]
    force_residual_rms_n: float
    torque_residual_rms_nm: float
    condition_number: float
    pose_residuals: NDArray[np.float64]
    gravity_base_mps2: NDArray[np.float64]

    @property
    def pose_count(self) -> int:
        return int(self.pose_residuals.shape[0])

    @property
    def mass_moment_kgm(self) -> NDArray[np.float64]:
        """``m c`` in kg*m (sensor frame)."""
        return self.mass_kg * self.com_sensor_m

    def weight_wrench(self, R_base_sensor: ArrayLike) -> NDArray[np.float64]:
        """The tool's weight as the sensor reads it at this orientation, biases left out:
        ``[m g_s, c x (m g_s)]`` (N, N*m); broadcasts over (..., 3, 3). The one place the
        static model is evaluated: the tare (:mod:`calibration.tare`) and the run-time
        compensation (:mod:`calibration.gravity_compensation`) subtract it."""
        weight = self.mass_kg * gravity_in_sensor(R_base_sensor, self.gravity_base_mps2)
        return np.concatenate((weight, weight @ self._com_cross_transposed), axis=-1)

    def static_wrench(self, R_base_sensor: ArrayLike) -> NDArray[np.float64]:
        """Wrench the sensor reads with no contact at this orientation (N, N*m)."""
        return np.concatenate((self.force_bias_n, self.torque_bias_nm)) + self.weight_wrench(R_base_sensor)

    @cached_property
    def _com_cross_transposed(self) -> NDArray[np.float64]:
        # c x w = [c]x w, as rows: w @ [c]x^T (np.cross costs ~10 us a call on 3-vectors)
        return skew(self.com_sensor_m).T


def bias_only_load(bias: ArrayLike, gravity_base_mps2: ArrayLike = GRAVITY_BASE_MPS2) -> ToolLoad:
    """A load of zero mass that only removes ``bias`` ``[fx fy fz tx ty tz]`` (N, N*m): a tare
    without a tool-load fit (the tool's weight then sits in the bias, right near the tare's
    orientation only)."""
    b = np.asarray(bias, dtype=float)
    if b.shape != (6,) or not np.all(np.isfinite(b)):
        raise CalibrationError(f"a bias is 6 finite values [fx .. tz], got shape {b.shape}")
    return ToolLoad(
        mass_kg=0.0, com_sensor_m=np.zeros(3), force_bias_n=b[:3].copy(), torque_bias_nm=b[3:].copy(),
        force_residual_rms_n=0.0, torque_residual_rms_nm=0.0, condition_number=float("nan"),
        pose_residuals=np.zeros((0, 6)), gravity_base_mps2=as_gravity(gravity_base_mps2),
    )


def as_rotations(rotations: ArrayLike) -> NDArray[np.float64]:
    R = np.asarray(rotations, dtype=float)
    if R.ndim == 2:
        R = R[None]
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise CalibrationError(f"rotations must have shape (K, 3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise CalibrationError("rotations contain NaN or infinite values")
    orthonormal = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max(axis=(1, 2)) < 1e-4
    if not np.all(orthonormal) or np.any(np.linalg.det(R) < 0.0):
        bad = np.flatnonzero(~orthonormal | (np.linalg.det(R) < 0.0)).tolist()
        raise CalibrationError(f"rotations at indices {bad} are not proper rotation matrices")
    return R


def as_gravity(gravity_base_mps2: ArrayLike) -> NDArray[np.float64]:
    g = np.asarray(gravity_base_mps2, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1.0:
        raise CalibrationError(f"gravity must be a finite 3-vector in m/s^2 (|g| about 9.81), got {g.tolist()}")
    return g


def gravity_in_sensor(R_base_sensor: ArrayLike, gravity_base_mps2: ArrayLike = GRAVITY_BASE_MPS2) -> NDArray[np.float64]:
    """``g_s = R_base_sensor^T g_base`` (m/s^2); broadcasts over (K, 3, 3)."""
    R = np.asarray(R_base_sensor, dtype=float)
    return np.einsum("...ji,j->...i", R, np.asarray(gravity_base_mps2, dtype=float))


def pose_regressor(gravity_sensor_mps2: ArrayLike) -> NDArray[np.float64]:
    """The 6x10 regressor of one pose: ``wrench = A @ [m, m c, f_bias, t_bias]``."""
    g = np.asarray(gravity_sensor_mps2, dtype=float)
    A = np.zeros((6, 10))
    A[:3, 0] = g
    A[:3, 4:7] = np.eye(3)
    A[3:, 1:4] = -skew(g)
    A[3:, 7:10] = np.eye(3)
    return A


def count_distinct_directions(gravity_sensor: ArrayLike, min_separation_deg: float) -> int:
    """Number of clusters of gravity directions at least ``min_separation_deg`` apart."""
    units = np.asarray(gravity_sensor, dtype=float)
    units = units / np.linalg.norm(units, axis=1, keepdims=True)
    cos_limit = np.cos(np.radians(min_separation_deg))
    representatives: list[NDArray[np.float64]] = []
    for u in units:
        if all(float(u @ r) < cos_limit for r in representatives):
            representatives.append(u)
    return len(representatives)


def fit_tool_load(
    rotations_base_sensor: ArrayLike,
    wrenches_sensor: ArrayLike,
    gravity_base_mps2: ArrayLike = GRAVITY_BASE_MPS2,
    min_direction_separation_deg: float = DEFAULT_MIN_DIRECTION_SEPARATION_DEG,
    max_condition_number: float = DEFAULT_MAX_CONDITION_NUMBER,
) -> ToolLoad:
    """Fit mass, centre of mass and biases from K static poses.

    ``rotations_base_sensor``: (K, 3, 3) base->sensor rotations; ``wrenches_sensor``:
    (K, 6) averaged wrenches (N, N*m) at those poses. Raises
    :class:`CalibrationError` naming why when the set is ill-posed (fewer than
    3 orientations, gravity directions that are nearly parallel, poor
    conditioning).
    """
    R = as_rotations(rotations_base_sensor)
    w = np.asarray(wrenches_sensor, dtype=float)
    if w.shape != (R.shape[0], 6):
        raise CalibrationError(f"need one wrench (6 values) per rotation: {R.shape[0]} rotations, wrenches shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise CalibrationError("wrenches contain NaN or infinite values")
    g = as_gravity(gravity_base_mps2)
    if R.shape[0] < 3:
        raise CalibrationError(
            f"tool-load identification needs at least 3 static orientations with non-parallel gravity, got {R.shape[0]}"
        )
    g_s = gravity_in_sensor(R, g)
    distinct = count_distinct_directions(g_s, min_direction_separation_deg)
    if distinct < 3:
        raise CalibrationError(
            f"only {distinct} distinct gravity direction(s) in the sensor frame among {R.shape[0]} poses "
            f"(directions within {min_direction_separation_deg:g} deg count as one): need at least 3 "
            "non-parallel ones, i.e. tilt the sensor about different axes"
        )
    A = np.vstack([pose_regressor(gk) for gk in g_s])
    column_norms = np.linalg.norm(A, axis=0)
    A_normalised = A / column_norms
    condition = float(np.linalg.cond(A_normalised))
    if condition > max_condition_number:
        raise CalibrationError(
            f"regressor condition number {condition:.1f} exceeds {max_condition_number:g}: the gravity directions "
            "are too close together for the centre of mass and torque bias to be separable; spread the poses wider"
        )
    y = w.reshape(-1)
    x = np.linalg.lstsq(A_normalised, y, rcond=None)[0] / column_norms
    residuals = (y - A @ x).reshape(-1, 6)
    mass = float(x[0])
    if abs(mass) < 1e-9:
        raise CalibrationError("fitted mass is zero: no tool load is observable, the centre of mass is undefined")
    return ToolLoad(
        mass_kg=mass,
        com_sensor_m=x[1:4] / mass,
        force_bias_n=x[4:7].copy(),
        torque_bias_nm=x[7:10].copy(),
        force_residual_rms_n=float(np.sqrt(np.mean(np.sum(residuals[:, :3] ** 2, axis=1)))),
        torque_residual_rms_nm=float(np.sqrt(np.mean(np.sum(residuals[:, 3:] ** 2, axis=1)))),
        condition_number=condition,
        pose_residuals=residuals,
        gravity_base_mps2=g.copy(),
    )


@dataclass(frozen=True)
class QualityLimits:
    """Limits a fit must meet to be used or saved.

    Defaults: residuals at half the compensation target of 0.5 N / 0.05 N*m,
    so a fit that passes leaves margin for the run-time error budget.
    """

    max_force_residual_rms_n: float = 0.25
    max_torque_residual_rms_nm: float = 0.025
    max_condition_number: float = DEFAULT_MAX_CONDITION_NUMBER
    min_pose_count: int = 3


def fit_quality_problems(load: ToolLoad, limits: QualityLimits = QualityLimits()) -> list[str]:
    """Reasons why a fit is not good enough; empty when it passes."""
    problems = []
    if load.force_residual_rms_n > limits.max_force_residual_rms_n:
        worst = int(np.argmax(np.linalg.norm(load.pose_residuals[:, :3], axis=1)))
        problems.append(
            f"force residual {load.force_residual_rms_n:.3f} N rms exceeds {limits.max_force_residual_rms_n:g} N "
            f"(worst at pose {worst}: was the tool touching something, a cable pulling, the arm moving?)"
        )
    if load.torque_residual_rms_nm > limits.max_torque_residual_rms_nm:
        worst = int(np.argmax(np.linalg.norm(load.pose_residuals[:, 3:], axis=1)))
        problems.append(
            f"torque residual {load.torque_residual_rms_nm:.4f} N*m rms exceeds {limits.max_torque_residual_rms_nm:g} N*m "
            f"(worst at pose {worst})"
        )
    if load.condition_number > limits.max_condition_number:
        problems.append(
            f"condition number {load.condition_number:.1f} exceeds {limits.max_condition_number:g}: poses too similar"
        )
    if load.pose_count < limits.min_pose_count:
        problems.append(f"only {load.pose_count} poses, need at least {limits.min_pose_count}")
    if load.mass_kg <= 0.0:
        problems.append(
            f"fitted mass {load.mass_kg:.4f} kg is not positive: the sensor's force sign or the frames are inverted"
        )
    return problems


def require_fit_quality(load: ToolLoad, limits: QualityLimits = QualityLimits()) -> None:
    """Raise :class:`FitQualityError` listing every reason the fit fails the limits."""
    problems = fit_quality_problems(load, limits)
    if problems:
        raise FitQualityError("tool-load fit rejected: " + "; ".join(problems))


def check_known_mass(load: ToolLoad, known_mass_kg: float, relative_tolerance: float = 0.05) -> None:
    """Sign and scale check against a known mass (e.g. a calibration weight alone).

    Raises :class:`CalibrationError` if the fitted mass is negative (sensor
    sign opposite to the model) or off by more than ``relative_tolerance``.
    """
    if known_mass_kg <= 0.0:
        raise CalibrationError(f"the known mass must be positive, got {known_mass_kg} kg")
    error = (load.mass_kg - known_mass_kg) / known_mass_kg
    if load.mass_kg < 0.0 and abs(-load.mass_kg - known_mass_kg) <= relative_tolerance * known_mass_kg:
        raise CalibrationError(
            f"fitted mass {load.mass_kg:.4f} kg is the known {known_mass_kg:g} kg with the wrong sign: the sensor "
            "reports the opposite force direction from the model f = f_bias + m g_s (check the sensor's "
            "calibration matrix sign or the flange->sensor rotation)"
        )
    if abs(error) > relative_tolerance:
        raise CalibrationError(
            f"fitted mass {load.mass_kg:.4f} kg differs from the known {known_mass_kg:g} kg by {100 * error:+.1f} % "
            f"(tolerance {100 * relative_tolerance:g} %): check the counts-per-unit, the frames, or the poses"
        )
