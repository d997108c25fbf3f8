"""The supervised planing improvement session (thesis 3.4, LEARNING.md 3, issue 6).

Steps: imitate a demonstration (position, orientation and normal-force DMPs, 14
kernels) -> reenact the imitated policy (IP) -> round 1: K exploration strokes
(EXP1, plain noise alpha_eps = 0.40 of the variance of the imitated force
weights, force DMP only) -> PI2 update -> evaluate the updated policy (UP1) ->
round 2 (EXP2, alpha_eps = 0.30) -> UP2 -> report. After every stroke the
session waits for the chips weight (typed by the operator, or the scale's
reading); the PI2 terminal cost is phi = exp(-2 * chips_g).

Persistence (appliance.store): the facts are the rollouts (one row per executed
stroke, in order, with the force weights it used) and the chips-weight
operator entries (append-only, corrections supersede). Everything else is
derived from them and written as policy rows: the imitated policy ("IP"), the
PI2 optimiser state of each round (kind "pi2_state": at the round's start and
after every entry or correction, via PI2.to_dict) and the updated force weights
("UP1", "UP2"). A resumed session re-derives the derived rows from the facts
(writing any a crash left out), so it continues at the exact stroke.

Corrections: the PI2 update always uses the current weights. Correcting an
exploration stroke recomputes its round's update as long as no stroke of the
updated policy has run; after that the update is fixed (those strokes were
planed with it), and the report lists the correction as late.

Sequential by protocol (thesis 3.4): every stroke planes the surface the strokes
before it left, and its weight is entered before the next one runs, so an
exploration round is not a batch of independent rollouts and the session does
not use appliance/executor. Its batch form, each stroke on a copy of the board,
is appliance/trials/simulated_planing.py (`appliance study`, bench_executor).

Here: the session's facts, its derived state and its steps. Beside it: the
settings and the stroke cost (session_settings.py), the report and the rerun
record (session_report.py, software_versions.py) and the loop that drives a
session to its end (session_driver.py: run_session).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appliance.api import BoardFrame, SessionReport, StrokeRequest
from appliance.learning.exploration import Exploration
from appliance.learning.pi2 import PI2
from appliance.store import OperatorEntry, SessionStore, StoreError
from appliance.trials.boards import BOARDS
from appliance.trials.imitation import PlaningPolicy, imitate
from appliance.trials.session_report import reproduce_record, write_session_report
from appliance.trials.session_settings import PHASES, SessionError, SessionSettings, chips_cost
from appliance.trials.stroke_runner import StrokeOutcome
from appliance.trials.weights import parse_chips_weight

SESSION_KIND = "planing_improvement"
CHIP_WEIGHT = "chip_weight"
BOARD_FRAME = "board_frame"  # operator entry: the registered board (appliance.api.BoardFrame as JSON)
SCALE_OPERATOR = "scale"


@dataclass
class PendingStroke(StrokeRequest):
    """The session's next step: run stroke ``stroke_index`` (awaiting "stroke") or enter its
    chips weight (awaiting "weight"). phase_index counts from 0 within the phase."""
    awaiting: str = "stroke"


@dataclass
class StrokeRecord:
    index: int
    phase: str
    phase_index: int
    rollout_id: int
    policy_id: int
    episode_id: int | None
    force_weights: np.ndarray
    scale_reading_g: float | None
    details: dict
    entry: OperatorEntry | None = None


@dataclass
class _Round:
    number: int
    base_policy_id: int
    start_state: dict
    start_state_id: int
    latest_state: dict
    pi2: PI2 | None = None
    update_policy_id: int | None = None
    update_weights: np.ndarray | None = None
    history: list = field(default_factory=list)


class PlaningSession:
    """One improvement session over a SessionStore. Create with `create`, or `resume` one."""

    def __init__(self, store: SessionStore, session_id: int, board: str, settings: SessionSettings,
                 policy: PlaningPolicy, policy_id: int, demonstration: dict, demo_episode_id: int | None,
                 operator: str):
        self.store = store
        self.session_id = session_id
        self.board = board
        self.settings = settings
        self.policy = policy
        self.policy_id = policy_id
        self.demonstration = demonstration
        self.demo_episode_id = demo_episode_id
        self.operator = operator
        self.strokes: list[StrokeRecord] = []
        self.rounds: dict[int, _Round] = {}
        self._schedule = settings.schedule()
        self.total_strokes = sum(count for _, count in self._schedule)

    # --- creation and resumption -------------------------------------------------
    @classmethod
    def create(cls, store: SessionStore, demo_arrays: dict, board: str, settings: SessionSettings | None = None,
               demo_episode_id: int | None = None, operator: str = "") -> "PlaningSession":
        """Imitate the demonstration (rollout keys: t_s, position_m, quaternion_wxyz, normal_force_n),
        store the fit as the IP policy and open a new session on ``board`` ("A".."D" or a name)."""
        settings = (settings or SessionSettings()).validated()
        board = _board_name(board)
        policy, samples = imitate(demo_arrays, settings.n_kernels, settings.orientation, settings.rate_hz)
        config = {"kind": SESSION_KIND, "board": board, "demo_episode_id": demo_episode_id,
                  "settings": settings.to_dict()}
        session_id = store.create_session(f"planing improvement, board {board}", operator=operator, config=config)
        demonstration = {"t_s": samples["t_s"][::10].tolist(), "normal_force_n": samples["normal_force_n"][::10].tolist()}
        policy_id = store.add_policy({"policy": policy.to_dict(), "demonstration": demonstration},
                                     weights=policy.force_weights.tobytes(), name="IP", kind="planing_policy",
                                     session_id=session_id)
        session = cls(store, session_id, board, settings, policy, policy_id, demonstration, demo_episode_id, operator)
        session._sync("start")
        return session

    @classmethod
    def resume(cls, store: SessionStore, session_id: int) -> "PlaningSession":
        """Rebuild a stored session exactly where it stopped (any derived state a crash left
        unwritten is written now)."""
        rows = [s for s in store.list_sessions(include_deleted=True) if s["id"] == session_id]
        if not rows:
            raise SessionError(f"no session {session_id} in {store.path}")
        row = rows[0]
        config = json.loads(row["config_json"])
        if config.get("kind") != SESSION_KIND:
            raise SessionError(f"session {session_id} is not a planing improvement session")
        if row["deleted_at"] is not None:
            raise SessionError(f"session {session_id} was deleted")
        policies = _session_policies(store, session_id)
        ip = next((p for p in policies if p["kind"] == "planing_policy" and p["name"] == "IP"), None)
        if ip is None:
            raise SessionError(f"session {session_id} has no imitated policy")
        session = cls(store, session_id, config["board"], SessionSettings.from_dict(config["settings"]),
                      PlaningPolicy.from_dict(ip["parameters"]["policy"]), ip["id"],
                      ip["parameters"]["demonstration"], config.get("demo_episode_id"), row["operator"])
        session._load(policies)
        session._sync("resume")
        return session

    def _load(self, policies: list[dict]) -> None:
        entries = {e.rollout_id: e for e in self.store.current_operator_entries(kind=CHIP_WEIGHT)
                   if e.session_id == self.session_id}
        rollouts = [r for r in self.store.list_rollouts() if r["session_id"] == self.session_id]
        for number, rollout in enumerate(sorted(rollouts, key=lambda r: r["iteration"])):
            outcome = json.loads(rollout["outcome_json"])
            if rollout["iteration"] != number:
                raise SessionError(f"session {self.session_id}: stroke {number} is missing from the store")
            self.strokes.append(StrokeRecord(
                number, outcome["phase"], outcome["phase_index"], rollout["id"], rollout["policy_id"],
                rollout["episode_id"], np.frombuffer(rollout["parameters"], dtype=float).reshape(1, -1).copy(),
                outcome.get("scale_reading_g"), outcome.get("details", {}), entries.get(rollout["id"])))
        for r in (1, 2):
            states = [p for p in policies if p["kind"] == "pi2_state" and p["parameters"]["round"] == r]
            if states:
                start = states[0]
                self.rounds[r] = _Round(r, start["parent_policy_id"], start["parameters"]["state"], start["id"],
                                        states[-1]["parameters"]["state"])
            updates = [p for p in policies if p["kind"] == "force_weights" and p["name"] == f"UP{r}"]
            if updates and r in self.rounds:
                self.rounds[r].update_policy_id = updates[-1]["id"]
                self.rounds[r].update_weights = np.asarray(updates[-1]["parameters"]["force_weights"])

    # --- the registered board (real robot) -------------------------------------------
    def board_frame(self) -> BoardFrame | None:
        """The board as registered for this session (the newest registration), or None."""
        entries = [e for e in self.store.current_operator_entries(kind=BOARD_FRAME) if e.session_id == self.session_id]
        return BoardFrame.from_dict(json.loads(entries[-1].text)) if entries else None

    def set_board_frame(self, frame: BoardFrame, operator: str | None = None) -> None:
        """Store a registration with the session (a new one supersedes the old in the audit trail)."""
        who = self.operator if operator is None else operator
        text = json.dumps(frame.to_dict())
        entries = [e for e in self.store.current_operator_entries(kind=BOARD_FRAME) if e.session_id == self.session_id]
        if entries:
            self.store.correct_operator_entry(entries[-1].id, "board registered again", value=frame.tilt_deg,
                                              unit="deg", text=text, operator=who)
        else:
            self.store.add_operator_entry(BOARD_FRAME, value=frame.tilt_deg, unit="deg", text=text, operator=who,
                                          session_id=self.session_id)

    # --- the panel's API -----------------------------------------------------------
    def pending(self) -> PendingStroke | None:
        """The next step, or None when every stroke has its weight."""
        if self.strokes and self.strokes[-1].entry is None:
            last = self.strokes[-1]
            return self._request(last.index, "weight")
        if len(self.strokes) < self.total_strokes:
            return self._request(len(self.strokes), "stroke")
        return None

    @property
    def finished(self) -> bool:
        return self.pending() is None

    def next_stroke_policy(self) -> dict[str, np.ndarray]:
        """The rollout arrays (t_s, position_m, quaternion_wxyz, normal_force_n) of the stroke to run."""
        request = self._expect("stroke")
        return self.policy.rollout(self._stroke_weights(request.phase, request.phase_index)[0])

    def record_stroke(self, outcome: StrokeOutcome) -> int:
        """Store the executed stroke (a rollout row with its episode); returns the rollout id."""
        request = self._expect("stroke")
        weights, policy_id = self._stroke_weights(request.phase, request.phase_index)
        record = {"phase": request.phase, "phase_index": request.phase_index,
                  "scale_reading_g": outcome.scale_reading_g, "details": outcome.details}
        try:
            rollout_id = self.store.add_rollout(policy_id, episode_id=outcome.episode_id, iteration=request.stroke_index,
                                                parameters=np.asarray(weights, dtype=float).tobytes(),
                                                outcome=record, session_id=self.session_id)
        except StoreError as error:
            raise SessionError(f"stroke {request.stroke_index + 1} could not be stored: {error}") from None
        self.strokes.append(StrokeRecord(request.stroke_index, request.phase, request.phase_index, rollout_id,
                                         policy_id, outcome.episode_id, np.asarray(weights, dtype=float),
                                         outcome.scale_reading_g, outcome.details))
        return rollout_id

    def enter_weight(self, text: str | float, operator: str | None = None) -> float:
        """Validate and store the chips weight of the stroke that waits for it; returns grams.
        WeightEntryError (a UserError) with the reason when the entry is refused."""
        self._expect("weight")
        grams = parse_chips_weight(text)
        stroke = self.strokes[-1]
        who = self.operator if operator is None else operator
        entry_id = self.store.add_operator_entry(CHIP_WEIGHT, value=grams, unit="g", text=str(text), operator=who,
                                                 session_id=self.session_id, episode_id=stroke.episode_id,
                                                 rollout_id=stroke.rollout_id)
        stroke.entry = self.store.current_operator_entries(kind=CHIP_WEIGHT, rollout_id=stroke.rollout_id)[0]
        assert stroke.entry.id == entry_id
        self._sync(f"weight of stroke {stroke.index + 1}")
        if self.finished:
            self.store.end_session(self.session_id)
        return grams

    def correct_weight(self, stroke_index: int, text: str | float, reason: str, operator: str | None = None) -> int:
        """Correct the chips weight of stroke ``stroke_index`` (0-based); the old value stays in the
        audit trail. Returns the new entry's id."""
        if not 0 <= stroke_index < len(self.strokes) or self.strokes[stroke_index].entry is None:
            raise SessionError(f"stroke {stroke_index + 1} has no chips weight to correct")
        if not reason or not reason.strip():
            raise SessionError("a correction needs a reason (it is kept in the audit trail)")
        grams = parse_chips_weight(text)
        stroke = self.strokes[stroke_index]
        who = self.operator if operator is None else operator
        new_id = self.store.correct_operator_entry(stroke.entry.id, reason.strip(), value=grams, unit="g",
                                                   text=str(text), operator=who)
        stroke.entry = self.store.current_operator_entries(kind=CHIP_WEIGHT, rollout_id=stroke.rollout_id)[0]
        self._sync(f"correction of stroke {stroke_index + 1}")
        return new_id

    def weight_history(self, stroke_index: int) -> list[OperatorEntry]:
        """The audit trail of a stroke's chips weight, oldest first."""
        if not 0 <= stroke_index < len(self.strokes) or self.strokes[stroke_index].entry is None:
            raise SessionError(f"stroke {stroke_index + 1} has no chips weight")
        return self.store.operator_entry_history(self.strokes[stroke_index].entry.id)

    def weights(self) -> list[dict]:
        """Every weighed stroke: index, phase, phase_index, grams, source ("operator"/"scale"), corrected, reason."""
        return [{"stroke_index": s.index, "phase": s.phase, "phase_index": s.phase_index, "grams": s.entry.value,
                 "source": "scale" if s.entry.operator == SCALE_OPERATOR else "operator",
                 "corrected": s.entry.supersedes_id is not None, "reason": s.entry.reason}
                for s in self.strokes if s.entry is not None]

    def samples(self) -> dict[str, list[float]]:
        """Current chips weights (g) per phase."""
        out: dict[str, list[float]] = {phase: [] for phase in PHASES}
        for s in self.strokes:
            if s.entry is not None:
                out[s.phase].append(float(s.entry.value))
        return out

    def last_outcome(self) -> StrokeOutcome | None:
        """The stored outcome of the last executed stroke (no measured arrays): what a weight
        source needs after a resume."""
        if not self.strokes:
            return None
        s = self.strokes[-1]
        return StrokeOutcome(s.episode_id, {}, s.scale_reading_g, s.details)

    def report(self, out_dir: str | Path | None = None, provenance: dict | None = None) -> SessionReport:
        """Write the report (JSON + figures) under the data directory (reports/session-ID) or
        ``out_dir``; works mid-session too (missing phases are empty). ``provenance``: what the
        runner adds to the rerun record (``reproduce`` in the JSON, see :meth:`reproduce_record`)."""
        return write_session_report(self, out_dir, provenance)

    def reproduce_record(self, provenance: dict | None = None) -> dict:
        """Everything needed to rerun the session exactly (appliance/trials/session_report.py)."""
        return reproduce_record(self, provenance)

    # --- derived state -------------------------------------------------------------
    def _request(self, index: int, awaiting: str) -> PendingStroke:
        phase, phase_index, phase_total = self._phase_of(index)
        return PendingStroke(self.session_id, index, phase, phase_index, phase_total, awaiting)

    def _phase_of(self, index: int) -> tuple[str, int, int]:
        first = 0
        for phase, count in self._schedule:
            if index < first + count:
                return phase, index - first, count
            first += count
        raise SessionError(f"stroke {index + 1} is beyond the session's {self.total_strokes} strokes")

    def _first_index(self, phase: str) -> int:
        first = 0
        for name, count in self._schedule:
            if name == phase:
                return first
            first += count
        raise SessionError(f"unknown phase {phase!r}")

    def _expect(self, awaiting: str) -> PendingStroke:
        request = self.pending()
        if request is None:
            raise SessionError(f"session {self.session_id} is finished: every stroke has its chips weight")
        if request.awaiting != awaiting:
            wanted = {"stroke": f"stroke {request.stroke_index + 1} waits for its chips weight",
                      "weight": f"no stroke waits for a weight: run stroke {request.stroke_index + 1} first"}
            raise SessionError(wanted[awaiting])
        return request

    def _stroke_weights(self, phase: str, phase_index: int) -> tuple[np.ndarray, int]:
        """(force weights (1, N), policy row id) a stroke of ``phase`` runs with."""
        if phase == "IP":
            return self.policy.force_weights, self.policy_id
        r = int(phase[-1])
        rnd = self.rounds.get(r)
        if phase.startswith("EXP"):
            if rnd is None:
                raise SessionError(f"round {r} has not started")
            weights = np.asarray(rnd.start_state["weights"]) + np.asarray(rnd.start_state["noise"])[phase_index]
            return weights, rnd.base_policy_id
        if rnd is None or rnd.update_weights is None:
            raise SessionError(f"the PI2 update of round {r} is not computed yet")
        return rnd.update_weights.copy(), rnd.update_policy_id

    def _weighed_count(self) -> int:
        return sum(1 for s in self.strokes if s.entry is not None)

    def _sync(self, event: str) -> None:
        """Derive the rounds' PI2 states and updates from the stored strokes and weights and
        write any that differ from (or are missing in) the store."""
        for r in range(1, self.settings.rounds + 1):
            if self._weighed_count() < self._first_index(f"EXP{r}"):
                return
            rnd = self.rounds.get(r) or self._start_round(r)
            pi2 = PI2.from_dict(rnd.start_state)
            pi2.set_baseline_cost(self._baseline_cost(r))
            for s in self.strokes:
                if s.phase == f"EXP{r}" and s.entry is not None:
                    rollout = pi2.ask()
                    pi2.tell(rollout, chips_cost(float(s.entry.value)))
            state = pi2.to_dict()
            if json.dumps(state, sort_keys=True) != json.dumps(rnd.latest_state, sort_keys=True):
                self.store.add_policy({"round": r, "event": event, "state": state}, name=f"round {r}",
                                      kind="pi2_state", session_id=self.session_id, parent_policy_id=rnd.base_policy_id)
                rnd.latest_state = state
            rnd.pi2 = pi2
            complete = pi2.update_index == 1
            frozen = any(s.phase == f"UP{r}" for s in self.strokes)
            if complete and not frozen and (rnd.update_weights is None
                                            or not np.array_equal(rnd.update_weights, pi2.weights)):
                rnd.update_weights = pi2.weights.copy()
                rnd.update_policy_id = self.store.add_policy(
                    {"round": r, "event": event, "force_weights": pi2.weights.tolist()},
                    weights=pi2.weights.tobytes(), name=f"UP{r}", kind="force_weights",
                    session_id=self.session_id, parent_policy_id=rnd.base_policy_id)

    def _baseline_cost(self, r: int) -> float | None:
        """Mean cost of the policy round r starts from (its weighed strokes), if enabled."""
        if not self.settings.pi2_baseline:
            return None
        base_phase = "IP" if r == 1 else "UP1"
        costs = [chips_cost(float(s.entry.value)) for s in self.strokes if s.phase == base_phase and s.entry is not None]
        return float(np.mean(costs)) if costs else None

    def _start_round(self, r: int) -> _Round:
        if r == 1:
            base_weights, base_id = self.policy.force_weights, self.policy_id
        else:
            previous = self.rounds[1]
            base_weights, base_id = previous.update_weights, previous.update_policy_id
        seed = int(np.random.SeedSequence([self.settings.seed, r]).generate_state(1)[0])
        exploration = Exploration.diagonal(self.policy.force_weights, [0], self.settings.alpha_eps[r - 1], seed=seed)
        pi2 = PI2(self.policy.force.with_weights(base_weights), self.policy.dt_s, exploration,
                  n_rollouts=self.settings.strokes_exp, c=self.settings.c,
                  control_cost_weight=self.settings.control_cost_weight, evaluate_noiseless=False,
                  n_steps=self.policy.n_steps)
        pi2.ask()  # draws the round's K noise vectors, part of the stored start state
        pi2.set_baseline_cost(self._baseline_cost(r))
        state = pi2.to_dict()
        state_id = self.store.add_policy({"round": r, "event": "start", "state": state}, name=f"round {r}",
                                         kind="pi2_state", session_id=self.session_id, parent_policy_id=base_id)
        self.rounds[r] = _Round(r, base_id, state, state_id, state)
        return self.rounds[r]

    def late_corrections(self) -> list[dict]:
        """Corrections of exploration weights entered after the round's updated policy had run."""
        late = []
        for r, rnd in self.rounds.items():
            first_up = next((s for s in self.strokes if s.phase == f"UP{r}"), None)
            if first_up is None:
                continue
            used_at = self._rollout_created_at(first_up.rollout_id)
            for s in self.strokes:
                if s.phase == f"EXP{r}" and s.entry is not None and s.entry.supersedes_id is not None \
                        and s.entry.entered_at > used_at:
                    late.append({"stroke_index": s.index, "round": r, "grams": s.entry.value, "reason": s.entry.reason})
        return late

    def _rollout_created_at(self, rollout_id: int) -> str:
        return next(r["created_at"] for r in self.store.list_rollouts() if r["id"] == rollout_id)


