"""Emulated ATI Net F/T box speaking RDT over UDP on 127.0.0.1.

Answers start realtime (0x0002: one record per datagram), start buffered
(0x0003: ``records_per_datagram`` records per datagram), stop (0x0000),
software bias (0x0042: the current load becomes the zero), reset threshold
latch (0x0041: clears ``status``) with the requested sample count (0 =
until stopped). Records are produced at ``rate_hz`` from a MeasuredWrench
(true wrench + offset + drift + noise), converted to counts with counts per
N / per Nm and clipped at 1.25x the rated range (the box's saturation).
Multi-unit mode (0x0004) is not emulated (the request is ignored, counted).
"""

from __future__ import annotations

import select
import socket
import threading
import time
from typing import Callable, Sequence

import numpy as np

from drivers.ati import rdt_codec as codec
from drivers.ati.errors import FtProtocolError
from drivers.ati.mini45 import MINI45_SI_145_5_RANGE
from sim.ft_transducer import DEFAULT_DRIFT_PER_KELVIN, DEFAULT_OFFSET, MINI45_NOISE_STD, MeasuredWrench, WrenchSource
from sim.socketcand_server import check_loopback

SATURATION_FACTOR = 1.25
INTERNAL_RATE_HZ = 7000.0  # the box's internal F/T sample rate (ft_sequence)


class EmulatedNetFtRdt:
    """A Net F/T box's RDT server (one client: the address of the last start)."""

    def __init__(
        self,
        wrench_source: WrenchSource,
        *,
        host: str = "127.0.0.1",
        port: int = codec.RDT_PORT,
        rate_hz: float = 1000.0,
        records_per_datagram: int = 4,
        counts_per_force: float = 1_000_000.0,
        counts_per_torque: float = 1_000_000.0,
        rated_range: Sequence[float] = MINI45_SI_145_5_RANGE,
        noise_std: Sequence[float] = MINI45_NOISE_STD,
        offset: Sequence[float] = DEFAULT_OFFSET,
        drift_per_kelvin: Sequence[float] = DEFAULT_DRIFT_PER_KELVIN,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if rate_hz <= 0 or records_per_datagram < 1:
            raise ValueError(f"rate_hz must be > 0 and records_per_datagram >= 1, got {rate_hz}, {records_per_datagram}")
        check_loopback(host)
        self.measured = MeasuredWrench(wrench_source, noise_std=noise_std, offset=offset,
                                       drift_per_kelvin=drift_per_kelvin, seed=seed, clock=clock)
        self.rate_hz = rate_hz
        self.records_per_datagram = records_per_datagram
        self._counts = np.array([counts_per_force] * 3 + [counts_per_torque] * 3)
        self._limit_counts = SATURATION_FACTOR * np.asarray(rated_range, dtype=float) * self._counts
        self.status = 0
        self.bias_counts = np.zeros(6)
        self.ignored_requests = 0
        self.datagrams_sent = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self.host, self.port = self._sock.getsockname()[:2]
        self._client: tuple[str, int] | None = None
        self._remaining = 0  # records left; -1 = unlimited
        self._buffered = False
        self._batch: list[bytes] = []
        self._rdt_sequence = 0
        self._clock = clock
        self._t0 = clock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "EmulatedNetFtRdt":
        self._thread = threading.Thread(target=self._serve, name="emulated-rdt", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> "EmulatedNetFtRdt":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def streaming(self) -> bool:
        return self._remaining != 0

    def counts(self) -> np.ndarray:
        """One reading in counts (int32 values, biased and clipped)."""
        raw = np.rint(self.measured.sample() * self._counts - self.bias_counts)
        return np.clip(raw, -self._limit_counts, self._limit_counts)

    # ---- server thread ----
    def _serve(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = self._clock()
        while not self._stop.is_set():
            wait = max(next_t - self._clock(), 0.0) if self.streaming else 0.1
            readable, _, _ = select.select([self._sock], [], [], wait)
            if readable:
                self._receive_commands()
            if not self.streaming:
                next_t = self._clock()
                continue
            now = self._clock()
            if now - next_t > 0.1:  # far behind (stalled): do not burst
                next_t = now
            while self.streaming and now >= next_t:
                self._emit(now)
                next_t += period

    def _receive_commands(self) -> None:
        while True:
            try:
                data, address = self._sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:
                command, count = codec.decode_request(data)
            except FtProtocolError:
                self.ignored_requests += 1
            else:
                self._command(command, count, address)
            readable, _, _ = select.select([self._sock], [], [], 0)
            if not readable:
                return

    def _command(self, command: int, count: int, address: tuple[str, int]) -> None:
        if command in (codec.CMD_START_REALTIME, codec.CMD_START_BUFFERED):
            self._client = address
            self._buffered = command == codec.CMD_START_BUFFERED
            self._batch = []
            self._remaining = count if count else -1
        elif command == codec.CMD_STOP:
            self._flush()
            self._remaining = 0
        elif command == codec.CMD_SET_SOFTWARE_BIAS:
            self.bias_counts = self.bias_counts + np.rint(self.counts())
        elif command == codec.CMD_RESET_THRESHOLD_LATCH:
            self.status = 0
        else:
            self.ignored_requests += 1

    def _emit(self, now: float) -> None:
        self._rdt_sequence = (self._rdt_sequence + 1) & 0xFFFFFFFF
        ft_sequence = int((now - self._t0) * INTERNAL_RATE_HZ) & 0xFFFFFFFF
        values = tuple(int(v) for v in self.counts())
        self._batch.append(codec.encode_record(codec.RdtRecord(self._rdt_sequence, ft_sequence, self.status, values)))
        if self._remaining > 0:
            self._remaining -= 1
        if not self._buffered or len(self._batch) >= self.records_per_datagram or self._remaining == 0:
            self._flush()

    def _flush(self) -> None:
        if self._batch and self._client is not None:
            try:
                self._sock.sendto(b"".join(self._batch), self._client)
                self.datagrams_sent += 1
            except OSError:
                pass  # the client went away; UDP has no connection to lose
        self._batch = []
