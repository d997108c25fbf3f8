"""The virtual demonstrator on the real physics (in-process bench): a planing-like stroke along the grain,
the knob-to-handle hand-over, human variability, the same stroke however often the planner looks, refusal of
bad hand commands."""
import numpy as np
import pytest

from sim.demonstrator import EmulatedHand, HandCommandError, HumanVariation, ScriptedDemonstrator, knob_share
from sim.emulated_hand import rotation_vector
from sim.planing import demo_spec
from tests.support.physics_bench import PhysicsBench


def stroke_log(bench, summary):
    log = np.array(bench.log)
    inside = (log[:, 0] >= summary["stroke_start_sim_s"]) & (log[:, 0] <= summary["stroke_end_sim_s"])
    return log[inside]


@pytest.fixture(scope="module")
def demo_b():
    bench = PhysicsBench(steps_per_call=5)
    return bench, ScriptedDemonstrator(bench, "B", seed=1, wait_for_s=bench.run_for_s).run()


def test_the_demonstration_is_a_planing_stroke_along_the_grain(demo_b):
    bench, summary = demo_b
    log = stroke_log(bench, summary)
    duration = log[-1, 0] - log[0, 0]
    assert 1.0 <= duration <= 2.0
    assert 20.0 <= log[:, 3].max() <= 45.0  # contact normal force, blade pull-in included
    travel = log[-1, 1] - log[0, 1]
    assert travel == pytest.approx(summary["planned_travel_m"], abs=0.03)  # forward along +y, the grain
    assert np.all(np.diff(log[:, 1]) > -1e-4)  # never backwards
    assert np.ptp(log[:, 2]) < 0.003  # the sole stays on the board
    # light at the start and the end, firmest in the middle (the sin^2 bump of the typical demonstration)
    thirds = np.array_split(log[:, 3], 3)
    assert thirds[1].mean() > 1.5 * max(thirds[0].mean(), thirds[2].mean())
    stroke = summary["stroke"]
    assert 0.1 <= stroke["chips_mass_g"] <= 1.5
    assert bench.planing.read_scale_g() == pytest.approx(stroke["chips_mass_g"], abs=0.03)


def test_the_hand_lets_go_after_the_demonstration(demo_b):
    bench, _ = demo_b
    assert not bench.hand.engaged


def test_the_stroke_is_the_same_bit_for_bit_however_often_the_planner_looks(demo_b):
    """The hand runs the programme on the simulated clock: a planner looking every 150 ms (polling)
    instead of waiting for the programme's end gets the identical stroke."""
    bench, summary = demo_b
    slow = PhysicsBench(steps_per_call=150)
    again = ScriptedDemonstrator(slow, "B", seed=1).run()
    assert again["stroke"] == summary["stroke"]
    assert again["peak_contact_force_n"] == summary["peak_contact_force_n"]
    n = len(stroke_log(bench, summary))
    np.testing.assert_array_equal(stroke_log(slow, again)[:n], stroke_log(bench, summary))


def test_seeds_vary_the_stroke_like_a_person():
    draws = [HumanVariation.draw(seed) for seed in range(20)]
    peaks = np.array([d.peak_force_factor for d in draws])
    durations = np.array([d.duration_factor for d in draws])
    assert 0.02 < peaks.std() < 0.12 and 0.02 < durations.std() < 0.12
    assert len({round(d.wobble_phase, 6) for d in draws}) == 20
    assert HumanVariation.draw(3) == HumanVariation.draw(3)
    spec = demo_spec("A")
    planned = [ScriptedDemonstrator(None, "A", seed=s).variation.peak_force_factor * spec.peak_force_n for s in (0, 1)]
    assert planned[0] != planned[1]


def test_knob_at_the_start_both_in_the_middle_handle_at_the_end():
    assert knob_share(0.0) == 1.0
    assert knob_share(0.5) == pytest.approx(0.5)
    assert knob_share(1.0) == pytest.approx(0.0)
    assert knob_share(0.5, shift=0.1) > 0.5


def test_bad_hand_commands_are_refused():
    bench = PhysicsBench()
    hand = EmulatedHand(bench.physics)
    good = {"position_m": [0.5, 0, 0.1], "stiffness_n_m": [1, 1, 1]}
    with pytest.raises(HandCommandError, match="position_m"):
        hand.set({"stiffness_n_m": [1, 1, 1]})
    with pytest.raises(HandCommandError, match="3 finite numbers"):
        hand.set({**good, "velocity_m_s": [0, float("nan"), 0]})
    with pytest.raises(HandCommandError, match="press_n >= 0"):
        hand.set({**good, "press_n": -5})
    move = {"kind": "move", "duration_s": 1.0, "offset_m": [0, 0, 0.1], "stiffness_n_m": [1, 1, 1]}
    with pytest.raises(HandCommandError, match="non-empty list"):
        hand.run_programme({"phases": []})
    with pytest.raises(HandCommandError, match="positive duration_s"):
        hand.run_programme({"phases": [{**move, "duration_s": 0}]})
    with pytest.raises(HandCommandError, match="kind must be"):
        hand.run_programme({"phases": [{**move, "kind": "dance"}]})
    with pytest.raises(HandCommandError, match="peak_n"):
        hand.run_programme({"phases": [{**move, "kind": "stroke"}]})
    with pytest.raises(HandCommandError, match="'up' must not be zero"):
        hand.run_programme({"phases": [move], "up": [0, 0, 0]})
    with pytest.raises(HandCommandError, match="turn_s >= 0"):
        hand.run_programme({"phases": [move], "turn_s": -1.0})
    assert not hand.engaged


class JointSpeedBench(PhysicsBench):
    """The bench, keeping the fastest each joint turned (rad/s) between two steps."""

    def __init__(self):
        super().__init__()
        self.peak_joint_speed = np.zeros(7)

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            before = self.physics.q_rad
            super().step()
            np.maximum(self.peak_joint_speed, np.abs(self.physics.q_rad - before) / 0.001, out=self.peak_joint_speed)


def test_a_plane_turned_away_from_level_is_turned_back_no_faster_than_the_arm_can_turn():
    """A demonstration that starts with the plane turned 55 degrees about axis 7 (as a hand left it):
    the person turns it back while carrying it. A step of the wrist's reference turned axis 7 at
    about twice its rated speed, which the link drops as implausible (in lockstep: a lost link)."""
    from drivers.fri.safety import LWR_JOINT_SPEED_RAD_S

    bench = JointSpeedBench()
    q = bench.physics.home_q_rad()
    q[6] += np.radians(55.0)
    bench.physics.reset(q)
    summary = ScriptedDemonstrator(bench, "B", seed=1, wait_for_s=bench.run_for_s).run()
    assert np.all(bench.peak_joint_speed < LWR_JOINT_SPEED_RAD_S), bench.peak_joint_speed / LWR_JOINT_SPEED_RAD_S
    assert summary["stroke"]["chips_mass_g"] > 0.1  # turned back in time for the stroke
    level = np.asarray(ScriptedDemonstrator(bench, "B").plan(bench.planing.board_state("B", 0), np.zeros(3))["orientation"])
    assert np.degrees(np.linalg.norm(rotation_vector(level @ bench.physics.tcp_pose()[:3, :3].T))) < 3.0
