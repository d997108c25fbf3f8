"""One force/torque sensor interface shared by every ATI back end.

Units and frame: every wrench is [fx, fy, fz] in newtons and [tx, ty, tz] in
newton-metres, expressed in the SENSOR frame (the calibration frame of the
transducer). Times are host ``time.monotonic()`` seconds.

Poll pair for a 1 kHz loop: ``request()`` sends the poll and returns at once;
``collect()`` never blocks and returns the newest complete sample that arrived
since the previous ``collect()`` (or None). Malformed or foreign frames and
records are counted in ``stats`` and never raise; a failing transport raises
FtLinkError.
"""

from __future__ import annotations

import abc
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

from drivers.ati.errors import FtError, FtTimeoutError

# Raw int16 values at or beyond this magnitude count as saturated.
RAW_INT16_SATURATION = 32000


@dataclass(slots=True)
class FtSample:
    """One wrench reading.

    t_host_s: host monotonic time (s) at which the reply was complete.
    wrench: (6,) [fx, fy, fz] N, [tx, ty, tz] Nm, sensor frame, host tare applied.
    status: the device status word as sent (0 = fine).
    saturated: a raw value near full scale or the load beyond the rated range.
    counter: sample number (device sequence where the protocol has one,
        otherwise a host count of complete replies).
    latency_s: request-to-reply host time (s); NaN for streamed records.
    raw: (6,) the raw device values the wrench was computed from (gauge counts
        for NETCANOEM, force/torque counts for Net F/T).
    """

    t_host_s: float
    wrench: np.ndarray
    status: int
    saturated: bool
    counter: int
    latency_s: float = math.nan
    raw: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class DeviceInfo:
    """What the sensor reports about itself at connect.

    calibration_matrix: (6, 6) raw -> counts matrix (None where the protocol
    does not expose it); counts_per_force / counts_per_torque: counts per
    force_unit / torque_unit (the device's own units; wrenches are converted
    to N and Nm on the host).
    """

    protocol: str
    serial: str
    firmware: str
    calibration_matrix: np.ndarray | None
    counts_per_force: float
    counts_per_torque: float
    force_unit: str
    torque_unit: str
    active_calibration: int | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        if self.calibration_matrix is not None:
            d["calibration_matrix"] = self.calibration_matrix.tolist()
        return d


@dataclass
class PollStats:
    """Counters of one sensor connection (plain ints, cheap to read).

    lost: requests not answered within reply_timeout_s.
    late: replies that arrived after a newer request had been sent.
    unsolicited: complete replies with no request waiting (e.g. after expiry).
    superseded: complete samples replaced by a newer one before collect().
    incomplete: a reply with one of its two frames missing.
    malformed: frames/datagrams with our ids or port but a wrong layout.
    foreign: frames of other ids, extended/remote/error frames (ignored).
    gaps: records missing in a streamed sequence (RDT).
    bus_errors: transport failures.
    """

    requests: int = 0
    samples: int = 0
    lost: int = 0
    late: int = 0
    unsolicited: int = 0
    superseded: int = 0
    incomplete: int = 0
    malformed: int = 0
    foreign: int = 0
    gaps: int = 0
    bus_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class WrenchScaler:
    """raw values -> wrench in N / Nm, with a host-side tare.

    wrench = M @ (raw - raw_bias), rows 0-2 divided by counts per force and
    rows 3-5 by counts per torque, then converted from the device units to
    N and Nm (force_to_newton, torque_to_newton_metre factors).
    """

    def __init__(
        self,
        matrix: np.ndarray,
        counts_per_force: float,
        counts_per_torque: float,
        force_to_newton: float = 1.0,
        torque_to_newton_metre: float = 1.0,
    ) -> None:
        matrix = np.asarray(matrix, dtype=float)
        if matrix.shape != (6, 6) or not np.all(np.isfinite(matrix)):
            raise FtError(f"calibration matrix must be a finite 6x6, got shape {matrix.shape}")
        if counts_per_force <= 0 or counts_per_torque <= 0:
            raise FtError(
                f"counts per unit must be positive, got {counts_per_force} / {counts_per_torque}"
            )
        scale = np.array([force_to_newton / counts_per_force] * 3 + [torque_to_newton_metre / counts_per_torque] * 3)
        self.matrix_si = scale[:, None] * matrix
        self.raw_bias = np.zeros(6)
        self._bias_wrench = np.zeros(6)

    def absolute(self, raw: np.ndarray) -> np.ndarray:
        """Untared wrench (N, Nm) of the raw values."""
        return self.matrix_si @ raw

    def tared(self, absolute: np.ndarray) -> np.ndarray:
        return absolute - self._bias_wrench

    def set_bias(self, raw_bias: np.ndarray) -> None:
        self.raw_bias = np.asarray(raw_bias, dtype=float).copy()
        self._bias_wrench = self.matrix_si @ self.raw_bias


