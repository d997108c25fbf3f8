"""Ball-in-a-cup physics (thesis 4.5.1, 5.5.5, 6.2.4): the LWR 4+ moves a cup in the base
y-z plane; a ball hangs from the cup on a string of length L (the task parameter).

The cup trajectory (y, z of the flange, metres, at 1 kHz) becomes joint setpoints by the
closed-form planar inverse kinematics of the arm at A1 = 90 deg (E1 = A4 = A6 = 0: A2, A3
and A5 are parallel, so the arm is a planar three-link chain in the y-z plane; the third
angle keeps the cup upright). The KRC's position law tracks them (sim/tasks/scene.py).

Reward (eq. 4.19): r = exp(-alpha d^2) at the instant t_c the ball centre crosses the rim
plane moving downward (relative to the cup), d the distance between the ball centre and
the rim centre within that plane, alpha = 100 per m^2; 0 if the ball never rises above
the rim plane or never comes back down through it. Success: the ball rests in the cup,
i.e. during the last REST_WINDOW_S of the rollout its centre is inside the cup (below the
rim plane, above the bottom, within the inner radius minus the ball radius).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.tasks.scene import ArmScene, SceneError, build_model, environment_density

TASK_NAME = "ball-in-a-cup"
#: Air density of environments 1-5 (thesis 6.2.4), kg/m^3; environment 1 is air.
ENVIRONMENT_DENSITIES = (1.2, 1.5, 2.0, 2.5, 3.0)
STRING_LENGTHS_CM = tuple(range(29, 44))  # thesis 5.5.5: 29, 30, ..., 43 cm
START_STRING_LENGTH_CM = 37.0  # thesis 5.3.4: incremental learning starts at 37 cm
TIMESTEP_S = 0.001
ROLLOUT_DURATION_S = 4.0
REWARD_ALPHA_PER_M2 = 100.0
REST_WINDOW_S = 0.25
#: Cup flange position at rest (base frame, metres): the wrist high over the shoulder, where A2
#: moves the cup fastest along y for its speed (the swing's binding axis); and the IK's link lengths.
HOME_CUP_YZ_M = (0.15, 0.95)
SHOULDER_HEIGHT_M = 0.3105
UPPER_ARM_M = 0.400
FOREARM_M = 0.390
WRIST_TO_FLANGE_M = 0.078
# Cup geometry (sim/models/tool_cup.xml), in the cup frame (z = flange z).
CUP_INNER_RADIUS_M = 0.045
CUP_BOTTOM_Z_M = 0.025
CUP_RIM_Z_M = 0.115
BALL_RADIUS_M = 0.02
INITIAL_JITTER_M = 0.001


def cup_joint_angles(cup_yz: np.ndarray) -> np.ndarray:
    """Joint angles (T, 7) that put the flange at cup_yz (T, 2) metres with the cup upright
    (elbow up: A3 > 0). Raises SceneError where a point is out of reach."""
    yz = np.atleast_2d(np.asarray(cup_yz, dtype=float))
    r = yz[:, 0]
    h = yz[:, 1] - WRIST_TO_FLANGE_M - SHOULDER_HEIGHT_M
    cos_elbow = (r ** 2 + h ** 2 - UPPER_ARM_M ** 2 - FOREARM_M ** 2) / (2 * UPPER_ARM_M * FOREARM_M)
    if not np.all(np.isfinite(cos_elbow)) or np.any(np.abs(cos_elbow) > 1.0):
        worst = int(np.argmax(np.abs(np.nan_to_num(cos_elbow, nan=9.0))))
        raise SceneError(f"cup position y={yz[worst, 0]:.3f} m z={yz[worst, 1]:.3f} m is out of the arm's reach")
    elbow = np.arccos(cos_elbow)
    upper = np.arctan2(r, h) - np.arctan2(FOREARM_M * np.sin(elbow), UPPER_ARM_M + FOREARM_M * np.cos(elbow))
    q = np.zeros((yz.shape[0], 7))
    q[:, 0] = np.pi / 2
    q[:, 1] = -upper
    q[:, 3] = elbow
    q[:, 5] = upper + elbow
    return q


@dataclass(frozen=True)
class BallInCupTrace:
    """One simulated rollout, sampled after every 1 ms step: times (T,) s, arm joints q, qd
    (T, 7) rad and rad/s, setpoints (T, 7), ball pose (T, 3) m + (T, 4) wxyz, rim centre
    (T, 3), cup axis (T, 3), string length (T,) m, and the string's rest length L (m)."""
    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    setpoints: np.ndarray
    ball_position: np.ndarray
    ball_quaternion: np.ndarray
    rim_position: np.ndarray
    cup_axis: np.ndarray
    string_length: np.ndarray
    string_rest_length_m: float


@dataclass(frozen=True)
class Score:
    reward: float
    success: bool
    info: dict


