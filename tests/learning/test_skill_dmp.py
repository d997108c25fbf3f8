import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from appliance.learning import LearningError
from appliance.learning.exploration import Exploration
from appliance.learning.pi2 import PI2
from appliance.learning.skill_dmp import fit_skill_dmp

from .demos import minimum_jerk, planing_stroke


def planing_demo():
    t, stroke = planing_stroke()
    s = minimum_jerk(t / t[-1])
    positions = np.column_stack([0.5 + stroke[:, 0], 0.1 + 0.02 * s, 0.2 - 0.01 * np.sin(np.pi * s)])
    quats = Rotation.from_rotvec(np.column_stack([0.1 * s, 0.05 * np.sin(np.pi * s), 0 * s]) + [np.pi, 0, 0]).as_quat()
    return t, positions, quats, stroke[:, 1]


@pytest.mark.parametrize("orientation", ["quaternion", "per_component"])
def test_skill_reproduces_pose_and_force_on_one_time_base(orientation):
    t, positions, quats, force = planing_demo()
    skill = fit_skill_dmp(t, positions, quats, force, 30, orientation=orientation)
    rolled = skill.rollout(t[1] - t[0])
    assert rolled.positions.shape == (len(t), 3) and rolled.forces.shape == (len(t), 1)
    assert rolled.quaternions.shape == (len(t), 4)
    assert np.allclose(np.linalg.norm(rolled.quaternions, axis=1), 1.0)
    assert np.max(np.abs(rolled.forces[:, 0] - force)) < 0.05 * np.ptp(force)
    assert np.max(np.linalg.norm(rolled.positions - positions, axis=1)) < 0.01
    assert skill.dmp.scaling[3] == "amplitude"


def test_pi2_on_the_force_dimension_leaves_the_pose_untouched():
    t, positions, quats, force = planing_demo()
    skill = fit_skill_dmp(t, positions, quats, force, 14)
    dt = 0.01
    exploration = Exploration.structured(4, 14, skill.force_dimensions, gamma=50.0, seed=0)
    optimiser = PI2(skill.dmp, dt, exploration, n_rollouts=5)
    deeper = lambda w: (float(np.exp(0.01 * skill.dmp.rollout(dt, weights=w).positions[:, 3].min())), None)
    optimiser.run_update(deeper)
    assert np.array_equal(optimiser.weights[:3], skill.dmp.weights[:3])
    assert not np.allclose(optimiser.weights[3], skill.dmp.weights[3])
    new = skill.rollout(dt, weights=optimiser.weights)
    assert np.allclose(new.positions, skill.rollout(dt).positions)


def test_bad_shapes_are_rejected():
    t, positions, quats, force = planing_demo()
    with pytest.raises(LearningError, match="positions must be"):
        fit_skill_dmp(t, positions[:, :2], quats, force, 10)
