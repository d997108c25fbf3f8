"""Deterministic synthetic cycle records (for tests and benchmarks, not for the real link).

Cycle ``k`` describes a smooth teaching motion: the TCP circles in x/y (radius
0.05 m, period 4 s) and turns about z and x, joints swing sinusoidally, forces
vary slowly. Every ``ft_gap_every``-th cycle carries no F/T sample, as when a
CAN reply misses its cycle.
"""
from __future__ import annotations

import threading
import time

import numpy as np

from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, LinkMode


def _rotation_zx(yaw: np.ndarray, roll: np.ndarray) -> np.ndarray:
    cz, sz, cx, sx = np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll)
    Rz = np.zeros((len(yaw), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cz, -sz, sz, cz, 1.0
    Rx = np.zeros((len(yaw), 3, 3))
    Rx[:, 0, 0], Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = 1.0, cx, -sx, sx, cx
    return Rz @ Rx


def _frames(t: np.ndarray, phase: float) -> np.ndarray:
    R = _rotation_zx(0.6 * np.sin(0.5 * t + phase), np.pi + 0.2 * np.sin(0.3 * t))
    p = np.stack((0.5 + 0.05 * np.cos(np.pi / 2 * t + phase), 0.05 * np.sin(np.pi / 2 * t + phase), 0.3 + 0.01 * np.sin(t)), axis=1)
    return np.concatenate((R, p[:, :, None]), axis=2).reshape(-1, 12)


def synthetic_cycles(first_cycle: int, count: int, t0_s: float = 0.0, cycle_s: float = 1e-3, ft_gap_every: int = 10) -> np.ndarray:
    """``count`` records for cycles ``first_cycle ...``, host time ``t0_s + cycle * cycle_s``."""
    k = np.arange(first_cycle, first_cycle + count, dtype=np.int64)
    t = k * cycle_s
    r = np.zeros(count, dtype=CYCLE_SAMPLE_DTYPE)
    r["cycle"] = k
    r["t_host_s"] = t0_s + t
    r["krc_time_s"] = 1000.0 + t
    r["krc_seq"] = k & 0xFFFF
    r["fri_state"] = 2
    r["quality"] = 3
    r["control"] = 2
    r["mode"] = LinkMode.TEACH
    r["answer_latency_s"] = 1e-4 + 5e-5 * np.sin(t)
    j = np.arange(7)
    r["msr_jnt_pos"] = 0.3 * np.sin(0.5 * t[:, None] + j)
    r["cmd_jnt_pos"] = r["msr_jnt_pos"] + 1e-4
    r["msr_jnt_trq"] = 10 * np.cos(0.5 * t[:, None] + j)
    r["est_ext_jnt_trq"] = np.sin(0.7 * t[:, None] + j)
    r["msr_cart_pos"] = _frames(t, 0.0)
    r["cmd_cart_pos"] = _frames(t, 0.01)
    r["setpoint_cart_pos"] = _frames(t, 0.02)
    r["est_ext_tcp_ft"] = np.stack([np.sin(0.2 * t + i) * (5 if i < 3 else 0.5) for i in range(6)], axis=1)
    r["setpoint_tcp_ft"][:, 2] = -10.0 - 2 * np.sin(t)
    r["setpoint_cart_stiffness"] = [4000.0, 4000.0, 0.0, 200.0, 200.0, 200.0]
    r["ft_valid"] = (k % ft_gap_every) != (ft_gap_every - 1) if ft_gap_every else 1
    r["ft_counter"] = k
    r["ft_t_host_s"] = r["t_host_s"] - 2e-4
    r["ft_wrench"] = np.stack([np.cos(0.25 * t + i) * (8 if i < 3 else 0.4) for i in range(6)], axis=1)
    return r


class SyntheticLink:
    """Publishes synthetic records into a ring at ``rate_hz`` from a thread, like the link would.

    Cycle ``k`` is stamped ``t_start_s + k / rate_hz`` on ``time.monotonic()``'s
    clock and published once that time has come; a late thread catches up.
    """

    def __init__(self, ring: ShmRing, rate_hz: float = 1000.0):
        self.ring = ring
        self.rate_hz = rate_hz
        self.cycles_published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="synthetic-link", daemon=True)
        self.t_start_s = 0.0

    def start(self) -> "SyntheticLink":
        self.t_start_s = time.monotonic()
        self._thread.start()
        return self

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._stop.is_set():
            due = int((time.monotonic() - self.t_start_s) * self.rate_hz) + 1
            if due > self.cycles_published:
                batch = synthetic_cycles(self.cycles_published, due - self.cycles_published, self.t_start_s, period)
                for rec in batch:
                    self.ring.push(rec)
                self.cycles_published = due
            time.sleep(period / 2)

    def stop(self) -> int:
        self._stop.set()
        self._thread.join()
        return self.cycles_published