def score(ball_position: np.ndarray, rim_position: np.ndarray, cup_axis: np.ndarray,
          timestep_s: float = TIMESTEP_S, alpha: float = REWARD_ALPHA_PER_M2) -> Score:
    """Reward (eq. 4.19) and success from a ball trajectory relative to the cup, all (T, 3)."""
    relative = np.asarray(ball_position, dtype=float) - np.asarray(rim_position, dtype=float)
    axis = np.asarray(cup_axis, dtype=float)
    height = np.einsum("ij,ij->i", relative, axis)            # above the rim plane: > 0
    radial = np.linalg.norm(relative - height[:, None] * axis, axis=1)
    above = height > 0
    info = {"max_height_above_rim_m": float(height.max())}
    reward, crossing = 0.0, None
    if above.any():
        first_above = int(np.argmax(above))
        down = np.nonzero((height[first_above:-1] > 0) & (height[first_above + 1:] <= 0))[0]
        if down.size:
            i = first_above + int(down[0])
            f = height[i] / (height[i] - height[i + 1])        # linear interpolation to the plane
            d = float((1 - f) * radial[i] + f * radial[i + 1])
            reward = float(np.exp(-alpha * d * d))
            crossing = (i + f) * timestep_s
            info.update({"crossing_time_s": crossing, "crossing_distance_m": d})
    window = max(1, int(round(REST_WINDOW_S / timestep_s)))
    depth = CUP_RIM_Z_M - CUP_BOTTOM_Z_M
    inside = ((height[-window:] < 0) & (height[-window:] > -depth)
              & (radial[-window:] < CUP_INNER_RADIUS_M - BALL_RADIUS_M + 1e-3))
    success = bool(inside.all())
    info["final_height_m"] = float(height[-1])
    info["final_radial_m"] = float(radial[-1])
    return Score(reward, success, info)


class BallInCupPhysics:
    """The ball-in-a-cup scene in one environment (1-5, or an explicit air density)."""

    def __init__(self, environment: int = 1, density_kg_m3: float | None = None):
        self.environment = environment
        self.density_kg_m3 = environment_density(TASK_NAME, environment, ENVIRONMENT_DENSITIES, density_kg_m3)
        self.home_q = cup_joint_angles(np.array([HOME_CUP_YZ_M]))[0]
        self.scene = ArmScene(build_model("scene_ball_in_cup.xml", "tool_cup.xml"), self.home_q)
        self.scene.set_air(self.density_kg_m3)
        model = self.scene.model
        self._string = model.tendon("string").id
        self._ball = self.scene.sensor_slice("ball_pos")
        self._rim = self.scene.sensor_slice("rim_pos")
        self._axis = self.scene.sensor_slice("rim_axis")
        self._length = self.scene.sensor_slice("string_length")

    def initial_state(self, q0: np.ndarray, string_length_m: float, seed: int) -> np.ndarray:
        """Arm at q0, ball at rest hanging straight down from the anchor on a taut string,
        displaced sideways by a seeded jitter (INITIAL_JITTER_M standard deviation)."""
        state = self.scene.initial_state(q0)
        anchor = self.scene.site_position(state, "tool/string_anchor")
        offset = np.random.default_rng(seed).normal(0.0, INITIAL_JITTER_M, 2)
        horizontal = np.array([offset[0], offset[1], 0.0])
        drop = np.sqrt(max(string_length_m ** 2 - horizontal @ horizontal, 0.0))
        ball = anchor + horizontal - np.array([0.0, 0.0, drop])
        return self.scene.initial_state(q0, {"ball": np.concatenate([ball, [1.0, 0.0, 0.0, 0.0]])})

    def simulate(self, cup_yz: np.ndarray, string_length_m: float, seed: int = 0) -> BallInCupTrace:
        """Track the cup trajectory (T, 2) (held at its last point up to ROLLOUT_DURATION_S)."""
        if not 0.05 <= string_length_m <= 1.0:
            raise SceneError(f"string length must be 0.05-1.0 m, got {string_length_m}")
        n_steps = int(round(ROLLOUT_DURATION_S / TIMESTEP_S))
        yz = np.asarray(cup_yz, dtype=float)
        if yz.ndim != 2 or yz.shape[1] != 2 or len(yz) < 2:
            raise SceneError(f"the cup trajectory must be (T, 2) with T >= 2, got {yz.shape}")
        if len(yz) < n_steps:
            yz = np.vstack([yz, np.repeat(yz[-1:], n_steps - len(yz), axis=0)])
        setpoints = cup_joint_angles(yz[:n_steps])
        model = self.scene.model
        model.tendon_range[self._string] = [0.0, string_length_m]
        state = self.initial_state(setpoints[0], string_length_m, seed)
        states, sensors = self.scene.run_states(state, setpoints)
        ball = self.scene.free_body_states(states, "ball")
        return BallInCupTrace(
            times=(np.arange(n_steps) + 1) * TIMESTEP_S, q=self.scene.arm_q(states),
            qd=self.scene.arm_qd(states), setpoints=setpoints, ball_position=ball[:, :3].copy(),
            ball_quaternion=ball[:, 3:].copy(), rim_position=sensors[:, self._rim].copy(),
            cup_axis=sensors[:, self._axis].copy(), string_length=sensors[:, self._length][:, 0].copy(),
            string_rest_length_m=float(string_length_m))

    def score(self, trace: BallInCupTrace) -> Score:
        result = score(trace.ball_position, trace.rim_position, trace.cup_axis)
        result.info["max_string_stretch"] = float(trace.string_length.max() / trace.string_rest_length_m - 1.0)
        return result