def _board_name(board: str) -> str:
    if not isinstance(board, str) or not board.strip():
        raise SessionError("a session needs a board (preset A, B, C or D)")
    name = board.strip()
    if name.upper() in BOARDS:
        return name.upper()
    raise SessionError(f"unknown board {board!r}: choose a preset ({', '.join(BOARDS)})")


def _session_policies(store: SessionStore, session_id: int) -> list[dict]:
    return [store.get_policy(p["id"]) for p in store.list_policies(include_deleted=True)
            if p["session_id"] == session_id]


def find_unfinished_session(store: SessionStore, board: str, demo_episode_id: int | None,
                            settings: SessionSettings, any_demo: bool = False) -> int | None:
    """The newest unfinished session with this board, demonstration and settings, if any
    (``any_demo``: whichever demonstration it imitates)."""
    wanted = {"kind": SESSION_KIND, "board": _board_name(board), "demo_episode_id": demo_episode_id,
              "settings": settings.to_dict()}
    for row in reversed(store.list_sessions()):
        config = json.loads(row["config_json"])
        if isinstance(config.get("settings"), dict):  # settings added since it was stored take their defaults
            config = {**config, "settings": {**SessionSettings().to_dict(), **config["settings"]}}
        if any_demo:
            config = {**config, "demo_episode_id": demo_episode_id}
        if row["ended_at"] is None and config == wanted:
            return row["id"]
    return None


# The settings, the report, the software versions and the driver loop have their own modules
# (session_settings.py, session_report.py, software_versions.py, session_driver.py); the settings'
# names are imported from here as before.
__all__ = ["BOARD_FRAME", "CHIP_WEIGHT", "PHASES", "SCALE_OPERATOR", "SESSION_KIND", "PendingStroke", "PlaningSession",
           "SessionError", "SessionSettings", "StrokeRecord", "chips_cost", "find_unfinished_session"]
