"""How the panel writes numbers, tables and acronyms.

Numbers: 3 significant digits, "-" for a missing value (None, NaN).
Tables: HTML that wraps inside the panel (units in the headers).
Acronyms: ``<abbr title=...>`` so the browser explains them on hover.
"""
from __future__ import annotations

import html
import math
import re
from typing import Iterable, Sequence

MISSING = "-"

GLOSSARY = {
    "IP": "imitated policy: the demonstration's stroke as the robot reenacts it",
    "EXP1": "exploration round 1: PI2 rollouts, noisy variations of IP",
    "UP1": "updated policy after PI2 round 1",
    "EXP2": "exploration round 2: PI2 rollouts around UP1",
    "UP2": "updated policy after PI2 round 2",
    "PI2": "Policy Improvement with Path Integrals, the reinforcement-learning update",
    "FRI": "KUKA Fast Research Interface: the 1 kHz UDP link to the robot controller",
    "KRC": "KUKA robot controller",
    "CMD": "FRI command mode: this PC commands the arm",
    "MON": "FRI monitor mode: the arm only reports, this PC commands nothing",
    "F/T": "force/torque sensor (ATI) between flange and tool",
    "TCP": "tool centre point",
    "p99": "99th percentile: 99 % of the answers were faster",
    "DMP": "dynamic movement primitive: the learned stroke",
}
_ACRONYM = re.compile(r"(?<![\w/])(" + "|".join(re.escape(k) for k in sorted(GLOSSARY, key=len, reverse=True))
                      + r")(?![\w/])")


def sig(value, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits (no exponent for everyday magnitudes); "-" when missing."""
    if value is None or isinstance(value, bool):
        return MISSING if value is None else ("yes" if value else "no")
    if isinstance(value, int):
        return str(value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(x):
        return MISSING
    if x == 0.0:
        return "0"
    magnitude = math.floor(math.log10(abs(x)))
    if -4 <= magnitude < 6:
        decimals = max(0, digits - 1 - magnitude)
        return f"{round(x, decimals):.{decimals}f}"
    return f"{x:.{digits - 1}e}"


def vector(values, digits: int = 3) -> str:
    return "(" + ", ".join(sig(v, digits) for v in values) + ")"


def cell(value) -> str:
    """A table cell's text: numbers with 3 significant digits, vectors in brackets, "-" for missing."""
    if isinstance(value, (list, tuple)):
        return vector(value)
    if value is None or isinstance(value, (int, float)):
        return sig(value)
    return str(value) if str(value) else MISSING


def explain(text: str) -> str:
    """``text`` HTML-escaped, with every known acronym wrapped in <abbr title=...>."""
    escaped = html.escape(text)
    return _ACRONYM.sub(lambda m: f'<abbr title="{html.escape(GLOSSARY[m.group(1)])}">{m.group(1)}</abbr>', escaped)


TABLE_STYLE = ("width:100%;border-collapse:collapse;font-size:0.8em;table-layout:fixed;"
               "overflow-wrap:anywhere")


def table_html(headers: Sequence[str], rows: Iterable[Sequence], *, caption: str = "") -> str:
    """A compact HTML table that fits the panel; cells through ``cell``, acronyms explained."""
    head = "".join(f'<th style="text-align:left;border-bottom:1px solid #aaa;padding:2px">{explain(h)}</th>'
                   for h in headers)
    body = "".join(
        "<tr>" + "".join(f'<td style="padding:2px;border-bottom:1px solid #eee">{explain(cell(v))}</td>' for v in r)
        + "</tr>"
        for r in rows
    )
    top = f"<div style=\"font-weight:600;margin:4px 0\">{explain(caption)}</div>" if caption else ""
    return f'{top}<table style="{TABLE_STYLE}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
