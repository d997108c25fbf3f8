"""The supervised planing session as the panel drives it, one stroke at a time.

Wraps ``appliance.trials.planing_session.PlaningSession`` (what is stored,
resumed and learned) and a stroke runner (how a stroke is run over the real
FRI path: the emulator's runner, or on a real robot the lab runner on the
registered board) behind the small interface of ``appliance/api.py``
(ImprovementSession): preview the next stroke, run it, enter its chips
weight, correct one, read progress and the report. The session never moves
the robot by itself: every stroke is the operator's ``run_next_stroke``. On
a real robot with a lab balance ([scale] port) the balance's reading is
entered for the operator; without one, or when it gave none, the operator
types it in the dialog.
"""
from __future__ import annotations

import json
import threading

import numpy as np

from appliance.api import (ChipEntry, MotionPreview, Progress, SessionProgress, SessionReport, SessionSummary,
                           StrokeRequest)
from appliance.errors import UserError
from appliance.events import abort_message
from appliance.trials.emulator_runner import stroke_points
from appliance.trials.imitation import DemonstrationError, demo_arrays_from_episode
from appliance.trials.planing_session import SCALE_OPERATOR, SESSION_KIND, PlaningSession, SessionSettings


class PanelSession:
    """One planing session run from the panel on ``app`` (appliance.service.Appliance)."""

    def __init__(self, app, session: PlaningSession):
        self.app = app
        self.session = session
        self.session_id = session.session_id
        self.scale = None
        self.last_message = ""  # what the last stroke told the operator (a failure, the balance's refusal)
        if app.emulation is not None:
            state_dir = app.data_dir / "trials" / f"session-{session.session_id}"
            self._runner = app.emulation.stroke_runner(app, session.board, session.settings.seed, state_dir)
        else:
            self._runner = self._lab_runner()
        self._lock = threading.Lock()  # one stroke or entry at a time

    def _lab_runner(self):
        from appliance.trials.lab_runner import LabStrokeRunner

        frame = self.session.board_frame()
        if frame is None:
            frame = self.app.board_frame
            if frame is None:
                raise UserError("register the board first (Register board), with the plane parked over it")
            self.session.set_board_frame(frame)
        self.app.board_frame = frame
        self.scale = self.app.chip_scale()  # the appliance's one connection, closed when it stops
        return LabStrokeRunner(self.app, frame, self.session.board, scale=self.scale, say=self._tell)

    def _tell(self, message: str) -> None:
        if "failed" in message or "no reading" in message or "no chips" in message:
            self.last_message = message

    def request(self) -> StrokeRequest | None:
        pending = self.session.pending()
        return pending if pending is not None and pending.awaiting == "weight" else None

    def preview_next(self) -> MotionPreview:
        pending = self.session.pending()
        if pending is None:
            raise UserError("the session is finished: no stroke to run")
        if pending.awaiting == "weight":
            raise UserError(f"enter the chips weight of stroke {pending.stroke_index + 1} first")
        points = stroke_points(self.session.next_stroke_policy())
        what = f"stroke {pending.stroke_index + 1}/{self.session.total_strokes} ({pending.phase} {pending.phase_index + 1})"
        return self.app.preview(points, f"plane {what} on board {self.session.board}")

    def run_next_stroke(self, progress: Progress | None = None) -> StrokeRequest:
        with self._lock:
            self.preview_next()  # the same refusals, before anything moves
            if progress:
                progress(0.0, "stroke running")
            self.last_message = ""
            pending = self.session.pending()
            outcome = self._runner.run_stroke(self.session.next_stroke_policy(), stroke_index=pending.stroke_index)
            self.session.record_stroke(outcome)
            if outcome.episode_id is not None:
                # a "session" event: every panel's episode lists and export checklist follow the store
                self.app.log_event("session", f"session {self.session.session_id}: stroke {pending.stroke_index + 1} "
                                              f"recorded as episode {outcome.episode_id}")
            if self.scale is not None and outcome.scale_reading_g is not None:
                self.session.enter_weight(outcome.scale_reading_g, operator=SCALE_OPERATOR)
                if progress:
                    progress(1.0, f"stroke done: {outcome.scale_reading_g:.3f} g on the balance")
                return self.request()
            if progress:
                progress(1.0, "stroke done: weigh the chips")
            return self.request()

    def enter_weight(self, grams) -> None:
        with self._lock:
            self.session.enter_weight(grams)

    def correct_weight(self, stroke_index: int, grams, reason: str) -> None:
        with self._lock:
            self.session.correct_weight(stroke_index, grams, reason)

    def progress(self) -> SessionProgress:
        pending = self.session.pending()
        done = sum(1 for entry in self.session.weights())
        return SessionProgress(
            strokes_done=done,
            strokes_total=self.session.total_strokes,
            phase="done" if pending is None else pending.phase,
            finished=pending is None,
        )

    def weights(self) -> list[ChipEntry]:
        return [
            ChipEntry(w["stroke_index"], w["phase"], float(w["grams"]), w["reason"] if w["corrected"] else "")
            for w in self.session.weights()
        ]

    def report(self) -> SessionReport:
        return self.session.report()

    # --- what the chip dialog shows beside the entry ------------------------------
    def stroke_profile(self, stroke_index: int):
        """The measured normal force of stroke ``stroke_index`` (0-based): (t_s from its start, newtons),
        from its recorded episode; None when it has none (no recording, or the plane never pressed on
        the board: the chip dialog then shows the stroke without a profile, the weight is still asked)."""
        if not 0 <= stroke_index < len(self.session.strokes):
            return None
        episode_id = self.session.strokes[stroke_index].episode_id
        if episode_id is None:
            return None
        try:
            arrays = demo_arrays_from_episode(self.app.episode_arrays(episode_id))
        except DemonstrationError:
            return None
        t = np.asarray(arrays["t_s"], dtype=float)
        return t - t[0], np.asarray(arrays["normal_force_n"], dtype=float)

    def stroke_problem(self, stroke_index: int) -> str:
        """What went wrong in stroke ``stroke_index``, in the operator's words; "" when nothing did."""
        if not 0 <= stroke_index < len(self.session.strokes):
            return ""
        details = self.session.strokes[stroke_index].details or {}
        if details.get("aborted"):
            return abort_message(_abort_state(details["aborted"]), "the stroke")
        if details.get("stalled"):
            return "the plane stalled in the wood during the stroke"
        return ""


