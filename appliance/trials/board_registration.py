"""Finding a clamped board by touching it: guarded contacts, a fitted plane, the board frame.

The operator clamps the board and parks the plane over its middle, sole down,
its toe pointing along the grain, and confirms. The appliance then:

1. searches the surface straight down the tool's normal (its z axis) at
   ``search_speed_m_s`` until the contact force along it passes
   ``contact_threshold_n`` (appliance/motion.py guarded_move), and backs off
   ``back_off_m``;
2. probes three more points (``probe_along_m`` ahead, and behind on either
   side ``probe_across_m`` off the centre line) the same way, slower;
3. fits a plane through the contacts (least squares), and refuses a board
   tilted more than ``max_tilt_deg`` from the base's horizontal, a surface
   farther than ``max_flatness_m`` from its plane at any probe (not flat, not
   clamped, or something lying on it), or a board whose corners lie outside
   the workspace limits;
4. returns a :class:`appliance.api.BoardFrame`: up = the plane's normal, the
   grain = the tool's toe axis (+y of the lab's TCP frame) laid into the
   plane, the centre = the first contact; the extent is the board's nominal
   size (the preset), placed there.

Contact force: the F/T sensor's compensated wrench in base axes (the external
force on the tool) projected on the normal; without a sensor the KRC's
estimate (estExtTcpFT). Units: metres, newtons, degrees where named.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from appliance.api import BoardFrame
from appliance.errors import UserError
from appliance.motion import CheckedMotion, Contact, MotionError

TOOL_TOE_AXIS = 1  # the plane's toe (stroke direction) is the TCP frame's +y in this lab's tool definition


class RegistrationRefused(UserError):
    """The board could not be registered, or is not fit to plane; the message says why and what to do."""


@dataclass(frozen=True)
class RegistrationSettings:
    search_travel_m: float = 0.15  # how far below the parked pose to look for the surface
    search_speed_m_s: float = 0.03
    probe_speed_m_s: float = 0.02
    contact_threshold_n: float = 5.0
    back_off_m: float = 0.02  # above a contact before moving on: clears a board tilted to the limit
    probe_along_m: float = 0.15  # at most; and at most 30 % of the board's length
    probe_across_m: float = 0.08  # at most; and at most 30 % of its width
    probe_depth_m: float = 0.012  # below the plane through the first contact
    max_tilt_deg: float = 5.0
    max_flatness_m: float = 0.0015
    approach_height_m: float = 0.04  # where the arm waits above the board when done
    move_speed_m_s: float = 0.25


def fit_plane(points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane through (n, 3) points: (centroid, unit normal, signed distances)."""
    points = np.asarray(points_m, dtype=float)
    if points.shape[0] < 3:
        raise RegistrationRefused(f"a plane needs at least 3 contact points, got {points.shape[0]}")
    centroid = points.mean(axis=0)
    _, singular, vt = np.linalg.svd(points - centroid)
    if singular[1] < 1e-6:
        raise RegistrationRefused("the contact points lie on a line: the plane cannot be fitted")
    normal = vt[2]
    return centroid, normal, (points - centroid) @ normal


