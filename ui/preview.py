"""The MotionPreview shown before any action that moves (or frees) the robot.

The numbers come from the appliance (``preview_action``: the same plans and
limits the action runs with); a quantity that depends on the operator (how
long a hand guides the arm in teach mode) is said in words in the preview's
details, never invented.
"""
from __future__ import annotations

import math

from appliance.api import MotionPreview
from ui.format import explain, sig, table_html


def motion_preview(api, action: str, **params) -> MotionPreview:
    """The appliance's preview of ``action`` ("mode:teach", "calibrate", "scripted_demonstrator", ...)."""
    return api.preview_action(action, **params)


def _number(value: float, unit: str) -> str | None:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return f"{sig(value)} {unit}"


def preview_html(p: MotionPreview) -> str:
    """The preview as the modal's text: what, how long, how far, how hard, and the limits."""
    details = dict(p.details)
    rows = []
    for label, value, unit in (("duration", p.duration_s, "s"), ("trajectory length", p.path_length_m, "m"),
                               ("peak force", p.peak_force_n, "N")):
        text = _number(value, unit)
        if text is None:
            text = details.pop(label, None) or details.pop(label.split()[-1], None) or "-"
        rows.append((label, text))
    rows += list(details.items())
    return f'<p style="font-size:0.9em">{explain(p.description)}</p>' + table_html(("", ""), rows)
