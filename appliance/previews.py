"""What each panel action that moves (or frees) the arm will do, before the operator confirms it.

Numbers come from the same plans the actions run: the calibration's planned
orientations and move speeds, the scripted demonstrator's stroke programme
for the board and seed, the link's safety limits for teach mode. Where a
number depends on a person (how long and where a hand guides the arm in
teach mode) the preview says so and names the limits that protect the robot.
"""
from __future__ import annotations

import math

import numpy as np

from appliance.api import MotionPreview
from appliance.errors import UserError

ACTIONS = ("mode:hold", "mode:teach", "mode:monitor", "calibrate", "scripted_demonstrator")


def _limits(app) -> tuple[tuple[str, str], ...]:
    limits = app.client.limits
    return (("speed limit", f"{app.client.max_speeds[0]:.3g} m/s"),
            ("e-stop at", f"{limits.stop_force_n:g} N measured contact force"))


def preview_action(app, action: str, **params) -> MotionPreview:
    """The preview of ``action`` (one of ACTIONS) on a started appliance ``app``."""
    if action == "mode:hold":
        return MotionPreview("Hold: Cartesian impedance around the pose the arm has now; it does not move by itself.",
                             0.0, 0.0, 0.0, details=(("stiffness", "the hold stiffness of the link"),))
    if action == "mode:monitor":
        return MotionPreview("Monitor: the KRC leaves command mode and keeps its own position control; "
                             "the appliance only watches.", 0.0, 0.0, 0.0)
    if action == "mode:teach":
        return MotionPreview(
            "Teach: gravity compensation with zero stiffness: the arm goes where a hand guides it, "
            "until you switch to Hold.", math.nan, math.nan, 0.0,
            details=(("duration", "as long as you guide it"), ("path", "where the hand takes it")) + _limits(app))
    if action == "calibrate":
        return _calibration_preview(app)
    if action == "scripted_demonstrator":
        return _demonstrator_preview(app, str(params.get("board", "A")), int(params.get("seed", 0)))
    raise UserError(f"no preview for {action!r}: one of {', '.join(ACTIONS)}")


def _calibration_preview(app) -> MotionPreview:
    from appliance.motion import rotation_angle_deg
    from calibration.errors import CalibrationError
    from calibration.poses import plan_orientations
    from drivers.fri.codec import frame_to_matrix

    s = app.config.calibration_settings()  # what Appliance.calibrate runs
    T_start = frame_to_matrix(app.client.status().msr_cart_pos)
    R_msr_sensor = app._wrist.T_flange_sensor[:3, :3]
    R_start_sensor = T_start[:3, :3] @ R_msr_sensor
    try:
        planned = plan_orientations(R_start_sensor, s.pattern, s.tilt_deg, s.poses, s.limits.max_condition_number)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    accel_m_s2 = 0.8 * app.client.limits.max_acceleration_m_s2

    def move_s(angle_deg: float, distance_m: float) -> float:  # as GuidedMotion._move_once plans them
        return max(0.5, 1.875 * math.radians(angle_deg) / s.speed_rad_s, 1.875 * distance_m / s.speed_m_s,
                   math.sqrt(5.774 * distance_m / accel_m_s2))

    dwell_s = s.settle_s + s.samples * app.config.robot.cycle_ms / 1000.0
    duration = 2 * move_s(0.0, s.lift_m) + dwell_s  # lift, measure the start, ... , lower again
    R_prev = R_start_sensor
    for o in planned:
        duration += move_s(rotation_angle_deg(R_prev, o.rotation_base_sensor), 0.0) + dwell_s
        R_prev = o.rotation_base_sensor
    duration += move_s(rotation_angle_deg(R_prev, R_start_sensor), 0.0)
    return MotionPreview(
        f"Guided F/T calibration: lift {100 * s.lift_m:.0f} cm, tilt the tool through {len(planned)} orientations "
        f"(up to {s.tilt_deg:g} deg) and measure {s.samples} samples at rest in each, then back to the start.",
        duration, 2 * s.lift_m, 0.0,
        details=(("turning", f"{sum(o.tilt_deg for o in planned):.0f} deg in all, at most "
                             f"{math.degrees(s.speed_rad_s):.0f} deg/s"),) + _limits(app))


def _demonstrator_preview(app, board: str, seed: int) -> MotionPreview:
    from sim.demonstrator import (CARRY_CLEARANCE_M, CARRY_SPEED_M_S, LIFT_HEIGHT_M, LIFT_S, SET_DOWN_S, SETTLE_S,
                                  HumanVariation)
    from sim.planing import PlaningInputError, demo_spec, preset
    from sim.planing_emulation import PlaningControl

    try:
        name = preset(board).name
    except PlaningInputError as exc:
        raise UserError(str(exc)) from None
    spec, var = demo_spec(name), HumanVariation.draw(seed)
    state = PlaningControl(app.emulator_control()).board_state(name, 0)
    near_end = np.asarray(state["near_end_world_m"], dtype=float)
    along, up = np.asarray(state["along_axis"], dtype=float), np.asarray(state["up_axis"], dtype=float)
    above = near_end + spec.start_along_m * along + CARRY_CLEARANCE_M * up
    here = app.client.status().msr_cart_pos.reshape(3, 4)[:, 3]
    carry_m = float(np.linalg.norm(above - here))
    travel_m = spec.travel_m * var.travel_factor
    stroke_s = spec.duration_s * var.duration_factor
    duration = max(0.3, 1.875 * carry_m / CARRY_SPEED_M_S) + SET_DOWN_S + SETTLE_S + stroke_s + LIFT_S + SETTLE_S
    return MotionPreview(
        f"Scripted demonstrator on board {name}: the emulated hand carries the plane {100 * carry_m:.0f} cm to "
        f"the board, planes one {100 * travel_m:.0f} cm stroke in {stroke_s:.1f} s and lifts it; the arm is in "
        "teach mode and the stroke is recorded.",
        duration, carry_m + CARRY_CLEARANCE_M + travel_m + LIFT_HEIGHT_M, spec.peak_force_n * var.peak_force_factor,
        details=_limits(app))
