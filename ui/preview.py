"""The MotionPreview shown before any action that moves the robot.

When the API offers ``preview_action(action, **params) -> MotionPreview`` the
numbers come from the appliance (the same pre-motion checks as the CLI);
otherwise the panel can only describe the action, and says the numbers are
not known rather than inventing them.
"""
from __future__ import annotations

import math

from appliance.api import MotionPreview

_DESCRIPTIONS = {
    "mode:hold": "Hold: Cartesian impedance around the current pose.",
    "mode:teach": "Teach: gravity compensation, zero stiffness; the arm follows a hand.",
    "mode:monitor": "Monitor: the arm keeps its commanded position.",
    "calibrate": "Guided F/T calibration: the arm moves through the calibration poses.",
    "scripted_demonstrator": "Scripted demonstrator: the arm is pushed through a planing stroke in teach mode.",
}


def motion_preview(api, action: str, **params) -> MotionPreview:
    """The preview for ``action`` from the API when it can, else a description only."""
    preview = getattr(api, "preview_action", None)
    if callable(preview):
        return preview(action, **params)
    return MotionPreview(
        description=_DESCRIPTIONS.get(action, action),
        duration_s=math.nan,
        path_length_m=math.nan,
        peak_force_n=math.nan,
    )


def _number(value: float, unit: str, digits: int) -> str:
    return "not known" if value is None or math.isnan(value) else f"{value:.{digits}f} {unit}"


def preview_markdown(p: MotionPreview) -> str:
    """The preview as the modal's text."""
    return (
        f"{p.description}\n\n"
        f"| | |\n|---|---|\n"
        f"| duration | {_number(p.duration_s, 's', 1)} |\n"
        f"| trajectory length | {_number(p.path_length_m, 'm', 3)} |\n"
        f"| peak force | {_number(p.peak_force_n, 'N', 1)} |\n"
    )
