"""`appliance calibrate`: identify the tool load on the wrist F/T sensor.

    appliance calibrate [--poses N] [--tilt-deg D] [--samples N] [--pattern cone|axes]
                        [--lift-m M] [--data-dir DIR]

Starts the appliance (the emulator in lockstep unless a robot is
configured), holds the pose, moves through the calibration orientations
(appliance/calibration_procedure.py), prints the per-pose residuals and saves a dated
calibration file under DIR/calibration/. A fit that fails the quality
limits is not saved: exit 2 with a one-line reason.

Frames: with the emulator, the sensor's pose in the reported TCP frame comes
from the model. With a robot, from the newest calibration file for that
sensor in DIR/calibration/ (there is no configuration setting for it yet).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from appliance.calibration_procedure import (
    PATTERNS,
    CalibrationRefused,
    CalibrationSettings,
    PoseMeasurement,
    Progress,
    robot_wrist_frames,
    run_calibration,
)
from appliance import emulation
from appliance.config import resolve_data_dir
from appliance.errors import UserError
from appliance.service import Appliance
from calibration.tool_load import ToolLoad

_DEFAULTS = CalibrationSettings()


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="identify the tool's mass, centre of mass and F/T biases; save a dated calibration file",
        description="Move the arm (hold stiffness, checked motions) through several static orientations, "
                    "average the F/T sensor at each, fit mass / centre of mass / biases and save the result "
                    "unless its residuals are too large.",
    )
    p.add_argument("--poses", type=int, default=None, metavar="N",
                   help=f"orientations around the cone besides the start one (default: [calibration] poses, "
                        f"{_DEFAULTS.poses})")
    p.add_argument("--tilt-deg", type=float, default=None, metavar="D",
                   help=f"cone tilt from the start orientation; axes: the largest tilt allowed (default: "
                        f"[calibration] tilt_deg, {_DEFAULTS.tilt_deg:g})")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help=f"F/T samples averaged per orientation (default: [calibration] samples, {_DEFAULTS.samples})")
    p.add_argument("--pattern", choices=PATTERNS, default=_DEFAULTS.pattern,
                   help="cone: tilt evenly around the start; axes: gravity along the sensor's +-x, +-y, +-z "
                        "where within --tilt-deg")
    p.add_argument("--lift-m", type=float, default=None, metavar="M",
                   help=f"first lift the tool this far (base +z, m) clear of the table (default: [calibration] "
                        f"lift_m, {_DEFAULTS.lift_m:g})")


def _print_progress(event: Progress) -> None:
    where = f"[{min(event.pose_index + 1, event.pose_count)}/{event.pose_count}]" if event.pose_count else "[-]"
    label = f" {event.label}" if event.label else ""
    print(f"calibrate {where}{label}: {event.message}", file=sys.stderr, flush=True)


def _print_poses(poses: list[PoseMeasurement], load: ToolLoad | None) -> None:
    print(f"{'pose':>8} {'tilt_err_deg':>12} {'fx_N':>9} {'fy_N':>9} {'fz_N':>9} {'tx_Nm':>9} {'ty_Nm':>9} {'tz_Nm':>9}"
          + ("  residual |f| N  |t| Nm" if load is not None else ""))
    for i, pose in enumerate(poses):
        line = f"{pose.label:>8} {pose.target_error_deg:12.2f} " + " ".join(f"{v:9.3f}" for v in pose.wrench.mean)
        if load is not None:
            r = load.pose_residuals[i]
            line += f"  {np.linalg.norm(r[:3]):14.4f} {np.linalg.norm(r[3:]):7.5f}"
        print(line)


def _print_fit(load: ToolLoad) -> None:
    c = 1000.0 * load.com_sensor_m
    print(f"mass            {load.mass_kg:.4f} kg")
    print(f"centre of mass  [{c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}] mm (sensor frame)")
    print(f"force bias      {np.array2string(load.force_bias_n, precision=3)} N")
    print(f"torque bias     {np.array2string(load.torque_bias_nm, precision=4)} N*m")
    print(f"residuals       {load.force_residual_rms_n:.4f} N rms, {load.torque_residual_rms_nm:.5f} N*m rms, "
          f"condition number {load.condition_number:.1f}")


def run(args: argparse.Namespace) -> int:
    config = args.app_config
    given = {"poses": args.poses, "tilt_deg": args.tilt_deg, "samples": args.samples, "lift_m": args.lift_m}
    settings = dataclasses.replace(config.calibration_settings(), pattern=args.pattern,
                                   **{key: value for key, value in given.items() if value is not None})
    problems = settings.problems()
    if problems:
        raise UserError("; ".join(problems))
    data_dir = resolve_data_dir(args.data_dir)
    if not emulation.configured(config):
        robot_wrist_frames(config, data_dir)  # refused here, before anything starts, when not known
    with Appliance(config, data_dir, lockstep=True) as app:  # lockstep: the emulator only
        app.set_mode("hold")
        app.wait_connected()
        try:
            result = run_calibration(app, app.wrist_frames, data_dir, settings, progress=_print_progress)
        except CalibrationRefused as refusal:
            _print_poses(refusal.poses, refusal.tool_load)
            if refusal.tool_load is not None:
                _print_fit(refusal.tool_load)
            print(f"appliance calibrate: {refusal}", file=sys.stderr)
            return 2
    _print_poses(result.poses, result.tool_load)
    _print_fit(result.tool_load)
    print(result.record.path)
    return 0
