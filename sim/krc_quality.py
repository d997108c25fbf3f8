"""Link-quality grading of the emulated KRC.

The real KRC grades the FRI link from answer rate, latency, jitter and misses
averaged over the last 100 packets; its thresholds are not public
(HARDWARE.md section 1), so every threshold here is a setting.

Definitions used by the emulator (its own convention, not KUKA's):

- latency of a measurement: time from its send to the arrival of the first
  command whose reflSeqCount names it (seconds);
- jitter: population standard deviation of those latencies (seconds);
- a miss: a measurement with no answer within ``deadline_s`` (the cycle);
  an answer arriving later still counts toward the answer rate;
- answer rate / miss rate: fractions of the graded measurements of the
  window (a measurement is graded once answered or once its deadline passed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


from drivers.fri.codec import SEQ_MODULUS, FriQuality

_PENDING = 0
_ON_TIME = 1
_MISSED = 2


class QualityConfigError(ValueError):
    """An invalid link-quality grading setting."""


@dataclass(frozen=True)
class GradeThresholds:
    """Limits a window must meet for one grade (all of them)."""

    min_answer_rate: float
    max_latency_s: float
    max_jitter_s: float
    max_miss_rate: float

    def __post_init__(self) -> None:
        for name in ("min_answer_rate", "max_miss_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise QualityConfigError(f"quality threshold {name} must be a fraction 0..1, got {value}")
        for name in ("max_latency_s", "max_jitter_s"):
            value = getattr(self, name)
            if not value > 0.0:
                raise QualityConfigError(f"quality threshold {name} must be positive seconds, got {value}")

    def met_by(self, answer_rate: float, latency_s: float, jitter_s: float, miss_rate: float) -> bool:
        return (
            answer_rate >= self.min_answer_rate
            and latency_s <= self.max_latency_s
            and jitter_s <= self.max_jitter_s
            and miss_rate <= self.max_miss_rate
        )


def _scaled(cycle_s: float, answer: float, latency: float, jitter: float, miss: float) -> GradeThresholds:
    return GradeThresholds(answer, latency * cycle_s, jitter * cycle_s, miss)


@dataclass(frozen=True)
class QualityConfig:
    """Grading settings; ``for_cycle`` gives defaults scaled to a cycle time.

    A window below every grade's thresholds is UNACCEPTABLE; so is a window
    before ``min_samples`` measurements have been graded since the reset (the
    link has not yet shown it meets the timing).
    """

    deadline_s: float
    perfect: GradeThresholds
    ok: GradeThresholds
    bad: GradeThresholds
    window: int = 100
    min_samples: int = 100

    def __post_init__(self) -> None:
        if not 1 <= self.window <= SEQ_MODULUS // 2:
            # sequence numbers must stay unique within one window
            raise QualityConfigError(f"quality window must be 1..{SEQ_MODULUS // 2} packets, got {self.window}")
        if not 1 <= self.min_samples <= self.window:
            raise QualityConfigError(
                f"quality min_samples must be 1..window ({self.window}), got {self.min_samples}"
            )
        if not self.deadline_s > 0.0:
            raise QualityConfigError(f"quality deadline_s must be positive, got {self.deadline_s}")

    @classmethod
    def for_cycle(cls, cycle_s: float, **overrides) -> "QualityConfig":
        """Defaults for a cycle of ``cycle_s`` seconds (latency/jitter as cycle fractions)."""
        if not cycle_s > 0.0:
            raise QualityConfigError(f"cycle time must be positive, got {cycle_s}")
        base = cls(
            deadline_s=cycle_s,
            perfect=_scaled(cycle_s, answer=0.99, latency=0.3, jitter=0.2, miss=0.01),
            ok=_scaled(cycle_s, answer=0.95, latency=0.6, jitter=0.5, miss=0.10),
            bad=_scaled(cycle_s, answer=0.70, latency=1.0, jitter=1.0, miss=0.30),
        )
        return replace(base, **overrides)


@dataclass
class LinkStats:
    """The interface statistics the measurement carries."""

    answer_rate: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    miss_rate: float = 0.0
    miss_counter: int = 0
    graded: int = 0
    quality: FriQuality = field(default=FriQuality.UNACCEPTABLE)


class LinkQualityGrader:
    """Grades the last ``window`` measurements; call on_sent, on_answer, grade.

    Running sums over the window keep every call O(1) amortised (no arrays
    are built per cycle): a slot adds to them when it is graded (answered or
    overdue) and leaves them when the window overwrites it.
    """

    def __init__(self, config: QualityConfig):
        self.config = config
        n = config.window
        self._seq = [-1] * n
        self._sent_s = [0.0] * n
        self._latency_s: list[float | None] = [None] * n
        self._status = [_PENDING] * n
        self.stats = LinkStats()
        self.reset()

    def reset(self) -> None:
        n = self.config.window
        self._seq[:] = [-1] * n
        self._latency_s[:] = [None] * n
        self._status[:] = [_PENDING] * n
        self._count = 0  # measurements sent since reset
        self._oldest_pending = 0  # every slot sent before this count index is graded
        self._decided_total = 0  # measurements graded since reset
        self._n_graded = self._n_answered = self._n_missed = 0
        self._sum_lat = self._sum_lat2 = 0.0
        self.stats = LinkStats(miss_counter=self.stats.miss_counter)

    def _settle(self, i: int, status: int) -> None:
        self._status[i] = status
        self._n_graded += 1
        self._decided_total += 1
        if status == _MISSED:
            self._n_missed += 1
            self.stats.miss_counter += 1

    def _add_latency(self, i: int, latency_s: float) -> None:
        self._latency_s[i] = latency_s
        self._n_answered += 1
        self._sum_lat += latency_s
        self._sum_lat2 += latency_s * latency_s

    def _evict(self, i: int) -> None:
        status = self._status[i]
        if status == _PENDING:
            self._settle(i, _MISSED)  # overwritten before its deadline was checked
        self._n_graded -= 1
        if self._status[i] == _MISSED:
            self._n_missed -= 1
        lat = self._latency_s[i]
        if lat is not None:
            self._n_answered -= 1
            self._sum_lat -= lat
            self._sum_lat2 -= lat * lat

    def on_sent(self, seq: int, now_s: float) -> None:
        """A measurement with sendSeqCount ``seq`` left at ``now_s``."""
        n = self.config.window
        i = self._count % n
        if self._count >= n:
            self._evict(i)
        self._seq[i] = seq
        self._sent_s[i] = now_s
        self._latency_s[i] = None
        self._status[i] = _PENDING
        self._count += 1
        self._oldest_pending = max(self._oldest_pending, self._count - n)

    def on_answer(self, refl_seq: int, now_s: float) -> None:
        """A command reflecting ``refl_seq`` arrived at ``now_s``."""
        n = self.config.window
        newest = self._count - 1
        for back in range(min(self._count, n)):
            i = (newest - back) % n
            if self._seq[i] == refl_seq:
                if self._latency_s[i] is not None:
                    return  # a duplicate answer: the first one counts
                latency = now_s - self._sent_s[i]
                self._add_latency(i, latency)
                if self._status[i] == _PENDING:
                    self._settle(i, _ON_TIME if latency <= self.config.deadline_s else _MISSED)
                return

    def grade(self, now_s: float) -> LinkStats:
        """Settle overdue measurements and grade the window as of ``now_s``."""
        cfg = self.config
        n = cfg.window
        deadline = cfg.deadline_s
        k = self._oldest_pending
        while k < self._count:
            i = k % n
            if self._status[i] == _PENDING:
                if now_s - self._sent_s[i] <= deadline:
                    break
                self._settle(i, _MISSED)
            k += 1
        self._oldest_pending = k
        stats = self.stats
        graded = self._n_graded
        stats.graded = graded
        if graded == 0:
            stats.answer_rate = stats.latency_s = stats.jitter_s = stats.miss_rate = 0.0
            stats.quality = FriQuality.UNACCEPTABLE
            return stats
        answered = self._n_answered
        stats.answer_rate = answered / graded
        stats.miss_rate = self._n_missed / graded
        if answered:
            mean = self._sum_lat / answered
            stats.latency_s = mean
            stats.jitter_s = math.sqrt(max(self._sum_lat2 / answered - mean * mean, 0.0))
        else:
            stats.latency_s = stats.jitter_s = 0.0
        shown = self._decided_total >= cfg.min_samples
        stats.quality = self._classify(stats) if shown else FriQuality.UNACCEPTABLE
        return stats

    def _classify(self, s: LinkStats) -> FriQuality:
        cfg = self.config
        metrics = (s.answer_rate, s.latency_s, s.jitter_s, s.miss_rate)
        if s.answer_rate == 0.0:
            return FriQuality.UNACCEPTABLE
        if cfg.perfect.met_by(*metrics):
            return FriQuality.PERFECT
        if cfg.ok.met_by(*metrics):
            return FriQuality.OK
        if cfg.bad.met_by(*metrics):
            return FriQuality.BAD
        return FriQuality.UNACCEPTABLE
