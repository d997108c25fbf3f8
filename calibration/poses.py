"""Planning the static orientations of a tool-load calibration.

The fit (:mod:`calibration.tool_load`) needs gravity along at least three well-separated
directions in the sensor frame. Two sets:

- :func:`suggested_orientations`: gravity along each of the sensor's +-x, +-y, +-z, each by
  the smallest turn from the start (the best-conditioned set, condition number 1);
- :func:`cone_orientations`: for tools that cannot be turned upside down, tilts of
  ``tilt_deg`` evenly around the start direction.

:func:`plan_orientations` picks one set and dry-runs it through the fit with a nominal tool
before anything moves, so a set that cannot identify the tool is refused naming why.
Turning a sensor orientation into an arm pose is :meth:`WristFrames.base_flange_for_sensor_rotation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from calibration.errors import CalibrationError
from calibration.tool_load import (
    DEFAULT_MAX_CONDITION_NUMBER,
    GRAVITY_BASE_MPS2,
    ToolLoad,
    as_gravity,
    as_rotations,
    fit_tool_load,
)

PATTERNS = ("cone", "axes")
# Orientations within this angle (deg) of the start orientation count as the start itself.
SAME_ORIENTATION_DEG = 1.0
# A nominal tool used only to dry-run the fit on a planned set of orientations.
_NOMINAL_MASS_KG = 1.0
_NOMINAL_COM_SENSOR_M = (0.0, 0.0, 0.05)


@dataclass(frozen=True)
class CalibrationOrientation:
    """One suggested static pose of the guided procedure.

    ``rotation_relative``: rotation to apply in the start sensor frame, so the
    target is ``R_base_sensor = R_start @ rotation_relative``;
    ``gravity_direction_sensor``: the unit gravity direction the sensor then
    sees; ``tilt_deg``: how far the sensor turns from the start.
    """

    label: str
    rotation_relative: NDArray[np.float64]
    rotation_base_sensor: NDArray[np.float64]
    gravity_direction_sensor: NDArray[np.float64]
    tilt_deg: float


def _rotation_taking(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Smallest rotation R with R a = b, for unit vectors a and b."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0.0:
            return np.eye(3)
        # Opposite vectors: half turn about an axis perpendicular to a.
        axis = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()


def _start_gravity_direction(R_base_sensor_start: ArrayLike, gravity_base_mps2: ArrayLike):
    R0 = as_rotations(R_base_sensor_start)[0]
    g = as_gravity(gravity_base_mps2)
    return R0, R0.T @ (g / np.linalg.norm(g))


def suggested_orientations(
    R_base_sensor_start: ArrayLike, gravity_base_mps2: ArrayLike = GRAVITY_BASE_MPS2
) -> list[CalibrationOrientation]:
    """Six sensor orientations putting gravity along +x, -x, +y, -y, +z, -z of the sensor.

    Each is the smallest rotation from the start orientation that does so;
    turning them into reachable arm poses (and checking them) is the guided
    procedure's job (see :meth:`WristFrames.base_flange_for_sensor_rotation`).
    """
    R0, u0 = _start_gravity_direction(R_base_sensor_start, gravity_base_mps2)
    orientations = []
    axes = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
    for label, axis in axes.items():
        target = np.array(axis, dtype=float)
        R_rel = _rotation_taking(target, u0)
        orientations.append(
            CalibrationOrientation(
                label=label,
                rotation_relative=R_rel,
                rotation_base_sensor=R0 @ R_rel,
                gravity_direction_sensor=target.copy(),
                tilt_deg=float(np.degrees(Rotation.from_matrix(R_rel).magnitude())),
            )
        )
    return orientations


def cone_orientations(
    R_base_sensor_start: ArrayLike,
    tilt_deg: float = 45.0,
    count: int = 6,
    gravity_base_mps2: ArrayLike = GRAVITY_BASE_MPS2,
) -> list[CalibrationOrientation]:
    """``count`` orientations tilting the sensor by ``tilt_deg`` from the start, evenly around.

    For tools that cannot be turned upside down: the gravity directions lie
    on a cone around the start direction. Six at 30 deg give a regressor
    condition number of about 5, at 45 deg about 3 (the +-axis set: 1).
    """
    if not 0.0 < tilt_deg <= 90.0 or count < 3:
        raise CalibrationError(f"need 0 < tilt_deg <= 90 and count >= 3, got {tilt_deg} deg and {count}")
    R0, u0 = _start_gravity_direction(R_base_sensor_start, gravity_base_mps2)
    helper = np.eye(3)[int(np.argmin(np.abs(u0)))]
    e1 = np.cross(u0, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u0, e1)
    orientations = []
    for i, azimuth in enumerate(np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)):
        axis = np.cos(azimuth) * e1 + np.sin(azimuth) * e2
        R_rel = Rotation.from_rotvec(np.radians(tilt_deg) * axis).as_matrix()
        orientations.append(
            CalibrationOrientation(
                label=f"cone{i}",
                rotation_relative=R_rel,
                rotation_base_sensor=R0 @ R_rel,
                gravity_direction_sensor=R_rel.T @ u0,
                tilt_deg=float(tilt_deg),
            )
        )
    return orientations


def plan_orientations(
    R_base_sensor_start: ArrayLike,
    pattern: str = "cone",
    tilt_deg: float = 40.0,
    count: int = 6,
    max_condition_number: float = DEFAULT_MAX_CONDITION_NUMBER,
) -> list[CalibrationOrientation]:
    """The orientations to visit after the start one: ``count`` on the cone of ``tilt_deg``
    (pattern "cone"), or the +-axis set within ``tilt_deg`` of the start (pattern "axes").

    The planned set (with the start) is dry-run through the fit with a nominal tool;
    raises :class:`CalibrationError` naming why when it is too small, too parallel or badly
    conditioned to identify a tool.
    """
    R_start = as_rotations(R_base_sensor_start)[0]
    if pattern == "cone":
        planned = cone_orientations(R_start, tilt_deg, count)
    elif pattern == "axes":
        planned = [
            o for o in suggested_orientations(R_start)
            if SAME_ORIENTATION_DEG < o.tilt_deg <= tilt_deg + 1e-9
        ]
    else:
        raise CalibrationError(f"pattern must be one of {', '.join(PATTERNS)}, got {pattern!r}")
    rotations = np.stack([R_start] + [o.rotation_base_sensor for o in planned])
    nominal = ToolLoad(
        mass_kg=_NOMINAL_MASS_KG, com_sensor_m=np.array(_NOMINAL_COM_SENSOR_M), force_bias_n=np.zeros(3),
        torque_bias_nm=np.zeros(3), force_residual_rms_n=0.0, torque_residual_rms_nm=0.0,
        condition_number=1.0, pose_residuals=np.zeros((1, 6)), gravity_base_mps2=np.array(GRAVITY_BASE_MPS2),
    )
    try:
        fit_tool_load(rotations, nominal.static_wrench(rotations), max_condition_number=max_condition_number)
    except CalibrationError as exc:
        raise CalibrationError(
            f"the planned calibration poses cannot identify the tool ({len(rotations)} orientations, "
            f"pattern {pattern}, tilt {tilt_deg:g} deg): {exc}"
        ) from None
    return planned
