"""Scripted demonstrations of the two skill tasks: what a person would show the robot
kinesthetically, sampled at 1 kHz. The learning side fits DMPs to them exactly as it fits a
recorded kinesthetic demonstration, then improves them with PoWER (thesis 4.5.1: the imitated
swing brought the ball up, but not into the cup).

Both are motions the LWR 4+ can make: the fitted DMPs keep every axis within 90 % of its
speed and acceleration limits and inside its ranges (the link's own check,
drivers/fri/joint_safety.py; tests/sim/test_skill_tasks.py), so a target rollout on the robot
is not refused. The cup's speed is what the arm lacks (about 0.7 m/s along y before A2 or
A3 reach their limits), so the swing pumps the pendulum over two and a half periods instead
of throwing the ball up with one fast pull; the throw uses a long holder (its lever) and a
hard stop at a moderate A2 speed instead of a fast swing.

The shapes are hand-made from the tasks' physics (a pumped pendulum, a catapult throw) with
round numbers, a few tried in simulation; they are not optimised: at the thesis' starting
parameters (37 cm, 180 cm) the swing lifts the ball above the rim and the throw lands short
of the basket, and neither succeeds before policy search (tests/sim/test_skill_tasks.py).
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from sim.tasks import ball_in_cup, basketball

SWING_DURATION_S = 3.8
#: Standard deviation (s) of the Gaussian that rounds the swing's turns.
TURN_SMOOTHING_S = 0.04
THROW_DURATION_S = 1.5


def _smooth_step(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk step 0 -> 1 over u in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


def ball_in_cup_swing(dt_s: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,) s, cup y/z (T, 2) m): a pumping swing along y from the home - the cup moves
    at a steady 0.64 m/s and turns round (over ~0.1 s) every half period of the 37 cm
    pendulum, 1.3 s lengthening 5 % per second as the swing grows (a pendulum's period grows
    with its amplitude) - for 3.2 s, when the ball is up on the far side; then the cup stops
    under it. From 2.8 s the cup dips 16 cm over 0.6 s (the ball rises over the rim relative
    to the cup) and comes back up over 0.5 s. Energy goes into a swing at the cup's turns,
    so a steady speed with quick turns pumps more within the axis speeds than a sinusoid of
    the same peak speed."""
    t = np.arange(0.0, SWING_DURATION_S + dt_s / 2, dt_s)
    y0, z0 = ball_in_cup.HOME_CUP_YZ_M
    speed, period, lengthening, stop, dip, dip_at = 0.64, 1.3, 0.05, 3.2, 0.16, 2.8
    phase = np.cumsum(dt_s / (period * (1 + lengthening * t)))
    velocity = np.where(t < stop, speed * np.sign(np.sin(2 * np.pi * phase)), 0.0)
    velocity = gaussian_filter1d(velocity, TURN_SMOOTHING_S / dt_s, mode="nearest")
    y = y0 - speed * period / 4 * _smooth_step(t / 0.3) + np.cumsum(velocity) * dt_s
    z = z0 - dip * _smooth_step((t - dip_at) / 0.6) * (1 - _smooth_step((t - dip_at - 0.6) / 0.5))
    return t, np.column_stack([y, z])


def _trapezoid_move(t: np.ndarray, start_s: float, delta: float, speed: float, acceleration: float) -> np.ndarray:
    """Offset (T,) of a move by `delta` starting at `start_s`: accelerating at `acceleration`
    to `speed`, cruising, decelerating at `acceleration` to rest (units: those of delta per s,
    per s^2). A catapult needs the hard stop at full speed: a minimum-jerk move of the same
    peak speed would brake too gently for the ball to leave the holder fast."""
    distance = abs(delta)
    speed = min(speed, np.sqrt(distance * acceleration))
    ramp = speed / acceleration
    cruise = distance / speed - ramp
    velocity = np.interp(t - start_s, [0.0, ramp, ramp + cruise, 2 * ramp + cruise], [0.0, speed, speed, 0.0],
                         left=0.0, right=0.0)
    dt = t[1] - t[0]
    return np.sign(delta) * np.concatenate([[0.0], np.cumsum(0.5 * (velocity[1:] + velocity[:-1])) * dt])


def basketball_throw(dt_s: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,) s, joint angles of A2, E1, A5 (T, 3) rad): a catapult throw from the home
    pose - from 0.3 s A2 swings 0.9 rad forward at 60 deg/s (ramps of 800 deg/s^2), and A5
    flicks the holder 0.6 rad forward at 90 deg/s (ramps of 3000 deg/s^2) from 0.75 s; E1
    holds. The fitted DMP's peak axis speeds: A2 55 %, A5 51 % of the LWR's 110 and 184 deg/s."""
    t = np.arange(0.0, THROW_DURATION_S + dt_s / 2, dt_s)
    q0 = basketball.HOME_Q_RAD[list(basketball.MOVED_JOINTS)]
    a2 = q0[0] + _trapezoid_move(t, 0.3, -0.9, np.deg2rad(60.0), np.deg2rad(800.0))
    a5 = q0[2] + _trapezoid_move(t, 0.75, -0.6, np.deg2rad(90.0), np.deg2rad(3000.0))
    return t, np.column_stack([a2, np.full_like(t, q0[1]), a5])