class RequestTracker:
    """Matches replies to outstanding poll requests (oldest first)."""

    def __init__(self, stats: PollStats, reply_timeout_s: float) -> None:
        if reply_timeout_s <= 0:
            raise FtError(f"reply_timeout_s must be positive, got {reply_timeout_s}")
        self._stats = stats
        self._timeout_s = reply_timeout_s
        self._sent: deque[float] = deque()

    def sent(self, now: float) -> None:
        self.expire(now)
        self._sent.append(now)
        self._stats.requests += 1

    def expire(self, now: float) -> None:
        sent = self._sent
        while sent and now - sent[0] > self._timeout_s:
            sent.popleft()
            self._stats.lost += 1

    def answered(self, now: float) -> float:
        """Latency (s) of the request this reply answers; NaN if none waits."""
        self.expire(now)
        if not self._sent:
            self._stats.unsolicited += 1
            return math.nan
        t_sent = self._sent.popleft()
        if self._sent:
            self._stats.late += 1
        return now - t_sent

    @property
    def outstanding(self) -> int:
        return len(self._sent)


class FtSensor(abc.ABC):
    """A force/torque sensor: connect, tare, blocking read, non-blocking poll."""

    protocol: str = "?"

    def __init__(self, rated_range: np.ndarray | None, raw_saturation: float) -> None:
        self.stats = PollStats()
        self.info: DeviceInfo | None = None
        self._scaler: WrenchScaler | None = None
        self._rated_range = None if rated_range is None else np.asarray(rated_range, dtype=float)
        self._raw_saturation = raw_saturation
        self._newest: FtSample | None = None

    # ---- back-end duties ----
    @abc.abstractmethod
    def connect(self) -> DeviceInfo:
        """Talk to the device, read its configuration; raises FtTimeoutError."""

    @abc.abstractmethod
    def request(self) -> None:
        """Send one poll (never waits for the reply)."""

    @abc.abstractmethod
    def _ingest(self, timeout_s: float) -> None:
        """Process the data that has arrived, waiting at most timeout_s for some."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the transport (idempotent)."""

    # ---- shared behaviour ----
    def collect(self) -> FtSample | None:
        """Newest complete sample since the last collect(), or None. Never blocks."""
        self._ingest(0.0)
        sample, self._newest = self._newest, None
        return sample

    def wait(self, timeout_s: float) -> bool:
        """Block up to timeout_s (s) until a new sample has arrived, without taking
        it (it stays for collect()); True if one is waiting. Lets a loop spend
        its idle time receiving, so replies are stamped when they arrive."""
        deadline = time.monotonic() + timeout_s
        while self._newest is None:
            remaining = deadline - time.monotonic()
            self._ingest(max(remaining, 0.0))
            if remaining <= 0:
                break
        return self._newest is not None

    def poll(self, timeout_s: float) -> FtSample | None:
        """Like collect() but waits up to timeout_s (s) for a sample to arrive."""
        self.wait(timeout_s)
        sample, self._newest = self._newest, None
        return sample

    def read(self, timeout_s: float = 0.1) -> FtSample:
        """Request and wait for one sample; raises FtTimeoutError."""
        self.begin_read()
        return self.finish_read(timeout_s)

    def begin_read(self) -> None:
        """The first half of read(): drop any older unread reply and send the poll, so the
        caller can do other work while the sensor answers; finish_read() waits for it."""
        self._ingest(0.0)
        self._newest = None  # an older unread reply must not answer this request
        self.request()

    def finish_read(self, timeout_s: float) -> FtSample:
        """The reply to begin_read()'s poll, waiting up to timeout_s (s); raises FtTimeoutError."""
        sample = self.poll(timeout_s)
        if sample is None:
            raise FtTimeoutError(f"{self.describe()}: no sample within {timeout_s} s")
        return sample

    def tare(self, n_samples: int = 100, timeout_s: float = 0.1) -> np.ndarray:
        """Average n_samples raw readings as the new zero; returns the removed
        offset as a wrench (N, Nm, sensor frame). The sensor must be unloaded."""
        if n_samples < 1:
            raise FtError(f"tare needs at least one sample, got {n_samples}")
        scaler = self._require_scaler()
        total = np.zeros(6)
        for _ in range(n_samples):
            total += self.read(timeout_s).raw
        scaler.set_bias(total / n_samples)
        return scaler.absolute(scaler.raw_bias)

    def describe(self) -> str:
        return self.protocol

    def __enter__(self) -> "FtSensor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- helpers for back ends ----
    def _require_scaler(self) -> WrenchScaler:
        if self._scaler is None:
            raise FtError(f"{self.describe()}: call connect() before reading")
        return self._scaler

    def _publish(self, raw: np.ndarray, status: int, counter: int, now: float, latency_s: float) -> None:
        scaler = self._scaler
        absolute = scaler.absolute(raw)
        saturated = bool(np.max(np.abs(raw)) >= self._raw_saturation)
        if not saturated and self._rated_range is not None:
            saturated = bool(np.any(np.abs(absolute) > self._rated_range))
        if self._newest is not None:
            self.stats.superseded += 1
        self.stats.samples += 1
        self._newest = FtSample(now, scaler.tared(absolute), status, saturated, counter, latency_s, raw)
