"""The planing stroke as a batch task: one rollout = one stroke of a policy's force weights.

Why not the supervised session's strokes: in the session (thesis 3.4) every
stroke planes the same board, so stroke k meets the surface strokes 0..k-1
left, and the operator weighs each stroke's chips before the next one runs.
Its strokes chain through the board; run as a parallel batch they would plane
copies of it instead, which is another protocol. The session therefore stays
sequential, and this task is what runs in parallel for simulation-side
studies and the executor benchmark: each rollout planes its own copy of the
board as it was at the batch start (``surface_mm``; default a fresh board of
the preset), with the stroke's randomness (grain, chatter) and the scale's
noise drawn from the rollout's own seed. Rollouts are thereby independent and
a pure function of (weights, seed), whichever worker runs them.

Two models (``model``):

* "cutting": the commanded force profile through sim.planing's cutting model
  directly, perfect force tracking, as SimulatedStrokeRunner (milliseconds);
* "mujoco": the stroke on the emulator's MuJoCo arm and board, stepped in
  this process at 1 kHz: Cartesian impedance (4000, 4000, 0 N/m; 200 Nm/rad)
  with addTcpFT pressing the commanded force, the cutting model in the
  physics loop (sim/planing_emulation.py) - the emulator's stroke without
  the FRI/CAN path. The policy's path along and across the grain is placed on
  the scene's board; the plane is held sole-down (the session explores the
  force weights only). A task keeps its model loaded between rollouts.

Outcome: cost exp(-2 chips_g) (the session's PI2 cost, eq. 3.18), reward the
chips weight in grams (>= 0, for PoWER), success when the stroke cut chips.
"""
from __future__ import annotations

import numpy as np

from appliance.learning.tasks import Outcome
from appliance.trials.imitation import PlaningPolicy, imitate
from appliance.trials.session_settings import chips_cost
from appliance.trials.stroke_runner import (MAX_COMMANDED_FORCE_N, SIMULATED_BOARD_ORIGIN_M, StrokeRunnerError,
                                            simulated_demonstration, validated_rollout)
from sim.planing import EmulatedScale, cut_stroke, make_board, preset

MODELS = ("cutting", "mujoco")
FACTORY = "appliance.trials.simulated_planing:PlaningStrokeTask"
# Cartesian impedance of the MuJoCo stroke: stiff along the board, force-controlled normal (as the runners).
STROKE_STIFFNESS = np.array([4000.0, 4000.0, 0.0, 200.0, 200.0, 200.0])
SEAT_STIFFNESS = np.array([4000.0, 4000.0, 2000.0, 200.0, 200.0, 200.0])
DAMPING = np.full(6, 0.7)
APPROACH_STEPS = 800  # 0.8 s minimum-jerk from home to the stroke's start, seated on the board
SETTLE_STEPS = 100  # after the profile ends, before the lift
LIFT_STEPS = 300
LIFT_HEIGHT_M = 0.05


def planing_task_spec(board: str = "A", model: str = "cutting", seed: int = 0, n_kernels: int = 14,
                      surface_mm=None):
    """(TaskSpec, initial force weights (1, N)): the imitated policy of the simulated
    demonstration on ``board`` (as ``appliance improve --simulated``), ready for a batch."""
    from appliance.executor import TaskSpec

    policy, _ = imitate(simulated_demonstration(board, seed=seed), n_kernels)
    kwargs = {"policy": policy.to_dict(), "board": preset(board).name, "board_seed": int(seed), "model": model}
    if surface_mm is not None:
        kwargs["surface_mm"] = np.asarray(surface_mm, dtype=float)
    return TaskSpec(FACTORY, kwargs), policy.force_weights.copy()


