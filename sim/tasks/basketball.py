"""Basketball physics (thesis 5.5.5, 6.2.4): the LWR 4+ throws a ball from a holder on its
flange at a basket in front of it (+x of the base frame).

Joints: the thesis moves "joints 2, 3 and 6" of the seven; counted from the base along the
chain those are A2, E1 and A5 (MOVED_JOINTS, 0-based indices 1, 2, 5). The others hold
the home pose. A2 and A5 swing in the base x-z plane toward the basket; E1 rolls the
forearm, which moves the ball sideways - the learner has to keep it still.
The KRC's position law tracks the joint setpoints (sim/tasks/scene.py).

Task parameters: basket distance (the rim centre's horizontal distance from the robot base
axis, 120-240 cm in 10 cm steps) and, for the 2-D case, the rim height above the base plane.

Reward: exp(-alpha d^2), d the horizontal distance (metres) between ball centre and rim
centre when the ball centre crosses the rim plane moving down, alpha = 10 per m^2 (the
ball-in-a-cup's 100 would leave no gradient for misses of tens of centimetres, which are
what a throw starts with); 0 if the ball never comes down through the rim plane. Success:
that crossing lies within the rim's inner radius minus the ball radius (through the basket).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.tasks.scene import ArmScene, SceneError, build_model, environment_density

TASK_NAME = "basketball"
#: Air density of environments 1-5 (thesis 6.2.4), kg/m^3.
ENVIRONMENT_DENSITIES = (1.2, 3.0, 5.0, 6.0, 7.0)
BASKET_DISTANCES_CM = tuple(range(120, 241, 10))
START_BASKET_DISTANCE_CM = 180.0
DEFAULT_RIM_HEIGHT_CM = 0.0
MOVED_JOINTS = (1, 2, 5)  # A2, E1, A5
#: Home pose (rad): arm leaning back, elbow nearly straight (the longest lever for the throw),
#: holder opening up and back.
HOME_Q_RAD = np.array([0.0, 0.9, 0.0, 0.2, 0.0, -0.2, 0.0])
TIMESTEP_S = 0.001
ROLLOUT_DURATION_S = 2.0
REWARD_ALPHA_PER_M2 = 10.0
RIM_RADIUS_M = 0.15
RIM_TUBE_RADIUS_M = 0.005
BALL_RADIUS_M = 0.035
INITIAL_JITTER_M = 0.001


@dataclass(frozen=True)
class BasketballTrace:
    """One simulated throw, sampled after every 1 ms step: times (T,) s, arm joints q, qd,
    setpoints (T, 7), ball pose (T, 3) m + (T, 4) wxyz, rim centre (3,) m."""
    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    setpoints: np.ndarray
    ball_position: np.ndarray
    ball_quaternion: np.ndarray
    rim_centre: np.ndarray


@dataclass(frozen=True)
class Score:
    reward: float
    success: bool
    info: dict


def score(ball_position: np.ndarray, rim_centre: np.ndarray, timestep_s: float = TIMESTEP_S,
          alpha: float = REWARD_ALPHA_PER_M2) -> Score:
    """Reward and success from a ball trajectory (T, 3) and the rim centre (3,)."""
    ball = np.asarray(ball_position, dtype=float)
    rim = np.asarray(rim_centre, dtype=float)
    height = ball[:, 2] - rim[2]
    down = np.nonzero((height[:-1] > 0) & (height[1:] <= 0))[0]
    horizontal = np.linalg.norm(ball[:, :2] - rim[:2], axis=1)
    info = {"max_height_above_rim_m": float(height.max()), "closest_m": float(horizontal[height > -0.3].min())
            if np.any(height > -0.3) else float("inf")}
    if not down.size:
        return Score(0.0, False, info)
    i = int(down[0])
    f = height[i] / (height[i] - height[i + 1])
    crossing = (1 - f) * ball[i] + f * ball[i + 1]
    d = float(np.linalg.norm(crossing[:2] - rim[:2]))
    along = float(np.dot(crossing[:2] - rim[:2], rim[:2] / max(np.linalg.norm(rim[:2]), 1e-9)))
    info.update({"crossing_time_s": (i + f) * timestep_s, "crossing_distance_m": d,
                 "miss_along_m": along, "crossing_x_m": float(crossing[0]), "crossing_y_m": float(crossing[1])})
    success = d < RIM_RADIUS_M - RIM_TUBE_RADIUS_M - BALL_RADIUS_M
    return Score(float(np.exp(-alpha * d * d)), bool(success), info)


class BasketballPhysics:
    """The basketball scene in one environment (1-5, or an explicit air density)."""

    def __init__(self, environment: int = 1, density_kg_m3: float | None = None):
        self.environment = environment
        self.density_kg_m3 = environment_density(TASK_NAME, environment, ENVIRONMENT_DENSITIES, density_kg_m3)
        self.home_q = HOME_Q_RAD.copy()
        self.scene = ArmScene(build_model("scene_basketball.xml", "tool_ball_holder.xml"), self.home_q)
        self.scene.set_air(self.density_kg_m3)
        self._basket = self.scene.model.body("basket").id

    def joint_setpoints(self, moved: np.ndarray) -> np.ndarray:
        """Full (T, 7) setpoints from the moved joints' paths (T, 3), the rest at home."""
        paths = np.asarray(moved, dtype=float)
        if paths.ndim != 2 or paths.shape[1] != len(MOVED_JOINTS) or len(paths) < 2:
            raise SceneError(f"the joint paths must be (T, {len(MOVED_JOINTS)}) with T >= 2, got {paths.shape}")
        q = np.repeat(self.home_q[None, :], len(paths), axis=0)
        q[:, MOVED_JOINTS] = paths
        return q

    def simulate(self, moved: np.ndarray, distance_m: float, height_m: float = DEFAULT_RIM_HEIGHT_CM / 100,
                 seed: int = 0) -> BasketballTrace:
        """Track the moved joints' paths (T, 3) rad (held at the last point up to
        ROLLOUT_DURATION_S) with the basket's rim centre at (distance_m, 0, height_m)."""
        if not 0.5 <= distance_m <= 4.0 or not -0.8 <= height_m <= 1.0:
            raise SceneError(f"basket at {distance_m} m, rim height {height_m} m is outside 0.5-4 m / -0.8-1 m")
        n_steps = int(round(ROLLOUT_DURATION_S / TIMESTEP_S))
        setpoints = self.joint_setpoints(moved)
        if len(setpoints) < n_steps:
            setpoints = np.vstack([setpoints, np.repeat(setpoints[-1:], n_steps - len(setpoints), axis=0)])
        setpoints = setpoints[:n_steps]
        limits = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0])
        if np.any(np.abs(setpoints) > limits):
            joint = int(np.argmax(np.max(np.abs(setpoints) - limits, axis=0)))
            raise SceneError(f"joint {joint + 1} leaves its range ({np.degrees(limits[joint]):.0f} deg)")
        model = self.scene.model
        rim = np.array([distance_m, 0.0, height_m])
        model.body_pos[self._basket] = rim
        state = self.scene.initial_state(setpoints[0])
        seat = self.scene.site_position(state, "tool/seat")
        jitter = np.random.default_rng(seed).normal(0.0, INITIAL_JITTER_M, 2)
        ball = seat + np.array([jitter[0], jitter[1], 0.0])
        state = self.scene.initial_state(setpoints[0], {"ball": np.concatenate([ball, [1.0, 0.0, 0.0, 0.0]])})
        states, _ = self.scene.run_states(state, setpoints)
        pose = self.scene.free_body_states(states, "ball")
        return BasketballTrace(times=(np.arange(n_steps) + 1) * TIMESTEP_S, q=self.scene.arm_q(states),
                               qd=self.scene.arm_qd(states), setpoints=setpoints,
                               ball_position=pose[:, :3].copy(), ball_quaternion=pose[:, 3:].copy(), rim_centre=rim)

    def score(self, trace: BasketballTrace) -> Score:
        return score(trace.ball_position, trace.rim_centre)
