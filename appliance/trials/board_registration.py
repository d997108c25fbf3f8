"""Finding a clamped board by touching it: guarded contacts, a fitted plane, the board's extent.

The operator clamps the board, parks the plane over its middle, sole down,
its toe pointing along the grain, and confirms. The appliance then:

1. searches the surface straight down the tool's normal (its z axis) at
   ``search_speed_m_s`` until the contact force along it passes
   ``contact_threshold_n`` (appliance/motion.py guarded_move), and backs off;
2. probes three more points (ahead, and behind on either side of the first)
   the same way, slower;
3. fits a plane through the contacts (least squares), and refuses a board
   tilted more than ``max_tilt_deg`` from the base's horizontal, a surface
   farther than ``max_flatness_m`` from its plane at any contact (not flat,
   not clamped, or something lying on it), or a board whose corners lie
   outside the workspace limits;
4. finds the board's extent, one of three ways (``extent``):

   - ``"probe"`` (default): each of the four edges by bisection with guarded
     touches, within the limits the operator gave: the edge lies within
     ``edge_search_m`` of where the board's nominal size, centred on the
     parked pose, puts it. A touch at a point either meets the surface
     (the sole overlaps the board) or passes ``miss_depth_m`` below the
     plane without contact (the sole is clear of it). The sole is a
     rectangle around the TCP (:class:`SoleFootprint`, the tool's drawing),
     so the sole leaves the board when the TCP is the sole's trailing
     extent beyond the edge; the edge is placed there. An edge that the
     touches never bracket (always on, or always off the board) is refused:
     the board is bigger or smaller than the limits, or the plane was not
     parked over its middle;
   - ``"corners"``: the operator guided the plane in teach mode to two
     opposite corners of the top face (its TCP, the iron's mark on the
     sole, over each corner; :func:`taught_corner`) before registering; the
     plane is probed around the middle of the two, and the corners, laid
     into it, give the length (along the grain) and the width;
   - ``"nominal"``: the board's nominal size centred on the first contact
     (nothing measured: for a board known to be clamped where it is parked).

5. returns a :class:`appliance.api.BoardFrame`: up = the plane's normal, the
   grain = the tool's toe axis (+y of the lab's TCP frame) laid into the
   plane, the origin the centre of the near end on the top face.

Contact force: the F/T sensor's compensated wrench in base axes (the external
force on the tool) projected on the normal; without a sensor the KRC's
estimate (estExtTcpFT). Units: metres, newtons, degrees where named.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from appliance.api import BoardFrame
from appliance.errors import UserError
from appliance.motion import CheckedMotion, Contact, MotionAborted, MotionError, NoContact
from drivers.fri.codec import frame_to_matrix
from drivers.types import LinkMode

TOOL_TOE_AXIS = 1  # the plane's toe (stroke direction) is the TCP frame's +y in this lab's tool definition
EXTENTS = ("probe", "corners", "nominal")


class RegistrationRefused(UserError):
    """The board could not be registered, or is not fit to plane; the message says why and what to do."""


@dataclass(frozen=True)
class SoleFootprint:
    """The plane's sole around the TCP in the TCP frame (the tool's drawing), metres: it reaches
    ``ahead_m`` toward the toe (+y), ``behind_m`` toward the heel and ``half_width_m`` to
    either side. Default: a No. 4 smoothing plane (240 x 60 mm sole) with the TCP on the sole
    under the iron, 105 mm from the heel."""

    ahead_m: float = 0.135
    behind_m: float = 0.105
    half_width_m: float = 0.030


@dataclass(frozen=True)
class RegistrationSettings:
    search_travel_m: float = 0.15  # how far below the parked pose to look for the surface
    search_speed_m_s: float = 0.04
    probe_speed_m_s: float = 0.03
    contact_threshold_n: float = 5.0
    back_off_m: float = 0.02  # above a contact before moving on: clears a board tilted to the limit
    probe_along_m: float = 0.15  # at most; and at most 30 % of the board's length
    probe_across_m: float = 0.08  # at most; and at most 30 % of its width
    probe_depth_m: float = 0.012  # below the plane through the first contact
    max_tilt_deg: float = 5.0
    max_flatness_m: float = 0.0015
    approach_height_m: float = 0.04  # where the arm waits above the board when done
    move_speed_m_s: float = 0.4  # peak, of the moves between touches
    # Edges (extent "probe"): each within edge_search_m of its nominal place, found to edge_resolution_m.
    edge_search_m: float = 0.02
    edge_resolution_m: float = 0.0025
    hover_m: float = 0.003  # above the fitted plane between edge touches
    # Below the plane without contact: the sole is off the board. Deep enough that the hold's
    # stiffness (2000 N/m) presses well past the threshold on the board.
    miss_depth_m: float = 0.006
    edge_speed_m_s: float = 0.06
    transit_m: float = 0.01  # above the plane on the way from one edge to the next
    obstacle_m: float = 0.003  # a contact this far above the plane is something else (a clamp)
    sole: SoleFootprint = SoleFootprint()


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
            _, base = app.recorder.compensator.contact_wrench_batch(samples["ft_wrench"][valid],
                                                                    frames[valid][:, :, :3])
            force[valid] = base[:, :3] @ axis
        return force
    tcp_force = samples["est_ext_tcp_ft"][:, :3]
    return np.einsum("nij,nj->ni", frames[:, :, :3], tcp_force) @ axis


def taught_corner(app, still_m_s: float = 0.01, window_s: float = 0.1) -> np.ndarray:
    """Where the operator holds the plane in teach mode: the TCP position (base, m), the mean of
    the last ``window_s``; RegistrationRefused outside teach mode or while the arm still moves."""
    status = app.client.status()
    if status.mode != LinkMode.TEACH:
        raise RegistrationRefused("corners are taught in teach mode: switch to teach, guide the plane's tcp mark "
                                  "over the corner, hold it still there and confirm")
    recent = app.recent_samples(window_s)
    if len(recent) < 2:
        return frame_to_matrix(status.msr_cart_pos)[:3, 3]
    positions = recent["msr_cart_pos"].reshape(-1, 3, 4)[:, :, 3]
    elapsed = float(recent["krc_time_s"][-1] - recent["krc_time_s"][0])
    speed = float(np.linalg.norm(positions[-1] - positions[0])) / max(elapsed, 1e-3)
    if speed > still_m_s:
        raise RegistrationRefused(f"the plane still moves ({1000 * speed:.0f} mm/s): hold it still over the corner "
                                  "and confirm again")
    return positions.mean(axis=0)


class _Prober:
    """The guarded touches and moves of one registration."""

    def __init__(self, app, settings: RegistrationSettings, say: Callable[[str], None]):
        self.app = app
        self.s = settings
        self.say = say
        self.mover = CheckedMotion(app, speed_m_s=settings.move_speed_m_s, min_move_s=0.15)

    def touch(self, down: np.ndarray, speed: float, travel: float, what: str, link_retries: int = 2) -> Contact:
        """A guarded move ``travel`` along ``down``; one the link ended (the KRC left CMD, the
        measurements paused) goes on from where the arm holds, for the travel left."""
        self.settle()
        start = self.pose()[:3, 3]
        for attempt in range(link_retries + 1):
            done = float((self.pose()[:3, 3] - start) @ down)
            try:
                contact = self.mover.guarded_move(down, travel - done, speed, self.s.contact_threshold_n,
                                                  lambda samples: contact_force_along(self.app, samples, -down), what)
                return dataclasses.replace(contact, travel_m=contact.travel_m + done)
            except NoContact:
                raise
            except MotionAborted as exc:
                if not exc.link_dropped or attempt == link_retries:
                    raise RegistrationRefused(f"board registration: {exc}") from None
                self.say(f"{what}: the link dropped ({exc}); going on")
                self.app.set_mode("hold")
                self.app.wait_connected(10.0)
            except MotionError as exc:
                raise RegistrationRefused(f"board registration: {exc}") from None

    def settle(self) -> None:
        """Until the arm rests after a move: a touch that starts while it drifts lands sliding."""
        self.mover.settle()

    def move(self, T: np.ndarray, what: str) -> None:
        try:
            self.mover.move_to(T, what)
        except MotionError as exc:
            raise RegistrationRefused(f"board registration: {exc}") from None

    def pose(self) -> np.ndarray:
        return self.mover.measured_pose()


def register_board(app, length_m: float, width_m: float, settings: RegistrationSettings = RegistrationSettings(),
                   say: Callable[[str], None] = lambda message: None, *, extent: str = "probe",
                   corners_m: np.ndarray | None = None) -> BoardFrame:
    """Register the board (module docstring) of nominal size ``length_m`` x ``width_m``; the arm
    ends above its middle. ``extent`` "probe", "corners" (with the two taught ``corners_m``,
    (2, 3) base positions) or "nominal"."""
    if extent not in EXTENTS:
        raise RegistrationRefused(f"unknown extent {extent!r}: choose one of {', '.join(EXTENTS)}")
    s = settings
    probe = _Prober(app, s, say)
    parked = probe.pose()
    if extent == "corners":
        parked = _over_corners(probe, corners_m, parked)
    down = -parked[:3, 2]
    toe = parked[:3, TOOL_TOE_AXIS]
    contacts, first = _probe_plane(probe, parked, down, toe, length_m, width_m)
    frame = board_frame_from_contacts(np.array(contacts), toe, length_m, width_m, s)
    if extent == "corners":
        frame = frame_from_corners(frame, corners_m)
    elif extent == "probe":
        frame = _probe_edges(probe, frame, first, length_m, width_m)
    frame = dataclasses.replace(frame, method=extent)
    check_in_workspace(frame, app.client.limits, s.approach_height_m)
    rest = first.copy()
    rest[:3, 3] = frame.origin_m + 0.5 * frame.length_m * frame.along_axis + s.approach_height_m * frame.up_axis
    probe.move(_above(probe.pose(), frame.up_axis, s.approach_height_m, frame), "the approach height")
    probe.move(rest, "above the board")
    say(f"board registered: surface at z = {1000 * frame.origin_m[2]:.1f} mm, tilt {frame.tilt_deg:.2f} deg, "
        f"flat within {1000 * frame.flatness_m:.2f} mm, {1000 * frame.length_m:.0f} x {1000 * frame.width_m:.0f} mm "
        f"({extent})")
    return frame


def _above(T: np.ndarray, up: np.ndarray, height_m: float, frame: BoardFrame) -> np.ndarray:
    """``T`` raised along ``up`` to ``height_m`` above the board's plane."""
    out = T.copy()
    out[:3, 3] += (height_m - float((T[:3, 3] - frame.origin_m) @ up)) * up
    return out


