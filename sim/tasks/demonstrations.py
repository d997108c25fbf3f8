"""Scripted demonstrations of the two skill tasks: what a person would show the robot
kinesthetically, sampled at 1 kHz. The learning side fits DMPs to them exactly as it fits a
recorded kinesthetic demonstration, then improves them with PoWER (thesis 4.5.1: the imitated
swing brought the ball up, but not into the cup).

The shapes are hand-made from the tasks' physics (a pendulum swing, a catapult throw) with
round numbers; they are deliberately not optimised: at the thesis' starting parameters (37
cm, 180 cm) the swing lifts the ball above the rim and the throw lands near the basket, and
neither succeeds before policy search (tests/sim/test_skill_tasks.py checks both).
"""
from __future__ import annotations

import numpy as np

from sim.tasks import ball_in_cup, basketball

SWING_DURATION_S = 2.0
THROW_DURATION_S = 1.2


def _smooth_step(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk step 0 -> 1 over u in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


def ball_in_cup_swing(dt_s: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,) s, cup y/z (T, 2) m): one pendulum swing along y (amplitude 15 cm, period
    1.35 s, about the 37 cm string's), then a pull of 15 cm up and 15 cm forward at 1.0 s
    that throws the slack ball over the cup, and back to the start."""
    t = np.arange(0.0, SWING_DURATION_S + dt_s / 2, dt_s)
    y0, z0 = ball_in_cup.HOME_CUP_YZ_M
    amplitude, period, pull_at, lift, forward = 0.15, 1.35, 1.0, 0.15, 0.15
    envelope = _smooth_step(t / 0.3) * (1 - _smooth_step((t - pull_at) / 0.2))
    y = (y0 + amplitude * np.sin(2 * np.pi * t / period) * envelope
         + forward * (_smooth_step((t - pull_at) / 0.25) - _smooth_step((t - pull_at - 0.45) / 0.5)))
    z = z0 + lift * (_smooth_step((t - pull_at) / 0.2) - _smooth_step((t - pull_at - 0.3) / 0.6))
    return t, np.column_stack([y, z])


def basketball_throw(dt_s: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,) s, joint angles of A2, E1, A5 (T, 3) rad): a catapult throw from the home
    pose - A2 swings 0.7 rad forward in 0.4 s from 0.3 s on, A5 flicks 0.5 rad 0.1 s later;
    E1 holds."""
    t = np.arange(0.0, THROW_DURATION_S + dt_s / 2, dt_s)
    q0 = basketball.HOME_Q_RAD[list(basketball.MOVED_JOINTS)]
    start, duration = 0.3, 0.4
    a2 = q0[0] - 0.7 * _smooth_step((t - start) / duration)
    a5 = q0[2] - 0.5 * _smooth_step((t - start - 0.1) / duration)
    return t, np.column_stack([a2, np.full_like(t, q0[1]), a5])