def start(app, demo_id: int | None, board: str, settings: SessionSettings | None = None) -> PanelSession:
    """A new session imitating demonstration ``demo_id`` on ``board``; on a real robot with the
    board registered, ``demo_id`` None imitates the board's typical stroke laid onto it."""
    if demo_id is None:
        if app.board_frame is None:
            raise UserError("choose a demonstration, or register the board to plane its typical stroke")
        from appliance.trials.boards import board_spec
        from appliance.trials.lab_runner import demonstration_on_board

        name = board_spec(board).name
        tool = app.client.status().msr_cart_pos.reshape(3, 4)[:, :3]
        demo = demonstration_on_board(app.board_frame, name, tool, seed=(settings or SessionSettings()).seed)
    else:
        demo = demo_arrays_from_episode(app.episode_arrays(demo_id))
    session = PlaningSession.create(app.store, demo, board, settings or SessionSettings(), demo_episode_id=demo_id)
    if app.board_frame is not None and app.emulation is None:
        session.set_board_frame(app.board_frame)
    return PanelSession(app, session)


def resume(app, session_id: int) -> PanelSession:
    return PanelSession(app, PlaningSession.resume(app.store, session_id))


def summaries(app) -> list[SessionSummary]:
    """Every planing session, newest first."""
    out = []
    for row in reversed(app.store.list_sessions()):
        config = json.loads(row["config_json"])
        if config.get("kind") != SESSION_KIND:
            continue
        session = PlaningSession.resume(app.store, row["id"])
        out.append(SessionSummary(
            session_id=row["id"], board=session.board, demo_id=config.get("demo_episode_id") or 0,
            strokes_done=len(session.weights()), strokes_total=session.total_strokes, finished=session.finished,
        ))
    return out


def _abort_state(name: str):
    from drivers.fri.link import TrajectoryState

    try:
        return TrajectoryState[str(name).upper()]
    except KeyError:
        return name
