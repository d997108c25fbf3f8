"""Latency and clock alignment between the F/T stream and the FRI stream (seconds).

Two questions, two tools:

- *How late does one stream show the same event?* :func:`estimate_delay`
  cross-correlates two signals of the same physical quantity, e.g. the
  sensor's force magnitude and the magnitude of the KRC's ``estExtTcpFT``
  (:func:`force_magnitude`), both on the host monotonic clock.
- *How does a remote clock map to the host clock?* :func:`estimate_clock_offset`
  fits ``host = remote + offset + drift * remote`` to pairs of (remote
  stamp, host receive time), e.g. FRI's KRC ``timestamp`` against the
  host's receive time. FRI's timestamp is float32: unwrap it into float64
  seconds before it grows past a few thousand seconds (its resolution at
  10^4 s is about 1 ms).

:func:`align_to_cycles` then resamples F/T samples at FRI cycle times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import correlate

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


def _window_sums(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Sums of every run of ``width`` consecutive elements."""
    c = np.concatenate(([0.0], np.cumsum(x)))
    return c[width:] - c[:-width]


def force_magnitude(wrenches: ArrayLike) -> NDArray[np.float64]:
    """|f| (N) of each row of an (N, 6) wrench array ``[fx fy fz ...]``."""
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise ClockAlignmentError(f"wrenches must have shape (N, 6), got {w.shape}")
    return np.linalg.norm(w[:, :3], axis=1)


@dataclass(frozen=True)
class DelayEstimate:
    """``delay_s``: the delayed stream shows events this much later than the
    reference (negative: earlier). Correct it with ``t - delay_s``.
    ``correlation``: Pearson correlation of the two signals at the integer
    lag of the peak, -1..1 (1 = identical shape), the confidence of the estimate.
    ``resolution_s``: the resampling grid step (the estimate is refined below
    it by parabolic interpolation of the correlation peak)."""

    delay_s: float
    correlation: float
    resolution_s: float


def estimate_delay(
    reference_times_s: ArrayLike,
    reference_values: ArrayLike,
    delayed_times_s: ArrayLike,
    delayed_values: ArrayLike,
    max_delay_s: float,
    grid_step_s: float | None = None,
    min_correlation: float = 0.5,
) -> DelayEstimate:
    """Delay of one stream against another by cross-correlation, searched within +-max_delay_s.

    Both are resampled (linear interpolation) on a common grid over their
    overlap; ``grid_step_s`` defaults to a tenth of the reference's median
    sample period (contact onsets make the correlation peak a cusp, which a
    parabola through coarse lags would misplace). Raises :class:`ClockAlignmentError` when the signals barely
    vary, do not correlate (``min_correlation``), or peak at the search
    limit (the delay may be larger than ``max_delay_s``).
    """
    t_ref, x_ref = _as_series(reference_times_s, reference_values, "reference")
    t_del, x_del = _as_series(delayed_times_s, delayed_values, "delayed")
    if x_ref.ndim != 1 or x_del.ndim != 1:
        raise ClockAlignmentError("estimate_delay takes one scalar signal per stream (e.g. force_magnitude)")
    step = float(np.median(np.diff(t_ref))) / 10.0 if grid_step_s is None else float(grid_step_s)
    if not (step > 0.0 and max_delay_s > 0.0):
        raise ClockAlignmentError(f"grid step and max delay must be positive, got {step} s and {max_delay_s} s")
    start, stop = max(t_ref[0], t_del[0]), min(t_ref[-1], t_del[-1])
    max_lag = int(np.ceil(max_delay_s / step))
    grid = np.arange(start, stop, step)
    if grid.size < 4 * max_lag + 8:
        raise ClockAlignmentError(
            f"the streams overlap for {max(stop - start, 0.0):.3f} s: too short to search delays up to {max_delay_s} s"
        )
    a = np.interp(grid, t_ref, x_ref)
    b = np.interp(grid, t_del, x_del)
    # Pearson correlation of the reference's inner part against every window
    # of the delayed signal: the same number of terms at every lag, so the
    # peak is not pulled toward zero lag by shrinking overlap.
    inner = a[max_lag : a.size - max_lag]
    inner = inner - inner.mean()
    m = inner.size
    b = b - b.mean()  # keeps the running sums below well conditioned
    window_sum = _window_sums(b, m)
    window_sq = _window_sums(b * b, m)
    window_norm = np.sqrt(np.maximum(window_sq - window_sum**2 / m, 0.0))
    inner_norm = np.linalg.norm(inner)
    if inner_norm < 1e-9 * np.sqrt(m) or window_norm.min() < 1e-9 * np.sqrt(m):
        raise ClockAlignmentError("one of the signals does not vary: excite the sensor (push, tap) while recording")
    pearson = correlate(b, inner, mode="valid") / (inner_norm * window_norm)  # index j is lag j - max_lag
    peak = int(np.argmax(pearson))
    if peak in (0, pearson.size - 1):
        raise ClockAlignmentError(
            f"the correlation peaks at the search limit ({max_delay_s} s): the delay may be larger; widen max_delay_s"
        )
    left, mid, right = pearson[peak - 1 : peak + 2]
    curvature = left - 2.0 * mid + right
    fraction = 0.5 * (left - right) / curvature if curvature < 0.0 else 0.0
    lag = peak - max_lag
    correlation = float(mid)
    if correlation < min_correlation:
        raise ClockAlignmentError(
            f"the streams correlate only {correlation:.2f} at the best lag (need {min_correlation}): "
            "are they the same quantity, and did it change during the recording?"
        )
    return DelayEstimate(delay_s=(lag + fraction) * step, correlation=correlation, resolution_s=step)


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
