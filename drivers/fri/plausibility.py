"""Plausibility of a measurement datagram, before the link acts on it.

A measurement of the right size and id from the locked controller may still
be corrupt or forged (UDP source addresses can be spoofed). It is accepted
only if the sequence counter follows the last accepted one (u16 wrap, a gap
of at most ``max_gap_cycles``), state, quality, control and power are valid
values, the sample time is within FRI's 1..100 ms, every float is finite,
the measured pose's rotation is orthonormal with det +1, the measured joints
are inside the LWR's ranges, and the measured joints and pose moved no
faster than the arm can since the last accepted measurement (the elapsed
cycles times the sample time). The first measurement after ``reset()``
(start, link loss) has no predecessor to compare with.

Everything runs on Python floats and preallocated views: a few microseconds
per cycle, no arrays built.
"""
from __future__ import annotations

import enum
import math
import operator

import numpy as np

from drivers.fri import codec
from drivers.fri.safety import LWR_CARTESIAN_SPEED_M_S, LWR_JOINT_LIMITS_RAD, LWR_JOINT_SPEED_RAD_S

#: Measured motion may exceed the arm's rated speeds by this factor (the
#: KRC's own speed monitoring has a tolerance too) before it counts as implausible.
SPEED_MARGIN = 1.5
JOINT_NOISE_RAD = 1e-3  # plus this much per comparison (encoder and float32 noise)
POSE_NOISE_M = 2e-4
ROTATION_NOISE_RAD = 2e-3
JOINT_RANGE_MARGIN_RAD = math.radians(1.0)  # the KRC's software limits sit inside the mechanical ones
ROTATION_TOL = 1e-3  # |R^T R - I| per element: float32 on the wire
MIN_SAMPLE_TIME_S = 0.0009  # FRI's 1..100 ms, float32 slack
MAX_SAMPLE_TIME_S = 0.1001
_MAX_POWER = 0x7F  # one drive-on bit per axis
_N_STATES, _N_QUALITIES, _N_CONTROLS = 3, 4, 4
#: The flange cannot turn faster than all axes together (rad/s).
_ANGULAR_SPEED_RAD_S = float(LWR_JOINT_SPEED_RAD_S.sum())
#: float32 slots of the measurement (byte offset / 4) that hold floats:
#: KRL reals; KRC timestamp; sample times and interface statistics;
#: everything from the temperatures to the gravity torques.
_IS_FLOAT_SLOT = codec.float32_slots(codec.MSR_DTYPE)
_FIRST, _END = int(np.argmax(_IS_FLOAT_SLOT)), len(_IS_FLOAT_SLOT) - int(np.argmax(_IS_FLOAT_SLOT[::-1]))
_SEQ, _SEQ_AT = codec.field_struct(codec.MSR_DTYPE, "send_seq")
_STATE_QUALITY_TIME, _STATE_QUALITY_TIME_AT = codec.field_struct(codec.MSR_DTYPE, "state", "quality",
                                                                 "desired_msr_sample_time")
_POWER_CONTROL, _POWER_CONTROL_AT = codec.field_struct(codec.MSR_DTYPE, "power", "control")


class Implausible(enum.IntEnum):
    """Why a measurement was dropped (0: it was not)."""

    NONE = 0
    SEQUENCE = 1  # repeated, older, or beyond the allowed gap
    ENUM = 2  # state, quality, control or power not a valid value
    SAMPLE_TIME = 3  # desiredMsrSampleTime outside FRI's 1..100 ms
    NOT_FINITE = 4  # a NaN or infinity in a float field
    ROTATION = 5  # the measured pose's rotation is not orthonormal with det +1
    JOINT_RANGE = 6  # a measured joint beyond the LWR's range
    JOINT_MOTION = 7  # measured joints moved faster than the arm can
    POSE_MOTION = 8  # the measured pose moved faster than the arm can


IMPLAUSIBLE_TEXT = {
    Implausible.SEQUENCE: "sequence counter out of order or jumped",
    Implausible.ENUM: "invalid state, quality, control or power value",
    Implausible.SAMPLE_TIME: "sample time outside 1..100 ms",
    Implausible.NOT_FINITE: "NaN or infinity in a float",
    Implausible.ROTATION: "measured rotation is not a rotation matrix",
    Implausible.JOINT_RANGE: "measured joint beyond the LWR's range",
    Implausible.JOINT_MOTION: "measured joints moved faster than the arm can",
    Implausible.POSE_MOTION: "measured pose moved faster than the arm can",
}


