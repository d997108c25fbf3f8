"""The operator's outcome of a target rollout on the robot (thesis 6.2.4: the real robot's
rollouts are judged by a person), entered on the CLI or in the panel, like the chips weight.

Entry: "y" / "yes" / "s" (the ball went in), or "n" / "no" / "m" (a miss) optionally followed
by the miss distance in centimetres ("n 12.5"). Reward as in simulation: 1 for a success,
exp(-alpha d^2) for a miss at d metres (alpha = 100 /m^2 ball-in-a-cup, 10 /m^2 basketball),
0 for a miss without a distance. Each entry is an append-only operator entry of the session
store (kind "trial_outcome", and "trial_miss_distance" in cm when given), beside the trial
rollout that records it.
"""
from __future__ import annotations

import math

from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.skill_tasks import RolloutResult
from sim.tasks import ball_in_cup, basketball

EXPECTED = "y (in) or n (miss), optionally followed by the miss distance in cm, e.g. 'n 12'"
_ALPHA = {ball_in_cup.TASK_NAME: ball_in_cup.REWARD_ALPHA_PER_M2, basketball.TASK_NAME: basketball.REWARD_ALPHA_PER_M2}
_YES = ("y", "yes", "s", "success", "in")
_NO = ("n", "no", "m", "miss")


def parse_outcome(text: str, task: str) -> RolloutResult:
    words = text.strip().lower().replace(",", ".").split()
    if not words or words[0] not in _YES + _NO:
        raise UserError(f"outcome {text.strip()!r} not understood: enter {EXPECTED}")
    success = words[0] in _YES
    if len(words) > 2 or (len(words) == 2 and success):
        raise UserError(f"outcome {text.strip()!r} not understood: enter {EXPECTED}")
    if success:
        return RolloutResult(1.0, True, {"entered": text.strip()})
    if len(words) == 1:
        return RolloutResult(0.0, False, {"entered": text.strip()})
    try:
        distance_cm = float(words[1])
    except ValueError:
        raise UserError(f"miss distance {words[1]!r} is not a number of centimetres") from None
    if not math.isfinite(distance_cm) or not 0 <= distance_cm <= 500:
        raise UserError(f"miss distance must be 0-500 cm, got {words[1]}")
    d = distance_cm / 100.0
    return RolloutResult(float(math.exp(-_ALPHA[task] * d * d)), False,
                         {"entered": text.strip(), "miss_distance_cm": distance_cm})


def record_outcome(store: SessionStore, session_id: int, trial_id: int, seq: int, result: RolloutResult,
                   operator: str = "") -> None:
    note = f"trial {trial_id} rollout {seq}"
    store.add_operator_entry("trial_outcome", value=1.0 if result.success else 0.0, unit="success",
                             text=note, operator=operator, session_id=session_id)
    if "miss_distance_cm" in result.info:
        store.add_operator_entry("trial_miss_distance", value=result.info["miss_distance_cm"], unit="cm",
                                 text=note, operator=operator, session_id=session_id)