class PlaningStrokeTask:
    """One stroke per rollout on a copy of the board: weights are the force DMP's (1, N)."""

    def __init__(self, policy: dict, board: str = "A", board_seed: int = 0, model: str = "cutting",
                 surface_mm=None, origin_m=SIMULATED_BOARD_ORIGIN_M):
        if model not in MODELS:
            raise StrokeRunnerError(f"planing task model must be one of {MODELS}, got {model!r}")
        self.policy = PlaningPolicy.from_dict(policy)
        self.board_name = preset(board).name
        self.board_seed = int(board_seed)
        self.model = model
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.blade_projection_mm = preset(board).blade_projection_mm
        self.surface_mm = None if surface_mm is None else np.asarray(surface_mm, dtype=float).copy()
        self._scene = None  # the MuJoCo arm and its planing emulation, built on first use

    def rollout(self, weights, task_parameter=None, seed: int | None = 0) -> Outcome:
        arrays = validated_rollout(self.policy.rollout(np.asarray(weights, dtype=float).reshape(1, -1)))
        if arrays["normal_force_n"].max() > MAX_COMMANDED_FORCE_N:
            raise StrokeRunnerError(f"policy commands {arrays['normal_force_n'].max():.0f} N normal force, above "
                                    f"the {MAX_COMMANDED_FORCE_N:.0f} N limit of a planing stroke")
        seed = 0 if seed is None else int(seed)
        relative = arrays["position_m"] - self.origin_m
        along, across = relative[:, 0], relative[:, 1]
        force = np.clip(arrays["normal_force_n"], 0.0, None)
        if self.model == "cutting":
            chips_g, summary = self._cut(arrays["t_s"], along, across, force, seed)
        else:
            chips_g, summary = self._mujoco_stroke(along, across, force, seed)
        reading = EmulatedScale(seed=int(np.random.default_rng([seed, 2]).integers(2**31)))
        reading.place(chips_g)
        grams = max(0.0, float(reading.read_g()))
        return Outcome(reward=grams, success=summary["outcome"] == "cut" and grams > 0.0, cost=chips_cost(grams),
                       info={"chips_g": grams, "chips_mass_true_g": float(chips_g), **summary})

    def _board(self):
        board = make_board(self.board_name, seed=self.board_seed)
        if self.surface_mm is not None:
            if self.surface_mm.shape != board.surface_mm.shape:
                raise StrokeRunnerError(f"surface_mm has shape {self.surface_mm.shape}, "
                                        f"board {self.board_name} {board.surface_mm.shape}")
            board.surface_mm = self.surface_mm.copy()
        return board

    def _cut(self, t_s, along, across, force, seed: int) -> tuple[float, dict]:
        speed = np.gradient(along, t_s)
        result = cut_stroke(self._board(), t_s, along, across, speed, force, self.blade_projection_mm,
                            seed=np.random.default_rng([seed, 1]))
        return float(result.chips_mass_g), {"outcome": result.outcome, "mean_depth_mm": float(result.mean_depth_mm),
                                            "engaged_fraction": float(result.engaged_fraction)}

    def _mujoco_stroke(self, along, across, force, seed: int) -> tuple[float, dict]:
        from sim.arm_physics import CART_IMP
        from sim.planing_emulation import PlaningEmulation

        if self._scene is None:
            from sim.arm_physics import ArmPhysics

            physics = ArmPhysics("planing")
            self._scene = (physics, PlaningEmulation(physics))
        physics, emulation = self._scene
        physics.reset()
        physics.clear_external_wrench()
        place = emulation.placement
        along_axis, across_axis = np.asarray(place.along_axis), np.asarray(place.across_axis)
        near_end = np.asarray(place.centre_m) - 0.5 * place.length_m * along_axis
        path = near_end + along[:, None] * along_axis + across[:, None] * across_axis
        cmd = {"cart_pos": np.zeros(12), "cart_stiffness": SEAT_STIFFNESS.copy(), "cart_damping": DAMPING,
               "add_tcp_ft": np.zeros(6)}
        frame = np.zeros((3, 4))
        frame[:, :3] = np.eye(3)  # the scene's TCP frame sole-down

        def command(position) -> None:
            frame[:, 3] = position
            cmd["cart_pos"] = frame.reshape(12)

        def step() -> None:
            if emulation.active:
                emulation.before_cycle()
            physics.step(cmd, CART_IMP)

        start = physics.tcp_pose()[:3, 3].copy()
        seated = path[0] - 0.001 * np.asarray(place.up_axis)  # pressing lightly on the board
        for k in range(APPROACH_STEPS):
            s = min(k / (0.75 * APPROACH_STEPS), 1.0)
            command(start + (seated - start) * (s ** 3 * (10 - 15 * s + 6 * s * s)))
            step()
        emulation.boards[(self.board_name, self.board_seed)] = self._board()
        emulation.begin(self.board_name, seed=self.board_seed, stroke_seed=seed)
        cmd["cart_stiffness"] = STROKE_STIFFNESS.copy()
        for i in range(force.size + SETTLE_STEPS):
            j = min(i, force.size - 1)
            command(path[j])
            cmd["add_tcp_ft"][2] = -force[j]
            step()
        cmd["cart_stiffness"] = SEAT_STIFFNESS.copy()
        cmd["add_tcp_ft"][:] = 0.0
        command(physics.tcp_pose()[:3, 3] + LIFT_HEIGHT_M * np.asarray(place.up_axis))
        for _ in range(LIFT_STEPS):
            step()
        result = emulation.end()
        return float(result["chips_mass_g"]), {"outcome": result["outcome"],
                                               "mean_depth_mm": float(result["mean_depth_mm"]),
                                               "engaged_fraction": float(result["engaged_fraction"])}
