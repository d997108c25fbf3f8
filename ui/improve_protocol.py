"""What the Improve tab needs from the appliance's improvement sessions.

The planing improvement wizard (IP reenactments, then PI2 update rounds,
UP1/UP2) belongs to the appliance; the panel drives it through the small
interface below. The tab appears only when the API offers it
(``supports_improvement``), so the panel works before it exists.

Flow per stroke: ``preview_next()`` (shown for confirmation) ->
``run_next_stroke()`` (moves the robot, returns the StrokeRequest that now
waits) -> ``enter_weight(grams)``; ``correct_weight`` fixes an earlier entry.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from appliance.api import MotionPreview, Progress, SessionReport, StrokeRequest


@dataclass
class SessionProgress:
    strokes_done: int
    strokes_total: int
    phase: str  # phase of the next stroke ("IP", "EXP1", ...), "done" at the end
    finished: bool


@dataclass
class ChipEntry:
    stroke_index: int
    phase: str
    grams: float
    correction_reason: str = ""  # non-empty when the entry was corrected


@dataclass
class SessionSummary:
    session_id: int
    board: str
    demo_id: int
    strokes_done: int
    strokes_total: int
    finished: bool


class ImprovementSession(Protocol):
    session_id: int

    def request(self) -> StrokeRequest | None: ...  # the stroke waiting for its weight, else None
    def preview_next(self) -> MotionPreview: ...  # what the next stroke will do; UserError when finished
    def run_next_stroke(self, progress: Progress | None = None) -> StrokeRequest: ...  # moves the robot
    def enter_weight(self, grams: float) -> None: ...  # UserError on a bad value or nothing waiting
    def correct_weight(self, stroke_index: int, grams: float, reason: str) -> None: ...
    def progress(self) -> SessionProgress: ...
    def weights(self) -> list[ChipEntry]: ...
    def report(self) -> SessionReport: ...
    # what the chip dialog shows beside the entry
    def stroke_profile(self, stroke_index: int): ...  # (t_s, normal_force_n) of the stroke's recording, or None
    def stroke_problem(self, stroke_index: int) -> str: ...  # what went wrong in the stroke, "" when nothing


class ImprovementApi(Protocol):
    """Methods an ApplianceApi adds to offer the Improve tab."""

    def start_improvement(self, demo_id: int, board: str) -> ImprovementSession: ...
    def improvement_sessions(self) -> list[SessionSummary]: ...  # newest first, unfinished ones resumable
    def resume_improvement(self, session_id: int) -> ImprovementSession: ...


def supports_improvement(api) -> bool:
    """True when ``api`` offers the improvement-session methods."""
    return all(callable(getattr(api, name, None)) for name in ("start_improvement", "improvement_sessions", "resume_improvement"))
