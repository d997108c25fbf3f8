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
import socket

import numpy as np

from drivers.fri.plausibility import Implausible

LATENCY_BIN_US = 1.0
LATENCY_BINS = 5000  # 0..4999 us; the last bin also holds everything later
FOREIGN_SLOTS = 8  # senders counted one by one; any further ones share the last slot (port 0)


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
    FOREIGN_DATAGRAMS = 14  # datagrams from anyone but the locked controller (dropped, never answered)
    IMPLAUSIBLE = 15  # measurements from the controller that failed a plausibility check (dropped)
    IMPLAUSIBLE_HOLDS = 16  # runs of implausible measurements that made the link hold
    REPEATED = 17  # measurements repeating the last answered one's sendSeqCount (ignored, never answered twice)


STATS_DTYPE = np.dtype(
    [
        ("counters", "<u8", (len(Counter),)),
        ("latency_hist", "<u8", (LATENCY_BINS,)),
        ("quality_hist", "<u8", (4,)),  # cycles per FriQuality
        ("latency_max_s", "<f8"),
        # per foreign sender: IPv4 address (network order as an int), port, datagrams dropped
        ("foreign_ip", "<u4", (FOREIGN_SLOTS,)),
        ("foreign_port", "<u2", (FOREIGN_SLOTS,)),
        ("foreign_count", "<u8", (FOREIGN_SLOTS,)),
        # per plausibility check (drivers.fri.plausibility.Implausible): measurements dropped
        ("implausible_by_reason", "<u8", (len(Implausible),)),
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
        self._foreign_ip = record["foreign_ip"]
        self._foreign_port = record["foreign_port"]
        self._foreign_count = record["foreign_count"]
        self.implausible_by_reason = record["implausible_by_reason"]
        self._foreign_last = None  # (addr, slot) of the last foreign sender: floods come from one
        self._foreign_used = 0

    def reset(self) -> None:
        self.counters[:] = 0
        self.latency_hist[:] = 0
        self.quality_hist[:] = 0
        self._foreign_ip[:] = 0
        self._foreign_port[:] = 0
        self._foreign_count[:] = 0
        self.implausible_by_reason[:] = 0
        self._foreign_last = None
        self._foreign_used = 0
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

    def count_foreign(self, addr) -> None:
        """One datagram dropped from ``addr`` ((host, port), not the controller)."""
        self.counters[Counter.FOREIGN_DATAGRAMS] += 1
        last = self._foreign_last
        if last is not None and last[0] == addr:
            self._foreign_count[last[1]] += 1
            return
        ip = int.from_bytes(socket.inet_aton(addr[0]), "big")
        port = addr[1]
        used = self._foreign_used
        slot = -1
        for i in range(used):
            if self._foreign_ip[i] == ip and self._foreign_port[i] == port:
                slot = i
                break
        if slot < 0:
            if used < FOREIGN_SLOTS - 1:
                slot = used
                self._foreign_used = used + 1
                self._foreign_ip[slot] = ip
                self._foreign_port[slot] = port
            else:  # the shared slot of everyone else
                slot = FOREIGN_SLOTS - 1
        self._foreign_count[slot] += 1
        self._foreign_last = (addr, slot)

    def count_implausible(self, reason: int) -> None:
        self.counters[Counter.IMPLAUSIBLE] += 1
        self.implausible_by_reason[reason] += 1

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
        "dropped_datagrams": counters["malformed_size"] + counters["malformed_id"] + counters["foreign_datagrams"]
        + counters["implausible"],
        "answer_latency_us": {
            "p50": latency_percentile_us(hist, 0.50),
            "p99": latency_percentile_us(hist, 0.99),
            "p999": latency_percentile_us(hist, 0.999),
            "max": float(record["latency_max_s"]) * 1e6,
            "bin_us": LATENCY_BIN_US,
        },
        "quality_cycles": quality,
        "foreign_senders": foreign_senders(record),
        "implausible_by_reason": implausible_by_reason(record),
    }


def foreign_senders(record) -> dict[str, int]:
    """Datagrams dropped per foreign sender, "host:port" -> count; "others"
    for the senders beyond the counted ones."""
    out = {}
    for i in range(FOREIGN_SLOTS):
        count = int(record["foreign_count"][i])
        if not count:
            continue
        if i == FOREIGN_SLOTS - 1:
            out["others"] = count
            continue
        port = int(record["foreign_port"][i])
        host = socket.inet_ntoa(int(record["foreign_ip"][i]).to_bytes(4, "big"))
        out[f"{host}:{port}"] = count
    return out


def implausible_by_reason(record) -> dict[str, int]:
    """Measurements dropped per failed plausibility check (only the nonzero ones)."""
    return {r.name.lower(): int(record["implausible_by_reason"][r]) for r in Implausible if r
            and int(record["implausible_by_reason"][r])}
