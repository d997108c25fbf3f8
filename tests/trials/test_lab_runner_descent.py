"""The lab runner's guarded descent (appliance/trials/lab_runner.py): a moment's link loss during
the descent is retried once from above the stroke's start; anything else, or a second loss, is
refused with what to do, the arm lifted back above the start each time."""
from types import SimpleNamespace

import numpy as np
import pytest

from appliance.api import BoardFrame
from appliance.motion import MotionAborted, NoContact
from appliance.trials.lab_runner import LabRunnerError, LabStrokeRunner
from drivers.fri.link import TrajectoryState

BOARD = BoardFrame(origin_m=np.array([0.55, -0.29, 0.03]), along_axis=np.array([0.0, 1.0, 0.0]),
                   across_axis=np.array([-1.0, 0.0, 0.0]), up_axis=np.array([0.0, 0.0, 1.0]),
                   length_m=0.58, width_m=0.26)


class _Motion:
    """Descents that end as listed (an exception to raise, or a contact to return)."""

    def __init__(self, *ends):
        self.ends = list(ends)
        self.descents = 0
        self.settles = 0

    def guarded_move(self, direction, travel_m, speed_m_s, threshold_n, force_against, what):
        self.descents += 1
        np.testing.assert_allclose(direction, -BOARD.up_axis)
        end = self.ends.pop(0)
        if isinstance(end, Exception):
            raise end
        return end

    def settle(self):
        self.settles += 1


def runner(motion: _Motion):
    lab = LabStrokeRunner(SimpleNamespace(), BOARD, "A")
    said, returns = [], []
    lab.motion, lab.say = motion, said.append
    lab._lift_and_return = returns.append
    return lab, said, returns


def lost():
    return MotionAborted("the descent onto the board for stroke 3 stopped early (aborted_link_loss)",
                         TrajectoryState.ABORTED_LINK_LOSS, "")


def test_a_descent_the_link_loss_ended_goes_again_from_above_the_start():
    contact = SimpleNamespace(pose=np.eye(4))
    motion = _Motion(lost(), contact)
    lab, said, returns = runner(motion)
    above = np.eye(4)
    assert lab._descend(above, 2) is contact
    assert motion.descents == 2 and motion.settles == 1 and len(returns) == 1 and returns[0] is above
    assert "lost for a moment" in said[0] and "descending again" in said[0]


def test_a_second_link_loss_is_refused_with_what_to_do():
    motion = _Motion(lost(), lost())
    lab, said, returns = runner(motion)
    with pytest.raises(LabRunnerError, match="aborted_link_loss.*Register it again if it moved"):
        lab._descend(np.eye(4), 2)
    assert motion.descents == 2 and len(returns) == 2


def test_no_contact_is_not_retried():
    motion = _Motion(NoContact("the descent onto the board for stroke 3: no contact within 35 mm"))
    lab, said, returns = runner(motion)
    with pytest.raises(LabRunnerError, match="no contact within 35 mm"):
        lab._descend(np.eye(4), 2)
    assert motion.descents == 1 and len(returns) == 1 and said == []


def test_the_force_stop_in_a_descent_is_not_retried():
    motion = _Motion(MotionAborted("the force stop latched", TrajectoryState.ABORTED_MODE, ""))
    lab, said, returns = runner(motion)
    with pytest.raises(LabRunnerError, match="force stop latched"):
        lab._descend(np.eye(4), 2)
    assert motion.descents == 1
