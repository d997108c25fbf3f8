"""Safety limits of the link: the trajectory check before motion and the
per-cycle guards applied while commanding.

Frames are FRI 12-float [R|p] row-major (metres); wrenches are FRI's task
order [Fx, Fy, Fz, Tz, Ty, Tx] (N, Nm); stiffness [x, y, z, A, B, C] in N/m
and Nm/rad; damping normalised.

The per-cycle functions write into preallocated arrays and allocate only on
the rare clamping path (a rotation step beyond the bound).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


#: FRI's shortest cycle (s).
FRI_MIN_CYCLE_S = 0.001
#: KUKA LWR 4+ axis ranges, in FRI's joint order (A1, A2, E1, A3, A4, A5, A6
#: in DLR's naming; sim/models/lwr4plus.xml has the same).
LWR_JOINT_LIMITS_RAD = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0])
#: The axes' names in FRI's joint order, as KUKA's LWR 4+ documentation has them.
LWR_JOINT_NAMES = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")
LWR_JOINT_RANGE_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0)
#: LWR 4+ maximum axis speeds (deg/s, HARDWARE.md section 3 from an open LWR
#: description; the same values as KUKA's LWR 4+ data sheet, and the thesis
#: (6.3) reports the real arm stopping when A2 passed its speed limit).
LWR_JOINT_SPEED_DEG_S = (110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0)
LWR_JOINT_SPEED_RAD_S = np.deg2rad(LWR_JOINT_SPEED_DEG_S)
#: Joint accelerations the drives can give (deg/s^2): each axis's maximum torque
#: (HARDWARE.md: 176, 176, 100, 100, 100, 38, 38 Nm) over the largest inertia it
#: drives anywhere in the joint ranges (the emulator's LWR 4+ model, bare flange,
#: gravity aside: 4.53, 4.52, 1.05, 1.05, 0.107, 0.105, 0.060 kg m^2), rounded down.
#: KUKA publishes no joint accelerations; beyond these the motor cannot follow even
#: unloaded (tests/fri/test_joint_safety.py recomputes them from the model).
LWR_JOINT_ACCELERATION_DEG_S2 = (2200.0, 2200.0, 5400.0, 5400.0, 53000.0, 20000.0, 36000.0)
#: The KRC's Cartesian path speed ceiling ($VEL_MA.CP, 2 m/s on KUKA arms;
#: unconfirmed for the LWR 4+). No configured speed may exceed it.
LWR_CARTESIAN_SPEED_M_S = 2.0
#: The flange's angular speed can be no more than the sum of the axis speeds.
LWR_ANGULAR_SPEED_RAD_S = float(LWR_JOINT_SPEED_RAD_S.sum())
#: KUKA's Cartesian impedance ranges: 0.01..5000 N/m, 0.01..300 Nm/rad, damping 0.1..1.0.
LWR_MAX_TRANSLATIONAL_STIFFNESS_N_M = 5000.0
LWR_MAX_ROTATIONAL_STIFFNESS_NM_RAD = 300.0
LWR_REACH_M = 1.5  # no workspace corner beyond this from the base, along any axis

#: Upper bounds of the limits that have one: (ceiling, what it is).
_CEILINGS = {
    "max_speed_m_s": (LWR_CARTESIAN_SPEED_M_S, "the LWR's Cartesian speed limit"),
    "max_angular_speed_rad_s": (LWR_ANGULAR_SPEED_RAD_S, "the sum of the LWR's axis speeds"),
    "max_acceleration_m_s2": (20.0, "a hard ceiling for a 7 kg payload arm"),
    "max_force_n": (150.0, "the LWR's rated contact force at the flange"),
    "max_torque_nm": (40.0, "the LWR's wrist axis torque"),
    "stop_force_n": (400.0, "twice the LWR's rated contact force"),
    "max_step_m": (LWR_CARTESIAN_SPEED_M_S * FRI_MIN_CYCLE_S, "the LWR's Cartesian speed over one 1 ms cycle"),
    "max_step_rad": (LWR_ANGULAR_SPEED_RAD_S * FRI_MIN_CYCLE_S, "the LWR's angular speed over one 1 ms cycle"),
    "max_joint_step_rad": (float(LWR_JOINT_SPEED_RAD_S.min()) * FRI_MIN_CYCLE_S,
                           "the slowest LWR axis speed over one 1 ms cycle"),
    "max_translational_stiffness_n_m": (LWR_MAX_TRANSLATIONAL_STIFFNESS_N_M, "the KRC's Cartesian stiffness range"),
    "max_rotational_stiffness_nm_rad": (LWR_MAX_ROTATIONAL_STIFFNESS_NM_RAD, "the KRC's rotational stiffness range"),
    "max_damping": (1.0, "the KRC's normalised damping range"),
    "max_start_offset_m": (0.1, "what a trajectory's first point may be from the arm"),
    "watchdog_timeout_s": (1.0, "a stale stream must hold within a second"),
    "link_loss_timeout_s": (5.0, "a silent robot must count as lost within seconds"),
    "max_start_offset_rad": (0.1, "what a joint trajectory's first point may be from the arm, per joint"),
}
#: The per-joint limits (7 values each, FRI joint order, degrees): (ceilings, what they are).
_JOINT_CEILINGS = {
    "joint_max_deg": (LWR_JOINT_RANGE_DEG, "the LWR's axis range"),
    "max_joint_speed_deg_s": (LWR_JOINT_SPEED_DEG_S, "the LWR's axis speed"),
    "max_joint_acceleration_deg_s2": (LWR_JOINT_ACCELERATION_DEG_S2,
                                      "the axis's torque over its largest inertia"),
}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class SafetyLimits:
    workspace_min_m: tuple[float, float, float] = (-0.9, -0.9, 0.0)
    workspace_max_m: tuple[float, float, float] = (0.9, 0.9, 1.3)
    max_speed_m_s: float = 0.6  # a brisk planing stroke peaks near 0.5 m/s
    max_angular_speed_rad_s: float = 2.0
    max_acceleration_m_s2: float = 5.0
    max_force_n: float = 100.0  # commanded addTcpFT force norm (planing presses 20-60 N, explored above)
    max_torque_nm: float = 10.0  # commanded addTcpFT torque, per component
    stop_force_n: float = 200.0  # measured estExtTcpFT force norm that latches STOPPED
    max_step_m: float = 0.0005  # per cycle setpoint translation step
    max_step_rad: float = 0.002  # per cycle setpoint rotation step
    max_joint_step_rad: float = 0.0015  # per cycle joint command step (the KRC follows joints outside Cartesian impedance)
    max_translational_stiffness_n_m: float = 5000.0
    max_rotational_stiffness_nm_rad: float = 300.0
    max_damping: float = 1.0  # normalised
    max_start_offset_m: float = 0.02  # first trajectory point from the current pose
    watchdog_timeout_s: float = 0.05  # execute: no fresh setpoint -> hold
    link_loss_timeout_s: float = 0.1  # no measurement -> link lost
    # Joint motion (the joint-position stream), 7 values each in FRI joint order, degrees:
    joint_min_deg: tuple[float, ...] = tuple(-r for r in LWR_JOINT_RANGE_DEG)
    joint_max_deg: tuple[float, ...] = LWR_JOINT_RANGE_DEG
    max_joint_speed_deg_s: tuple[float, ...] = LWR_JOINT_SPEED_DEG_S
    max_joint_acceleration_deg_s2: tuple[float, ...] = LWR_JOINT_ACCELERATION_DEG_S2
    max_start_offset_rad: float = 0.02  # a joint trajectory's first point from the measured joints, per joint

    def __post_init__(self) -> None:
        """Refuse anything but numbers, limits beyond what the arm can do, and
        limits that contradict each other; the message names the limit."""
        for name in ("workspace_min_m", "workspace_max_m"):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and len(value) == 3 and all(_is_number(v) for v in value)):
                raise ValueError(f"{name} must be 3 numbers (x, y, z metres), got {value!r}")
        for axis, lo, hi in zip("xyz", self.workspace_min_m, self.workspace_max_m):
            if lo >= hi:
                raise ValueError(
                    f"workspace box is empty along {axis}: workspace_min_m {tuple(self.workspace_min_m)} "
                    f"must be below workspace_max_m {tuple(self.workspace_max_m)}"
                )
        for name in ("workspace_min_m", "workspace_max_m"):
            value = getattr(self, name)
            if any(abs(v) > LWR_REACH_M for v in value):
                raise ValueError(f"{name} {tuple(value)} reaches beyond {LWR_REACH_M} m from the base (the LWR's reach)")
        self._check_joint_limits()
        for name, value in self.__dict__.items():
            if name.startswith("workspace") or name in _JOINT_CEILINGS or name == "joint_min_deg":
                continue
            if not (_is_number(value) and value > 0):
                raise ValueError(f"safety limit {name} must be a positive number, got {value!r}")
            ceiling = _CEILINGS.get(name)
            if ceiling is not None and value > ceiling[0]:
                raise ValueError(f"safety limit {name} = {value:g} exceeds {ceiling[0]:.6g} ({ceiling[1]})")
        if self.stop_force_n <= self.max_force_n:
            raise ValueError(
                f"safety limit stop_force_n ({self.stop_force_n:g} N) must exceed max_force_n ({self.max_force_n:g} N): "
                "a commanded press would latch the e-stop"
            )

    def _check_joint_limits(self) -> None:
        for name in ("joint_min_deg", "joint_max_deg", "max_joint_speed_deg_s", "max_joint_acceleration_deg_s2"):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and len(value) == 7 and all(_is_number(v) for v in value)):
                raise ValueError(f"{name} must be 7 numbers (degrees, A1 A2 E1 A3 A4 A5 A6), got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for name, (ceilings, what) in _JOINT_CEILINGS.items():
            for joint, value, ceiling in zip(LWR_JOINT_NAMES, getattr(self, name), ceilings):
                if name != "joint_max_deg" and not value > 0:
                    raise ValueError(f"safety limit {name} of {joint} must be positive, got {value:g}")
                if value > ceiling:
                    raise ValueError(f"safety limit {name} of {joint} = {value:g} exceeds {ceiling:g} ({what})")
        for joint, lo, hi, r in zip(LWR_JOINT_NAMES, self.joint_min_deg, self.joint_max_deg, LWR_JOINT_RANGE_DEG):
            if lo < -r:
                raise ValueError(f"safety limit joint_min_deg of {joint} = {lo:g} is below -{r:g} (the LWR's axis range)")
            if lo >= hi:
                raise ValueError(f"joint range of {joint} is empty: joint_min_deg {lo:g} must be below "
                                 f"joint_max_deg {hi:g}")

    @property
    def joint_range_rad(self) -> tuple[tuple[float, float], ...]:
        """(min, max) per joint, rad (floats: the per-cycle clamp reads them)."""
        return tuple(zip(np.deg2rad(self.joint_min_deg).tolist(), np.deg2rad(self.joint_max_deg).tolist()))

    @property
    def joint_min_rad(self) -> np.ndarray:
        return np.deg2rad(self.joint_min_deg)

    @property
    def joint_max_rad(self) -> np.ndarray:
        return np.deg2rad(self.joint_max_deg)

    @property
    def max_joint_speed_rad_s(self) -> np.ndarray:
        return np.deg2rad(self.max_joint_speed_deg_s)

    def setpoint_speeds(self, cycle_s: float) -> tuple[float, float]:
        """The fastest a trajectory may move on a ``cycle_s`` FRI cycle (m/s, rad/s): the configured
        speeds, or the per-cycle steps over one cycle where those are lower. The link moves its
        setpoint at most one step per cycle, so a faster trajectory would end with the arm still
        on its way (at a 4 ms cycle the default 0.5 mm step allows 0.125 m/s)."""
        return (min(self.max_speed_m_s, self.max_step_m / cycle_s),
                min(self.max_angular_speed_rad_s, self.max_step_rad / cycle_s))

    def check_cycle(self, cycle_s: float) -> None:
        """Refuse per-cycle steps that let a setpoint move faster than the
        configured speeds over a ``cycle_s`` FRI cycle."""
        for step, speed, unit in (("max_step_m", "max_speed_m_s", "m"), ("max_step_rad", "max_angular_speed_rad_s", "rad")):
            bound = getattr(self, speed) * cycle_s
            if getattr(self, step) > bound * (1.0 + 1e-9):
                raise ValueError(
                    f"safety limit {step} = {getattr(self, step):g} {unit} per cycle exceeds {speed} x cycle "
                    f"({bound:.6g} {unit} in {cycle_s * 1000:g} ms): the step bound would allow faster motion"
                )


class TrajectoryRejected(ValueError):
    """A trajectory violates a limit; names the limit, the point index and the value."""

    def __init__(self, limit: str, index: int, value: float, bound: float | str):
        self.limit = limit
        self.index = index
        self.value = value
        self.bound = bound
        super().__init__(f"trajectory rejected: {limit} = {value:.6g} at point {index} (limit {bound})")


def _rotations_valid(r: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """Per point: R is orthonormal with det +1 (float32 on the wire, hence tol)."""
    rtr = np.einsum("nji,njk->nik", r, r)
    orth = np.abs(rtr - np.eye(3)).max(axis=(1, 2)) < tol
    return orth & (np.linalg.det(r) > 0)


def _first_beyond(values: np.ndarray, bound: float) -> int | None:
    bad = np.flatnonzero(values > bound)
    return int(bad[0]) if bad.size else None


def checked_timing(points: np.ndarray, fields) -> np.ndarray:
    """The times t_s (float, s) of a trajectory's ``points`` (at least one, SETPOINT_DTYPE);
    TrajectoryRejected unless t_s and every field of ``fields`` are finite and t_s increases."""
    n = len(points)
    if n == 0:
        raise TrajectoryRejected("point count", 0, 0, "at least 1")
    for name in ("t_s", *fields):
        finite = np.isfinite(points[name]).reshape(n, -1).all(axis=1)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            raise TrajectoryRejected(f"finite {name}", i, float("nan"), "finite numbers")
    t = points["t_s"].astype(float)
    if n > 1:
        not_increasing = np.flatnonzero(np.diff(t) <= 0)
        if not_increasing.size:
            i = int(not_increasing[0]) + 1
            raise TrajectoryRejected("increasing time t_s", i, float(t[i]), f"> {t[i - 1]:.6g} s")
    return t


def check_trajectory(points: np.ndarray, limits: SafetyLimits, start_frame=None, cycle_s: float | None = None) -> None:
    """Raise TrajectoryRejected unless every point of ``points`` (SETPOINT_DTYPE)
    is within ``limits``: finite values, increasing time, valid rotations,
    workspace box, speed, angular speed, acceleration, force, torque,
    stiffness and damping ranges; and, with ``start_frame`` (12 floats, the
    current pose), a first point within max_start_offset_m of it. With
    ``cycle_s`` (the FRI cycle, s) the speeds are also those the per-cycle
    steps allow (``SafetyLimits.setpoint_speeds``).
    """
    points = np.atleast_1d(points)
    n = len(points)
    t = checked_timing(points, ("cart_pos", "tcp_ft", "cart_stiffness", "cart_damping"))
    frames = points["cart_pos"].reshape(n, 3, 4).astype(float)
    pos = frames[:, :, 3]
    rot = frames[:, :, :3]
    valid = _rotations_valid(rot)
    if not valid.all():
        i = int(np.flatnonzero(~valid)[0])
        raise TrajectoryRejected("rotation matrix", i, float(np.linalg.det(rot[i])), "orthonormal, det +1")
    lo = np.asarray(limits.workspace_min_m)
    hi = np.asarray(limits.workspace_max_m)
    for axis, name in enumerate("xyz"):
        below = np.flatnonzero(pos[:, axis] < lo[axis])
        if below.size:
            i = int(below[0])
            raise TrajectoryRejected(f"workspace {name} min", i, float(pos[i, axis]), f"{lo[axis]} m")
        above = np.flatnonzero(pos[:, axis] > hi[axis])
        if above.size:
            i = int(above[0])
            raise TrajectoryRejected(f"workspace {name} max", i, float(pos[i, axis]), f"{hi[axis]} m")
    if start_frame is not None:
        offset = float(np.linalg.norm(pos[0] - np.asarray(start_frame, dtype=float).reshape(3, 4)[:, 3]))
        if offset > limits.max_start_offset_m:
            raise TrajectoryRejected("start offset", 0, offset, f"{limits.max_start_offset_m} m")
    if n > 1:
        speed_bound, speed_limit = f"{limits.max_speed_m_s} m/s", limits.max_speed_m_s
        angular_bound, angular_limit = f"{limits.max_angular_speed_rad_s} rad/s", limits.max_angular_speed_rad_s
        if cycle_s is not None:
            stepped, stepped_angular = limits.setpoint_speeds(cycle_s)
            per_cycle = f"per {1000 * cycle_s:g} ms FRI cycle"
            if stepped < speed_limit:
                speed_limit = stepped
                speed_bound = f"{stepped:.4g} m/s (max_step_m = {limits.max_step_m:g} m {per_cycle})"
            if stepped_angular < angular_limit:
                angular_limit = stepped_angular
                angular_bound = f"{stepped_angular:.4g} rad/s (max_step_rad = {limits.max_step_rad:g} rad {per_cycle})"
        dt = np.diff(t)
        vel = np.diff(pos, axis=0) / dt[:, None]
        speed = np.linalg.norm(vel, axis=1)
        i = _first_beyond(speed, speed_limit)
        if i is not None:
            raise TrajectoryRejected("max speed", i + 1, float(speed[i]), speed_bound)
        rel = np.einsum("nji,njk->nik", rot[:-1], rot[1:])
        cos_angle = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        ang_speed = np.arccos(cos_angle) / dt
        i = _first_beyond(ang_speed, angular_limit)
        if i is not None:
            raise TrajectoryRejected("max angular speed", i + 1, float(ang_speed[i]), angular_bound)
        if n > 2:
            # central differences of the piecewise-constant velocities
            t_mid = 0.5 * (t[1:] + t[:-1])
            acc = np.diff(vel, axis=0) / np.diff(t_mid)[:, None]
            acc_norm = np.linalg.norm(acc, axis=1)
            i = _first_beyond(acc_norm, limits.max_acceleration_m_s2)
            if i is not None:
                raise TrajectoryRejected(
                    "max acceleration", i + 1, float(acc_norm[i]), f"{limits.max_acceleration_m_s2} m/s^2"
                )
    ft = points["tcp_ft"].astype(float)
    force = np.linalg.norm(ft[:, :3], axis=1)
    i = _first_beyond(force, limits.max_force_n)
    if i is not None:
        raise TrajectoryRejected("max force", i, float(force[i]), f"{limits.max_force_n} N")
    torque = np.abs(ft[:, 3:]).max(axis=1)
    i = _first_beyond(torque, limits.max_torque_nm)
    if i is not None:
        raise TrajectoryRejected("max torque", i, float(torque[i]), f"{limits.max_torque_nm} Nm")
    stiff = points["cart_stiffness"].astype(float)
    damp = points["cart_damping"].astype(float)
    for values, name, bound in (
        (stiff[:, :3], "translational stiffness", limits.max_translational_stiffness_n_m),
        (stiff[:, 3:], "rotational stiffness", limits.max_rotational_stiffness_nm_rad),
        (damp, "damping", limits.max_damping),
    ):
        neg = np.flatnonzero((values < 0).any(axis=1))
        if neg.size:
            i = int(neg[0])
            raise TrajectoryRejected(f"{name} min", i, float(values[i].min()), ">= 0")
        i = _first_beyond(values.max(axis=1), bound)
        if i is not None:
            raise TrajectoryRejected(f"max {name}", i, float(values[i].max()), bound)


# Per-cycle guards -----------------------------------------------------------

STEP_TRANSLATION = 0x1
STEP_ROTATION = 0x2


class StepLimiter:
    """Moves a setpoint frame toward a target by at most max_step_m and
    max_step_rad per call, so a far target is approached on a ramp, never
    in a jump. The common path runs on Python floats (a dozen numpy calls on
    12-float arrays cost more than the arithmetic)."""

    def __init__(self, max_step_m: float, max_step_rad: float):
        self.max_step_m = float(max_step_m)
        self.max_step_rad = float(max_step_rad)
        self._cos_max = math.cos(self.max_step_rad)

    def step(self, current: np.ndarray, target: np.ndarray) -> int:
        """Advance ``current`` (12 float64, modified in place) toward
        ``target`` (12 floats). Returns STEP_* bits for what was clamped."""
        clamped = 0
        c = current.tolist()
        t = target.tolist()
        dx, dy, dz = t[3] - c[3], t[7] - c[7], t[11] - c[11]
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dist > self.max_step_m:
            scale = self.max_step_m / dist
            dx, dy, dz = dx * scale, dy * scale, dz * scale
            clamped |= STEP_TRANSLATION
        # trace(R_cur^T R_tgt) is the elementwise product sum
        trace = (c[0] * t[0] + c[1] * t[1] + c[2] * t[2] + c[4] * t[4] + c[5] * t[5] + c[6] * t[6]
                 + c[8] * t[8] + c[9] * t[9] + c[10] * t[10])
        cos_angle = (trace - 1.0) * 0.5
        px, py, pz = c[3] + dx, c[7] + dy, c[11] + dz
        if cos_angle < self._cos_max:
            cur = current.reshape(3, 4)
            self._rotate_toward(cur, target.reshape(3, 4), min(max(cos_angle, -1.0), 1.0))
            cur[0, 3], cur[1, 3], cur[2, 3] = px, py, pz
            clamped |= STEP_ROTATION
        else:
            current[:] = (t[0], t[1], t[2], px, t[4], t[5], t[6], py, t[8], t[9], t[10], pz)
        return clamped

    def _rotate_toward(self, cur: np.ndarray, tgt: np.ndarray, cos_angle: float) -> None:
        # Rodrigues by hand rather than scipy's Rotation (from_matrix, as_rotvec, from_rotvec):
        # this runs in the 1 kHz cycle, and measured 23 us a call against 197 us for the
        # Rotation version (CPU time, best of 5 x 20000 calls, the shared 2-core host).
        r_cur = cur[:, :3].copy()
        rel = r_cur.T @ tgt[:, :3]
        angle = math.acos(cos_angle)
        axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            # angle near pi: the axis is the eigenvector of rel for eigenvalue 1
            w, v = np.linalg.eigh(0.5 * (rel + rel.T))
            axis = v[:, int(np.argmax(w))]
        else:
            axis /= norm
        step = min(self.max_step_rad, angle)
        k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        r_step = np.eye(3) + math.sin(step) * k + (1.0 - math.cos(step)) * (k @ k)
        cur[:, :3] = r_cur @ r_step


def clamp_to_workspace(frame: np.ndarray, limits: SafetyLimits) -> bool:
    """Clip the position of ``frame`` (12 floats, in place) into the box; True if it moved."""
    moved = False
    for axis, col in enumerate((3, 7, 11)):
        value = frame[col]
        lo = limits.workspace_min_m[axis]
        hi = limits.workspace_max_m[axis]
        if value < lo:
            frame[col] = lo
            moved = True
        elif value > hi:
            frame[col] = hi
            moved = True
    return moved


def clamp_joints(joints: np.ndarray, joint_range_rad) -> bool:
    """Clip ``joints`` (7 rad, in place) into ``joint_range_rad`` (SafetyLimits.joint_range_rad,
    made once: this runs every cycle); True if any moved."""
    moved = False
    for j, (lo, hi) in enumerate(joint_range_rad):
        value = joints[j]
        if value < lo:
            joints[j] = lo
            moved = True
        elif value > hi:
            joints[j] = hi
            moved = True
    return moved


def clamp_wrench(wrench: np.ndarray, limits: SafetyLimits) -> bool:
    """Limit a commanded FRI wrench (6 floats, in place): force norm to
    max_force_n, each torque to max_torque_nm. True if anything was clamped."""
    fx, fy, fz = float(wrench[0]), float(wrench[1]), float(wrench[2])
    clamped = False
    force = math.sqrt(fx * fx + fy * fy + fz * fz)
    if force > limits.max_force_n:
        wrench[:3] *= limits.max_force_n / force
        clamped = True
    for i in (3, 4, 5):
        t = float(wrench[i])
        if t > limits.max_torque_nm:
            wrench[i] = limits.max_torque_nm
            clamped = True
        elif t < -limits.max_torque_nm:
            wrench[i] = -limits.max_torque_nm
            clamped = True
    return clamped


def force_beyond_stop(est_ext_tcp_ft, limits: SafetyLimits) -> bool:
    """True when the measured external force norm exceeds stop_force_n."""
    fx, fy, fz = float(est_ext_tcp_ft[0]), float(est_ext_tcp_ft[1]), float(est_ext_tcp_ft[2])
    return fx * fx + fy * fy + fz * fz > limits.stop_force_n * limits.stop_force_n