def contact_force_along(app, samples: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Per cycle sample, the external force on the tool along ``axis`` (base frame, N).

    From the F/T sensor (compensated, base axes) where the sample carries a reading (NaN
    elsewhere); from the KRC's estimate when no sensor is connected.
    """
    axis = np.asarray(axis, dtype=float)
    frames = samples["msr_cart_pos"].reshape(-1, 3, 4)
    if app.client.status().ft_connected:
        force = np.full(len(samples), np.nan)
        valid = samples["ft_valid"] == 1
        if valid.any():
            _, base = app.recorder.compensator.contact_wrench_batch(samples["ft_wrench"][valid], frames[valid][:, :, :3])
            force[valid] = base[:, :3] @ axis
        return force
    tcp_force = samples["est_ext_tcp_ft"][:, :3]
    return np.einsum("nij,nj->ni", frames[:, :, :3], tcp_force) @ axis


def register_board(app, length_m: float, width_m: float, settings: RegistrationSettings = RegistrationSettings(),
                   say: Callable[[str], None] = lambda message: None) -> BoardFrame:
    """Register the board under the parked tool (module docstring); the arm ends above its centre."""
    s = settings
    mover = CheckedMotion(app, speed_m_s=s.move_speed_m_s)
    parked = mover.measured_pose()
    down = -parked[:3, 2]
    toe = parked[:3, TOOL_TOE_AXIS]

    def touch(speed: float, travel: float, what: str) -> Contact:
        try:
            return mover.guarded_move(down, travel, speed, s.contact_threshold_n,
                                      lambda samples: contact_force_along(app, samples, -down), what)
        except MotionError as exc:
            raise RegistrationRefused(f"board registration: {exc}") from None

    def move(T: np.ndarray, what: str) -> None:
        try:
            mover.move_to(T, what)
        except MotionError as exc:
            raise RegistrationRefused(f"board registration: {exc}") from None

    say(f"searching the surface below the tool (up to {100 * s.search_travel_m:.0f} cm down)")
    first = touch(s.search_speed_m_s, s.search_travel_m, "the search for the board's surface")
    say(f"surface found {1000 * first.travel_m:.0f} mm below the parked pose ({first.force_n:.1f} N)")
    above_first = first.pose.copy()
    above_first[:3, 3] -= s.back_off_m * down
    move(above_first, "the back-off from the surface")
    side = np.cross(-down, toe)
    along = min(s.probe_along_m, 0.3 * length_m)
    across = min(s.probe_across_m, 0.3 * width_m)
    contacts = [first.pose[:3, 3]]
    for number, (a, c) in enumerate(((along, 0.0), (-along, across), (-along, -across)), start=2):
        over = above_first.copy()
        over[:3, 3] += a * toe + c * side
        move(over, f"over probe point {number}")
        contact = touch(s.probe_speed_m_s, s.back_off_m + s.probe_depth_m, f"probe {number}")
        say(f"probe {number}: contact {1000 * (contact.travel_m - s.back_off_m):+.1f} mm from the first's height")
        contacts.append(contact.pose[:3, 3])
        back = contact.pose.copy()
        back[:3, 3] -= s.back_off_m * down
        move(back, f"the back-off from probe {number}")
    frame = board_frame_from_contacts(np.array(contacts), toe, length_m, width_m, s)
    check_in_workspace(frame, app.client.limits, s.approach_height_m)
    rest = above_first.copy()
    rest[:3, 3] = frame.origin_m + 0.5 * length_m * frame.along_axis + s.approach_height_m * frame.up_axis
    move(rest, "above the board")
    say(f"board registered: surface at z = {1000 * frame.origin_m[2]:.1f} mm, tilt {frame.tilt_deg:.2f} deg, "
        f"flat within {1000 * frame.flatness_m:.2f} mm")
    return frame


def board_frame_from_contacts(points_m: np.ndarray, toe_axis: np.ndarray, length_m: float, width_m: float,
                              settings: RegistrationSettings = RegistrationSettings()) -> BoardFrame:
    """The board frame of contact points (the first at the board's centre); refuses a tilted
    or uneven board (RegistrationRefused)."""
    centroid, normal, distances = fit_plane(points_m)
    if normal[2] < 0:
        normal = -normal
        distances = -distances
    tilt = math.degrees(math.acos(min(1.0, float(normal[2]))))
    if tilt > settings.max_tilt_deg:
        raise RegistrationRefused(f"the board is tilted {tilt:.1f} deg from level (limit {settings.max_tilt_deg:g} "
                                  "deg): level the bench or the clamping and register again")
    worst = int(np.argmax(np.abs(distances)))
    if abs(distances[worst]) > settings.max_flatness_m:
        raise RegistrationRefused(f"the probed surface is not flat: contact {worst + 1} lies "
                                  f"{1000 * distances[worst]:+.1f} mm off the fitted plane (limit "
                                  f"{1000 * settings.max_flatness_m:g} mm): is the board clamped flat, and nothing "
                                  "lying on it? Register again")
    along = np.asarray(toe_axis, dtype=float) - (np.asarray(toe_axis, dtype=float) @ normal) * normal
    if np.linalg.norm(along) < 0.5:
        raise RegistrationRefused("the tool's toe points into the board: park the plane sole down, toe along the grain")
    along /= np.linalg.norm(along)
    across = np.cross(normal, along)
    centre = points_m[0] - ((points_m[0] - centroid) @ normal) * normal
    return BoardFrame(origin_m=centre - 0.5 * length_m * along, along_axis=along, across_axis=across,
                      up_axis=normal, length_m=float(length_m), width_m=float(width_m), tilt_deg=tilt,
                      flatness_m=float(np.abs(distances).max()), points_m=np.asarray(points_m, dtype=float),
                      method="probe")


def check_in_workspace(frame: BoardFrame, limits, clearance_m: float) -> None:
    """RegistrationRefused unless the board's corners (and the air above them) lie in the workspace."""
    low, high = np.asarray(limits.workspace_min_m), np.asarray(limits.workspace_max_m)
    for name, corner in zip(("near-left", "near-right", "far-right", "far-left"), frame.corners_m()):
        for point in (corner, corner + clearance_m * frame.up_axis):
            if np.any(point < low) or np.any(point > high):
                raise RegistrationRefused(
                    f"the board's {name} corner at {np.round(1000 * point).astype(int).tolist()} mm lies outside the "
                    f"workspace limits {list(low)}..{list(high)} m: move the board (or the [limits] box) and "
                    "register again")