def _over_corners(probe: _Prober, corners_m, parked: np.ndarray) -> np.ndarray:
    """After teaching: hold, lift clear of the corner and park over the middle of the two corners."""
    corners = np.asarray(corners_m, dtype=float) if corners_m is not None else np.zeros((0, 3))
    if corners.shape != (2, 3):
        raise RegistrationRefused("extent \"corners\" needs two taught corners: guide the plane in teach mode to "
                                  "two opposite corners of the board, confirming each")
    if np.linalg.norm(corners[1, :2] - corners[0, :2]) < 0.05:
        raise RegistrationRefused("the two taught corners lie within 5 cm of each other: teach two opposite "
                                  "corners of the board")
    app = probe.app
    if app.client.status().mode != LinkMode.HOLD:
        app.set_mode("hold")
        app.wait_connected(10.0)
    up = parked[:3, 2]
    lifted = probe.pose()
    lifted[:3, 3] += 0.03 * up
    probe.move(lifted, "the lift off the taught corner")
    over = lifted.copy()
    middle = corners.mean(axis=0)
    over[:3, 3] = middle + (float((lifted[:3, 3] - middle) @ up)) * up
    probe.move(over, "over the middle of the taught corners")
    return probe.pose()


def _probe_plane(probe: _Prober, parked: np.ndarray, down: np.ndarray, toe: np.ndarray, length_m: float,
                 width_m: float) -> tuple[list[np.ndarray], np.ndarray]:
    """The first contact below ``parked`` and three more around it: (contact positions, first contact pose)."""
    s, say = probe.s, probe.say
    say(f"searching the surface below the tool (up to {100 * s.search_travel_m:.0f} cm down)")
    try:
        first = probe.touch(down, s.search_speed_m_s, s.search_travel_m, "the search for the board's surface")
    except NoContact as exc:
        raise RegistrationRefused(f"board registration: {exc}: park the plane closer above the board") from None
    say(f"surface found {1000 * first.travel_m:.0f} mm below the parked pose ({first.force_n:.1f} N)")
    above_first = first.pose.copy()
    above_first[:3, 3] -= s.back_off_m * down
    probe.move(above_first, "the back-off from the surface")
    side = np.cross(-down, toe)
    along = min(s.probe_along_m, 0.3 * length_m)
    across = min(s.probe_across_m, 0.3 * width_m)
    contacts = [first.pose[:3, 3]]
    for number, (a, c) in enumerate(((along, 0.0), (-along, across), (-along, -across)), start=2):
        over = above_first.copy()
        over[:3, 3] += a * toe + c * side
        probe.move(over, f"over probe point {number}")
        try:
            contact = probe.touch(down, s.probe_speed_m_s, s.back_off_m + s.probe_depth_m, f"probe {number}")
        except NoContact as exc:
            raise RegistrationRefused(f"board registration: {exc}: the board ends within "
                                      f"{1000 * max(abs(a), abs(c)):.0f} mm of the parked pose, or it is tilted; "
                                      "park the plane over the board's middle") from None
        rise = float((contact.pose[:3, 3] - first.pose[:3, 3]) @ -down)
        say(f"probe {number}: contact {1000 * rise:+.1f} mm from the first's height")
        contacts.append(contact.pose[:3, 3])
        back = contact.pose.copy()
        back[:3, 3] -= s.back_off_m * down
        probe.move(back, f"the back-off from probe {number}")
    return contacts, first.pose


