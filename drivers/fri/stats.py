"""Link statistics: counters, an answer-latency histogram with fixed 1 us
bins (measurement arrival to command sent), and the KRC-reported quality.

The numbers live in one STATS_DTYPE record, which the link process keeps
in its shared status block, so any process reads them live. The per-cycle
update touches a few preallocated array elements and nothing else.
"""
from __future__ import annotations

import enum
import json
import os

import numpy as np

LATENCY_BIN_US = 1.0
LATENCY_BINS = 5000  # 0..4999 us; the last bin also holds everything later


class Counter(enum.IntEnum):
    CYCLES = 0  # measurements answered
    DEADLINE_MISSES = 1  # answers later than the deadline after arrival
    MALFORMED_SIZE = 2  # datagrams of the wrong size (dropped)
    MALFORMED_ID = 3  # right size, wrong datagram id or packetSize (dropped)
    LOST_MEASUREMENTS = 4  # gaps in the KRC's sendSeqCount
    OUT_OF_ORDER = 5  # measurements older than or equal to the last one
    LINK_LOSSES = 6  # link-loss events (no measurement within the timeout)
    STEP_CLAMPS = 7  # cycles whose setpoint step was limited
    FORCE_CLAMPS = 8  # cycles whose commanded force was limited
    WATCHDOG_HOLDS = 9  # execute streams that ran dry or stalled
    SEND_ERRORS = 10  # sendto failures
    ESTOPS = 11  # e-stop latches (commanded or force limit)
    FT_MISSING = 12  # cycles without a fresh F/T sample (sensor configured)
    FT_ERRORS = 13  # F/T transport failures while polling


STATS_DTYPE = np.dtype(
    [
        ("counters", "<u8", (len(Counter),)),
        ("latency_hist", "<u8", (LATENCY_BINS,)),
        ("quality_hist", "<u8", (4,)),  # cycles per FriQuality
        ("latency_max_s", "<f8"),
    ]
)


def latency_percentile_us(hist: np.ndarray, q: float) -> float:
    """The q-quantile (0..1) of a latency histogram: upper edge of the bin
    the quantile falls in, microseconds; NaN for an empty histogram."""
    total = int(hist.sum())
    if total == 0:
        return float("nan")
    rank = max(1, int(np.ceil(q * total)))
    index = int(np.searchsorted(np.cumsum(hist), rank))
    return (index + 1) * LATENCY_BIN_US


class LinkStats:
    """Statistics over one STATS_DTYPE record (a local one unless given)."""

    def __init__(self, record=None):
        if record is None:
            self._owned = np.zeros((), STATS_DTYPE)
            record = self._owned
        self.record = record
        self.counters = record["counters"]
        self.latency_hist = record["latency_hist"]
        self.quality_hist = record["quality_hist"]
        self._last_bin = LATENCY_BINS - 1
        self._inv_bin_s = 1e6 / LATENCY_BIN_US
        self._max_s = 0.0

    def reset(self) -> None:
        self.counters[:] = 0
        self.latency_hist[:] = 0
        self.quality_hist[:] = 0
        self.record["latency_max_s"] = 0.0
        self._max_s = 0.0

    def record_cycle(self, latency_s: float, quality: int, deadline_s: float) -> None:
        """One answered measurement (hot path)."""
        counters = self.counters
        counters[0] += 1
        index = int(latency_s * self._inv_bin_s)
        self.latency_hist[index if index < self._last_bin else self._last_bin] += 1
        if latency_s > deadline_s:
            counters[1] += 1
        if 0 <= quality < 4:
            self.quality_hist[quality] += 1
        if latency_s > self._max_s:
            self._max_s = latency_s
            self.record["latency_max_s"] = latency_s

    def count(self, counter: Counter, n: int = 1) -> None:
        self.counters[counter] += n

    def get(self, counter: Counter) -> int:
        return int(self.counters[counter])

    def percentile_us(self, q: float) -> float:
        return latency_percentile_us(self.latency_hist, q)

    def summary(self) -> dict:
        """Everything as plain numbers (for JSON and printing)."""
        return summarize(self.record)

    def to_json(self, path: str | os.PathLike) -> None:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.summary(), f, indent=2)
            f.write("\n")


def summarize(record) -> dict:
    """A STATS_DTYPE record as a dict of plain numbers."""
    hist = np.array(record["latency_hist"])  # copy: the writer keeps counting
    counters = {c.name.lower(): int(record["counters"][c]) for c in Counter}
    quality = {q: int(record["quality_hist"][i]) for i, q in enumerate(("unacceptable", "bad", "ok", "perfect"))}
    return {
        **counters,
        "dropped_datagrams": counters["malformed_size"] + counters["malformed_id"],
        "answer_latency_us": {
            "p50": latency_percentile_us(hist, 0.50),
            "p99": latency_percentile_us(hist, 0.99),
            "p999": latency_percentile_us(hist, 0.999),
            "max": float(record["latency_max_s"]) * 1e6,
            "bin_us": LATENCY_BIN_US,
        },
        "quality_cycles": quality,
    }
