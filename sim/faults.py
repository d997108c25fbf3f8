"""Seeded fault injection on one datagram path (loss, delay, duplicate, reorder).

A FaultyPath sits between a sender and the socket (or between the socket and
a receiver): ``submit`` hands it a datagram, ``release`` delivers what is due.
Decisions come from a private ``random.Random(seed)``, so a run is
reproducible given the seed and the order of datagrams.
"""
from __future__ import annotations

import heapq
import random
from dataclasses import asdict, dataclass
from typing import Callable

#: A datagram held back for reordering goes out after this long even if no
#: later datagram overtakes it (seconds).
REORDER_MAX_HOLD_S = 0.010


class FaultConfigError(ValueError):
    """An invalid fault-injection setting."""


@dataclass(frozen=True)
class FaultConfig:
    """Percentages 0..100 per datagram; delays in milliseconds."""

    loss_pct: float = 0.0
    delay_ms: float = 0.0
    delay_jitter_ms: float = 0.0
    duplicate_pct: float = 0.0
    reorder_pct: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss_pct", "duplicate_pct", "reorder_pct"):
            value = getattr(self, name)
            if not 0.0 <= value <= 100.0:
                raise FaultConfigError(f"fault {name} must be a percentage 0..100, got {value}")
        for name in ("delay_ms", "delay_jitter_ms"):
            value = getattr(self, name)
            if not 0.0 <= value <= 10_000.0:
                raise FaultConfigError(f"fault {name} must be 0..10000 ms, got {value}")

    @property
    def active(self) -> bool:
        return bool(self.loss_pct or self.delay_ms or self.delay_jitter_ms or self.duplicate_pct or self.reorder_pct)

    @classmethod
    def from_dict(cls, values: dict) -> "FaultConfig":
        known = set(cls.__dataclass_fields__)
        unknown = set(values) - known
        if unknown:
            raise FaultConfigError(f"unknown fault setting(s) {sorted(unknown)}; known: {sorted(known)}")
        try:
            return cls(**{k: (int(v) if k == "seed" else float(v)) for k, v in values.items()})
        except (TypeError, ValueError) as exc:
            if isinstance(exc, FaultConfigError):
                raise
            raise FaultConfigError(f"fault settings must be numbers: {exc}") from None

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class FaultCounters:
    submitted: int = 0
    dropped: int = 0
    duplicated: int = 0
    delayed: int = 0
    reordered: int = 0
    delivered: int = 0


class FaultyPath:
    """One direction of a link with seeded faults; inactive = pass-through."""

    def __init__(self, config: FaultConfig | None = None):
        self.counters = FaultCounters()
        self._queue: list[tuple[float, int, bytes]] = []
        self._order = 0
        self._held: tuple[float, bytes] | None = None
        self.configure(config or FaultConfig())

    def configure(self, config: FaultConfig) -> None:
        """Replace the settings and restart the random stream from the seed."""
        self.config = config
        self.active = config.active
        self._rng = random.Random(config.seed)
        self._loss = config.loss_pct / 100.0
        self._dup = config.duplicate_pct / 100.0
        self._reorder = config.reorder_pct / 100.0
        self._delay_s = config.delay_ms / 1000.0
        self._jitter_s = config.delay_jitter_ms / 1000.0

    def _schedule(self, at_s: float, data: bytes) -> None:
        self._order += 1
        heapq.heappush(self._queue, (at_s, self._order, data))

    def submit(self, data: bytes, now_s: float) -> None:
        """Hand over one datagram sent at ``now_s``; it comes out of release()."""
        c = self.counters
        c.submitted += 1
        rng = self._rng
        if self._loss and rng.random() < self._loss:
            c.dropped += 1
            return
        at_s = now_s
        if self._delay_s or self._jitter_s:
            at_s += self._delay_s + (rng.random() * self._jitter_s if self._jitter_s else 0.0)
            c.delayed += 1
        if self._reorder and self._held is None and rng.random() < self._reorder:
            self._held = (at_s, data)
            c.reordered += 1
        else:
            self._schedule(at_s, data)
            if self._held is not None:
                # the held datagram goes right after the one that overtook it
                self._schedule(at_s, self._held[1])
                self._held = None
        if self._dup and rng.random() < self._dup:
            self._schedule(at_s, data)
            c.duplicated += 1

    def next_release_s(self) -> float | None:
        """When the next datagram is due (None: nothing waiting)."""
        times = []
        if self._queue:
            times.append(self._queue[0][0])
        if self._held is not None:
            times.append(self._held[0] + REORDER_MAX_HOLD_S)
        return min(times) if times else None

    def release(self, now_s: float, deliver: Callable[[bytes], None]) -> int:
        """Deliver every datagram due by ``now_s`` in order; returns how many."""
        if self._held is not None and now_s >= self._held[0] + REORDER_MAX_HOLD_S:
            self._schedule(self._held[0], self._held[1])
            self._held = None
        n = 0
        queue = self._queue
        while queue and queue[0][0] <= now_s:
            deliver(heapq.heappop(queue)[2])
            n += 1
        self.counters.delivered += n
        return n