def board_frame_from_contacts(points_m: np.ndarray, toe_axis: np.ndarray, length_m: float, width_m: float,
                              settings: RegistrationSettings = RegistrationSettings()) -> BoardFrame:
    """The board frame of contact points, nominal size centred on the first; refuses a tilted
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
                      method="nominal")


def with_extent(frame: BoardFrame, centre_m: np.ndarray, near_m: float, far_m: float, right_m: float,
                left_m: float) -> BoardFrame:
    """``frame`` with the edges at the given distances (m) from ``centre_m`` (a point on its plane):
    ``near_m`` back along the grain, ``far_m`` ahead, ``right_m`` toward -across, ``left_m`` toward +across."""
    centre = np.asarray(centre_m, dtype=float)
    centre = centre - ((centre - frame.origin_m) @ frame.up_axis) * frame.up_axis
    origin = centre - near_m * frame.along_axis + 0.5 * (left_m - right_m) * frame.across_axis
    return dataclasses.replace(frame, origin_m=origin, length_m=float(near_m + far_m), width_m=float(left_m + right_m))


def frame_from_corners(frame: BoardFrame, corners_m: np.ndarray) -> BoardFrame:
    """The extent of two opposite corners (base, m) laid into ``frame``'s plane."""
    corners = np.asarray(corners_m, dtype=float)
    middle = corners.mean(axis=0)
    diagonal = corners[1] - corners[0]
    length = abs(float(diagonal @ frame.along_axis))
    width = abs(float(diagonal @ frame.across_axis))
    if length < 0.05 or width < 0.03:
        raise RegistrationRefused(f"the taught corners span {1000 * length:.0f} mm along the grain and "
                                  f"{1000 * width:.0f} mm across: teach two opposite corners (e.g. near-left and "
                                  "far-right), with the plane's toe along the grain")
    return with_extent(frame, middle, 0.5 * length, 0.5 * length, 0.5 * width, 0.5 * width)


