"""A planing session's settings (stroke counts, exploration, learning constants) and its cost of a stroke."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from appliance.errors import UserError
from appliance.trials.imitation import ORIENTATION_ENCODINGS

PHASES = ("IP", "EXP1", "UP1", "EXP2", "UP2")


class SessionError(UserError):
    """A session action that is refused now (wrong step, unknown stroke, bad setting)."""


def chips_cost(grams: float) -> float:
    """The PI2 terminal cost of a stroke: phi = exp(-2 * chips weight in grams) (eq. 3.18)."""
    return math.exp(-2.0 * grams)


@dataclass(frozen=True)
class SessionSettings:
    """Stroke counts, exploration and learning constants of a session (defaults: the thesis')."""
    strokes_ip: int = 30
    strokes_exp: int = 10
    strokes_up: int = 10
    # PI2 rounds: 2 is the thesis' Table 3.1 (EXP1, UP1, EXP2, UP2); 1 stops after UP1 (a quick check)
    rounds: int = 2
    alpha_eps: tuple[float, float] = (0.40, 0.30)
    n_kernels: int = 14
    orientation: str = "quaternion"
    rate_hz: float = 1000.0
    c: float = 12.0
    control_cost_weight: float = 0.0
    seed: int = 0
    # The current policy's measured mean cost (IP strokes for round 1, UP1 for
    # round 2) joins each PI2 update as a zero-noise rollout, so a round whose
    # explorations are all worse keeps the policy (not in Algorithm 1; see
    # appliance/learning/ask_tell.py set_baseline_cost). False: the thesis' update.
    pi2_baseline: bool = True

    def validated(self) -> "SessionSettings":
        if self.strokes_ip < 1 or self.strokes_up < 1:
            raise SessionError(f"IP and UP need at least one stroke each, got {self.strokes_ip} and {self.strokes_up}")
        if self.rounds not in (1, 2):
            raise SessionError(f"a session has 1 or 2 PI2 rounds, got {self.rounds}")
        if self.strokes_exp < 2:
            raise SessionError(f"a PI2 round needs at least 2 exploration strokes, got {self.strokes_exp}")
        if len(self.alpha_eps) != 2 or not all(a > 0 for a in self.alpha_eps):
            raise SessionError(f"alpha_eps must be two positive numbers (rounds 1 and 2), got {self.alpha_eps}")
        if self.orientation not in ORIENTATION_ENCODINGS:
            raise SessionError(f"orientation must be one of {ORIENTATION_ENCODINGS}, got {self.orientation!r}")
        return self

    def schedule(self) -> list[tuple[str, int]]:
        """(phase, stroke count) in session order."""
        rounds = [(f"EXP{r}", self.strokes_exp) for r in range(1, self.rounds + 1)]
        updates = [(f"UP{r}", self.strokes_up) for r in range(1, self.rounds + 1)]
        return [("IP", self.strokes_ip)] + [phase for pair in zip(rounds, updates) for phase in pair]

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "alpha_eps": list(self.alpha_eps)}

    @classmethod
    def from_dict(cls, data: dict) -> "SessionSettings":
        return cls(**{**data, "alpha_eps": tuple(data["alpha_eps"])})
