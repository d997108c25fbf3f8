"""Clock alignment between the host, the robot controller and the F/T stream (seconds).

- *How does the controller's clock map to the host clock?*
  :func:`estimate_clock_offset` fits ``host = remote + offset + drift * remote``
  to pairs of (remote stamp, host receive time), e.g. the controller's cycle
  clock against the host's receive time of each measurement. The recorder
  writes this fit (offset, drift, jitter) into every link statistics message
  and the episode's end record. FRI's timestamp is float32: unwrap it into
  float64 seconds before it grows past a few thousand seconds (its
  resolution at 10^4 s is about 1 ms); the recorder counts cycles instead.
- :func:`align_to_cycles` resamples F/T samples at controller cycle times
  (the reader puts each F/T sample on the controller clock by its host stamp
  first), marking cycles no sample is near.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import ClockAlignmentError


def _as_series(times_s: ArrayLike, values: ArrayLike, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(times_s, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or v.shape[:1] != t.shape:
        raise ClockAlignmentError(f"{name}: need one value per time stamp, got {t.shape} times and {v.shape} values")
    if t.size < 2:
        raise ClockAlignmentError(f"{name}: need at least 2 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ClockAlignmentError(f"{name}: times or values contain NaN or infinite entries")
    if np.any(np.diff(t) <= 0.0):
        raise ClockAlignmentError(f"{name}: time stamps must be strictly increasing")
    return t, v


@dataclass(frozen=True)
class ClockOffset:
    """``host = remote + offset_s + drift * (remote - reference_remote_s)`` for the
    least-delayed packets (``drift`` in parts per million in ``drift_ppm``).
    ``offset_s`` includes the smallest transport latency, which stamps alone
    cannot separate from the clock offset. ``jitter_s``: standard deviation
    of the delays around that line."""

    offset_s: float
    drift_ppm: float
    jitter_s: float
    reference_remote_s: float

    def to_host(self, remote_times_s: ArrayLike) -> NDArray[np.float64]:
        r = np.asarray(remote_times_s, dtype=float)
        return r + self.offset_s + self.drift_ppm * 1e-6 * (r - self.reference_remote_s)


def estimate_clock_offset(remote_times_s: ArrayLike, host_times_s: ArrayLike) -> ClockOffset:
    """Map a remote clock onto the host clock from (remote stamp, host receive time) pairs."""
    remote, host = _as_series(remote_times_s, host_times_s, "remote/host stamps")
    if remote.size < 3:
        raise ClockAlignmentError(f"need at least 3 stamp pairs to fit offset and drift, got {remote.size}")
    reference = float(remote[0])
    x = remote - reference
    d = host - remote
    slope, intercept = np.polyfit(x, d, 1)
    residual = d - (intercept + slope * x)
    return ClockOffset(
        offset_s=float(intercept + residual.min()),
        drift_ppm=float(slope * 1e6),
        jitter_s=float(residual.std()),
        reference_remote_s=reference,
    )


@dataclass(frozen=True)
class AlignedSamples:
    """Samples resampled at cycle times: ``values`` (M, ...) and ``valid`` (M,)
    false where no sample lay within the allowed gap (values there are NaN)."""

    values: NDArray[np.float64]
    valid: NDArray[np.bool_]

    @property
    def missing_count(self) -> int:
        return int(np.count_nonzero(~self.valid))


def align_to_cycles(
    sample_times_s: ArrayLike,
    samples: ArrayLike,
    cycle_times_s: ArrayLike,
    max_gap_s: float,
    method: str = "nearest",
) -> AlignedSamples:
    """Resample F/T samples (N, ...) at FRI cycle times (M,), both on the same clock.

    ``nearest`` takes the closest sample if it is within ``max_gap_s`` of the
    cycle time; ``linear`` interpolates between the two samples around the
    cycle time if both are within ``max_gap_s`` of it. Correct a known delay
    first (``sample_times_s - delay.delay_s``).
    """
    t, v = _as_series(sample_times_s, samples, "samples")
    cycles = np.asarray(cycle_times_s, dtype=float)
    if cycles.ndim != 1:
        raise ClockAlignmentError(f"cycle times must be 1-D, got shape {cycles.shape}")
    if not max_gap_s > 0.0:
        raise ClockAlignmentError(f"max_gap_s must be positive, got {max_gap_s}")
    upper = np.clip(np.searchsorted(t, cycles), 1, t.size - 1)
    lower = upper - 1
    gap_lower = np.abs(cycles - t[lower])
    gap_upper = np.abs(t[upper] - cycles)
    if method == "nearest":
        index = np.where(gap_upper < gap_lower, upper, lower)
        valid = np.minimum(gap_lower, gap_upper) <= max_gap_s
        values = v[index].astype(float)
    elif method == "linear":
        inside = (cycles >= t[0]) & (cycles <= t[-1])
        valid = inside & (gap_lower <= max_gap_s) & (gap_upper <= max_gap_s)
        weight = (cycles - t[lower]) / (t[upper] - t[lower])
        weight = weight.reshape((-1,) + (1,) * (v.ndim - 1))
        values = (1.0 - weight) * v[lower] + weight * v[upper]
    else:
        raise ClockAlignmentError(f"method must be 'nearest' or 'linear', got {method!r}")
    values[~valid] = np.nan
    return AlignedSamples(values=values, valid=valid)
