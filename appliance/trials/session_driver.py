"""The driver loop of a planing session: run each pending stroke, take its chips weight, write the report."""
from __future__ import annotations

from typing import Callable

from appliance.api import SessionReport
from appliance.errors import UserError
from appliance.trials.planing_session import SCALE_OPERATOR, PendingStroke, PlaningSession
from appliance.trials.session_settings import SessionError
from appliance.trials.stroke_runner import StrokeOutcome, StrokeRunner

WeightSource = Callable[[PendingStroke, StrokeOutcome | None, str | None], str | float]
ProgressCallback = Callable[[float, str], None]


def scale_weight_source(request: PendingStroke, outcome: StrokeOutcome | None, refusal: str | None) -> float:
    """Auto-scale: the scale's reading of the stroke (stored with operator "scale")."""
    if refusal is not None:
        raise SessionError(f"the scale's reading for stroke {request.stroke_index + 1} was refused: {refusal}")
    if outcome is None or outcome.scale_reading_g is None:
        raise SessionError(f"stroke {request.stroke_index + 1} has no scale reading: weigh the chips and enter them")
    return outcome.scale_reading_g


def run_session(session: PlaningSession, runner: StrokeRunner, weight_source: WeightSource,
                progress: ProgressCallback | None = None, operator: str | None = None) -> SessionReport:
    """Step the session to its end: run each pending stroke, then take its weight from
    ``weight_source(request, outcome, refusal)`` (asked again with the refusal message
    when an entry is refused; it may return ``(weight, operator)``), and write the report.
    ``operator`` defaults to "scale" for `scale_weight_source`."""
    who = operator if operator is not None else (SCALE_OPERATOR if weight_source is scale_weight_source else None)
    outcome = session.last_outcome()
    while (request := session.pending()) is not None:
        if request.awaiting == "stroke":
            outcome = runner.run_stroke(session.next_stroke_policy(), stroke_index=request.stroke_index)
            session.record_stroke(outcome)
            request = session.pending()
        refusal = None
        while True:
            entry = weight_source(request, outcome, refusal)
            entered_by = who
            if isinstance(entry, tuple):  # (weight, who entered it)
                entry, entered_by = entry
            try:
                grams = session.enter_weight(entry, operator=entered_by)
                break
            except UserError as error:
                if isinstance(error, SessionError):
                    raise
                refusal = str(error)
        if progress is not None:
            done = request.stroke_index + 1
            progress(done / session.total_strokes,
                     f"stroke {done}/{session.total_strokes} {request.phase} {request.phase_index + 1}/"
                     f"{request.phase_total}: {grams:.3f} g")
    provenance = getattr(runner, "provenance", None)
    return session.report(provenance=provenance() if provenance is not None else {"runner": type(runner).__name__})