class MeasurementCheck:
    """Checks measurements against the last accepted one (single-threaded).

    ``check(rx)`` looks at the datagram in ``rx`` (the link's receive buffer,
    a 916-byte valid-header measurement) and returns an Implausible reason;
    after a pass, ``accept()`` makes it the reference for the next one and
    ``gap`` holds the KRC cycles since the previous accepted measurement
    (after a SEQUENCE failure: the offending difference).
    """

    def __init__(self, rx: bytearray, max_gap_cycles: int):
        if max_gap_cycles < 1:
            raise ValueError("max_gap_cycles must be >= 1")
        self.max_gap_cycles = int(max_gap_cycles)
        self._f32 = np.ndarray((len(rx) // 4,), "<f4", buffer=rx)
        self._msr_jnt = self._f32[codec.field_slots(codec.MSR_DTYPE, "msr_jnt_pos")]
        self._msr_cart = self._f32[codec.field_slots(codec.MSR_DTYPE, "msr_cart_pos")]
        # The float slots are copied into a scratch array whose other slots
        # stay 0 (an integer's bits may read as NaN), then summed once: one
        # NaN or infinity makes the sum non-finite. (A sum beyond 3e38 of
        # finite values also does: no FRI field comes near.) A BLAS dot with
        # ones is the cheapest sum, and raises no floating-point warnings.
        self._rx = rx
        self._floats = self._f32[_FIRST:_END]
        self._is_float = _IS_FLOAT_SLOT[_FIRST:_END].copy()
        self._scratch = np.zeros(_END - _FIRST, np.float32)
        self._ones = np.ones(_END - _FIRST, np.float32)
        self._limits = [float(v) + JOINT_RANGE_MARGIN_RAD for v in LWR_JOINT_LIMITS_RAD]
        self._speeds = [float(v) * SPEED_MARGIN for v in LWR_JOINT_SPEED_RAD_S]
        self._last_seq = -1
        self._last_q: list[float] = [0.0] * 7
        self._last_pose: list[float] = [0.0] * 12
        self._q: list[float] = self._last_q
        self._pose: list[float] = self._last_pose
        self._seq = 0
        self.gap = 0
        self._bounds_elapsed_s = -1.0
        self._bounds: list[float] = []

    def reset(self) -> None:
        """The next measurement starts afresh (no sequence or motion reference)."""
        self._last_seq = -1

    @property
    def has_reference(self) -> bool:
        return self._last_seq >= 0

    def check(self) -> Implausible:
        rx = self._rx
        seq = _SEQ.unpack_from(rx, _SEQ_AT)[0]
        last = self._last_seq
        gap = 1
        if last >= 0:
            gap = (seq - last) & 0xFFFF
            if gap == 0 or gap > self.max_gap_cycles:
                self.gap = gap  # 0 or > 0x8000: older than the last one
                return Implausible.SEQUENCE
        state, quality, sample_s = _STATE_QUALITY_TIME.unpack_from(rx, _STATE_QUALITY_TIME_AT)
        power, control = _POWER_CONTROL.unpack_from(rx, _POWER_CONTROL_AT)
        if state >= _N_STATES or quality >= _N_QUALITIES or control >= _N_CONTROLS or power > _MAX_POWER:
            return Implausible.ENUM
        np.copyto(self._scratch, self._floats, where=self._is_float)
        if not math.isfinite(float(self._scratch.dot(self._ones))):
            return Implausible.NOT_FINITE
        if not MIN_SAMPLE_TIME_S <= sample_s <= MAX_SAMPLE_TIME_S:
            return Implausible.SAMPLE_TIME
        pose = self._msr_cart.tolist()
        if not _is_rotation(pose):
            return Implausible.ROTATION
        q = self._msr_jnt.tolist()
        if any(map(operator.gt, map(abs, q), self._limits)):
            return Implausible.JOINT_RANGE
        if last >= 0:
            elapsed_s = gap * sample_s
            if elapsed_s != self._bounds_elapsed_s:  # the same every cycle but after a loss
                self._bounds_elapsed_s = elapsed_s
                self._bounds = [v * elapsed_s + JOINT_NOISE_RAD for v in self._speeds]
            if any(map(operator.gt, map(abs, map(operator.sub, q, self._last_q)), self._bounds)):
                return Implausible.JOINT_MOTION
            lp = self._last_pose
            dx, dy, dz = pose[3] - lp[3], pose[7] - lp[7], pose[11] - lp[11]
            reach = LWR_CARTESIAN_SPEED_M_S * SPEED_MARGIN * elapsed_s + POSE_NOISE_M
            if dx * dx + dy * dy + dz * dz > reach * reach:
                return Implausible.POSE_MOTION
            if _angle_between(lp, pose) > _ANGULAR_SPEED_RAD_S * elapsed_s + ROTATION_NOISE_RAD:
                return Implausible.POSE_MOTION
        self._seq, self._q, self._pose = seq, q, pose
        self.gap = gap
        return Implausible.NONE

    def accept(self) -> None:
        """The measurement that just passed check() is the new reference."""
        self._last_seq = self._seq
        self._last_q = self._q
        self._last_pose = self._pose


def _is_rotation(f: list) -> bool:
    """The 3x3 part of a 12-float [R|p] row-major frame is orthonormal with det +1."""
    a, b, c, d, e, g, h, i, j = f[0], f[1], f[2], f[4], f[5], f[6], f[8], f[9], f[10]
    tol = ROTATION_TOL
    return (
        abs(a * a + d * d + h * h - 1.0) <= tol  # columns of unit length
        and abs(b * b + e * e + i * i - 1.0) <= tol
        and abs(c * c + g * g + j * j - 1.0) <= tol
        and abs(a * b + d * e + h * i) <= tol  # and orthogonal
        and abs(a * c + d * g + h * j) <= tol
        and abs(b * c + e * g + i * j) <= tol
        and a * (e * j - g * i) - b * (d * j - g * h) + c * (d * i - e * h) > 0.0
    )


def _angle_between(a: list, b: list) -> float:
    """Rotation angle (rad) between the rotations of two 12-float frames."""
    trace = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]
             + a[8] * b[8] + a[9] * b[9] + a[10] * b[10])
    return math.acos(max(-1.0, min(1.0, (trace - 1.0) * 0.5)))