def _probe_edges(probe: _Prober, frame: BoardFrame, first_pose: np.ndarray, length_m: float,
                 width_m: float) -> BoardFrame:
    """Every edge by bisection (module docstring). The plane stays the one of the slower plane
    probes; the edge contacts join the frame's points."""
    s, sole = probe.s, probe.s.sole
    up = frame.up_axis
    centre = first_pose[:3, 3] - ((first_pose[:3, 3] - frame.origin_m) @ up) * up
    orientation = first_pose[:3, :3]
    contacts = [p for p in frame.points_m]
    # Direction, the sole's trailing reach in it, its nominal distance, its name; in an order
    # that keeps the moves between edges short (the plane's last probe was behind on the right).
    edges = ((-frame.along_axis, sole.ahead_m, 0.5 * length_m, "near end"),
             (-frame.across_axis, sole.half_width_m, 0.5 * width_m, "right edge"),
             (frame.across_axis, sole.half_width_m, 0.5 * width_m, "left edge"),
             (frame.along_axis, sole.behind_m, 0.5 * length_m, "far end"))
    found = {}
    for direction, reach, nominal, name in edges:
        low, high = nominal - s.edge_search_m, nominal + s.edge_search_m
        touched = missed = False
        probe.say(f"finding the {name} ({1000 * low:.0f}..{1000 * high:.0f} mm from the first contact)")
        _lift_to(probe, frame, s.transit_m)  # clear of the surface on the way there
        while high - low > s.edge_resolution_m:
            middle = 0.5 * (low + high)
            point = centre + (middle + reach) * direction
            hit = _edge_touch(probe, frame, orientation, point, f"the touch for the {name}")
            if hit is not None:
                contacts.append(hit)
                low, touched = middle, True
            else:
                high, missed = middle, True
        if not missed:
            raise RegistrationRefused(f"the board's {name} lies beyond {1000 * high:.0f} mm from the parked pose, "
                                      f"the limit of the search ({1000 * s.edge_search_m:.0f} mm past its nominal "
                                      "place): park the plane over the board's middle, or search wider")
        if not touched:
            raise RegistrationRefused(f"the board's {name} lies nearer than {1000 * low:.0f} mm to the parked pose, "
                                      f"the limit of the search ({1000 * s.edge_search_m:.0f} mm short of its "
                                      "nominal place): park the plane over the board's middle, or check the board")
        found[name] = 0.5 * (low + high)
        probe.say(f"{name}: {1000 * found[name]:.1f} mm from the first contact")
    _lift_to(probe, frame, s.hover_m)
    probed = dataclasses.replace(frame, points_m=np.array(contacts))
    return with_extent(probed, centre, found["near end"], found["far end"], found["right edge"], found["left edge"])


