"""Plain continuous output: a balance that prints one weight line after another, unasked.

Many balances (and MT-SICS balances set to "continuous" or SIR) can stream
their display instead of answering commands. The lines seen in the field:

    "+    12.345 g"       sign, value, unit
    "     12.345 g ?"     a trailing "?" marks an unstable reading
    "+    12.345"         no unit while the display is unstable (some makers)
    "ST,+00012.34  g"     A&D style header: ST stable, US unstable, OL overload
    "S S     12.345 g"    MT-SICS SIR: S stable, S D dynamic

``parse_line`` reads any of them; a reading without a stability mark has
``marked_stable`` None, and the driver judges stability from a window of
readings (drivers/scale/scale.py).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from drivers.scale.mtsics import WEIGHT_UNITS_G, MtSicsError, StatusReply, WeightReply, parse_reply

_PLAIN = re.compile(r"^\s*(?P<sign>[+-]?)\s*(?P<value>(\d+(\.\d*)?|\.\d+))\s*(?P<unit>[a-zA-Z]+)?\s*(?P<mark>\?)?\s*$")
_HEADER = re.compile(r"^\s*(?P<head>ST|US|OL|QT|WT)\s*,\s*(?P<rest>.*)$")


class ContinuousFormatError(ValueError):
    """A line that is no weight reading."""


@dataclass(frozen=True)
class ContinuousReading:
    """One streamed reading: grams, the balance's stability mark if it sends one, overload."""

    grams: float
    marked_stable: bool | None
    overload: bool = False


def parse_line(line: bytes | str) -> ContinuousReading:
    """One streamed line as a reading; ContinuousFormatError when it is none."""
    text = line.decode("ascii", errors="replace") if isinstance(line, bytes) else line
    text = text.strip("\r\n\x00 ")
    if not text:
        raise ContinuousFormatError("empty line")
    if text.startswith("S "):
        try:
            reply = parse_reply(text)
        except MtSicsError as exc:
            raise ContinuousFormatError(str(exc)) from None
        if isinstance(reply, WeightReply):
            return ContinuousReading(reply.grams, reply.stable)
        if isinstance(reply, StatusReply) and reply.status in "+-":
            return ContinuousReading(float("nan"), None, overload=True)
        raise ContinuousFormatError(f"no weight in {text!r}")
    marked: bool | None = None
    header = _HEADER.match(text)
    if header:
        if header.group("head") == "OL":
            return ContinuousReading(float("nan"), None, overload=True)
        marked = header.group("head") != "US"
        text = header.group("rest")
    match = _PLAIN.match(text)
    if match is None:
        raise ContinuousFormatError(f"no weight in {text!r}")
    unit = match.group("unit")
    if unit is not None and unit not in WEIGHT_UNITS_G:
        raise ContinuousFormatError(f"the balance prints weights in {unit!r}: set it to g or mg")
    value = float(match.group("value")) * (-1.0 if match.group("sign") == "-" else 1.0)
    grams = value * WEIGHT_UNITS_G[unit or "g"]
    if match.group("mark"):
        marked = False
    elif unit is None and marked is None:
        marked = False  # makers that drop the unit do so while the display moves
    return ContinuousReading(grams, marked)
