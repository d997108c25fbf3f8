"""Moves on a slower FRI cycle (4 ms, a rate the KRC offers) with the default per-cycle step
(0.5 mm): the link's setpoint moves at most one step per cycle, 0.125 m/s. A move planned faster
ended with the arm still 99 mm short of the stroke's start (a 0.29 m approach at 0.3 m/s), and the
stroke was then refused for its start offset. Now a faster trajectory is refused before it starts,
naming the step, and the appliance's own moves are planned within it. REAL appliance, lockstep
emulator with the clock held."""
import numpy as np
import pytest

from appliance.motion import CheckedMotion
from appliance.service import Appliance
from drivers.fri.safety import TrajectoryRejected
from drivers.fri.trajectory import point_to_point
from tests.support.real_appliance import appliance_config, bring_up

CYCLE_MS = 4.0


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    config = appliance_config()
    config.robot.cycle_ms = CYCLE_MS
    a = bring_up(Appliance(config.validate(), tmp_path_factory.mktemp("appliance"), lockstep=True, hold_clock=True))
    yield a
    a.stop()


def test_the_link_states_the_speeds_its_steps_allow_on_the_cycle(app):
    assert app.client.cycle_s == pytest.approx(CYCLE_MS / 1000.0)
    assert app.client.max_speeds == pytest.approx((0.0005 / 0.004, 0.002 / 0.004))
    preview = dict(app.preview_action("mode:teach").details)
    assert preview["speed limit"] == "0.125 m/s", preview


def test_a_move_faster_than_the_steps_allow_is_refused_before_it_starts(app):
    here = app.client.status().msr_cart_pos
    goal = np.asarray(here, dtype=float).reshape(3, 4).copy()
    goal[1, 3] -= 0.2
    points = point_to_point(here, goal.reshape(12), 1.875 * 0.2 / 0.3)  # peaks at 0.3 m/s
    cycles = app.client.status().cycles
    with pytest.raises(TrajectoryRejected, match=r"0\.125 m/s \(max_step_m = 0\.0005 m per 4 ms FRI cycle\)"):
        app.client.execute(points)
    assert app.link_status().mode == "hold" and app.client.status().cycles - cycles < 5


def test_a_checked_move_is_planned_within_the_steps_and_reaches_its_goal(app):
    motion = CheckedMotion(app, speed_m_s=0.3)  # the emulator runner's approach speed
    start = motion.measured_pose()
    goal = start.copy()
    goal[:3, 3] += np.array([0.0, -0.25, -0.05])
    motion.move_to(goal, "a far point")
    error_m = np.linalg.norm(motion.measured_pose()[:3, 3] - goal[:3, 3])
    assert error_m < 0.003, f"{1000 * error_m:.1f} mm short of the goal"
    motion.move_to(start, "the start")