def _height(probe: _Prober, frame: BoardFrame) -> float:
    return float((probe.pose()[:3, 3] - frame.origin_m) @ frame.up_axis)


def _lift_to(probe: _Prober, frame: BoardFrame, height_m: float) -> None:
    """Straight up along the board's normal to ``height_m`` above its plane (from a touch or a
    miss); an arm already that high stays."""
    here = probe.pose()
    if float((here[:3, 3] - frame.origin_m) @ frame.up_axis) < height_m - 0.0005:
        probe.move(_above(here, frame.up_axis, height_m, frame), "the lift above the board")


def _edge_touch(probe: _Prober, frame: BoardFrame, orientation: np.ndarray, point_m: np.ndarray,
                what: str) -> np.ndarray | None:
    """A guarded touch at ``point_m`` (on the plane): the contact position, or None when the sole
    passed ``miss_depth_m`` below the plane without contact (it is off the board)."""
    s, up = probe.s, frame.up_axis
    _lift_to(probe, frame, s.hover_m)
    height = max(s.hover_m, _height(probe, frame))
    over = np.eye(4)
    over[:3, :3] = orientation
    over[:3, 3] = point_m + height * up
    probe.move(over, f"over {what}")
    try:
        contact = probe.touch(-up, s.edge_speed_m_s, height + s.miss_depth_m, what)
    except NoContact:
        # Off the board the arm follows the line below the plane; one held up by the board
        # did touch, whatever the force readings said (a sensor's stale frames).
        probe.settle()  # the arm trails its line: read where it came to rest
        below = -_height(probe, frame)
        if below > 0.5 * s.miss_depth_m:
            return None
        contact = Contact(probe.pose(), float("nan"), 0.0)
    height = float((contact.pose[:3, 3] - frame.origin_m) @ up)
    if height > s.obstacle_m:
        raise RegistrationRefused(f"{what} met something {1000 * height:.0f} mm above the board's surface at "
                                  f"{np.round(1000 * contact.pose[:3, 3]).astype(int).tolist()} mm (a clamp?): "
                                  "clamp the board clear of its edges, or teach its corners instead")
    return contact.pose[:3, 3]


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
