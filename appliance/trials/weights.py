"""Validation of a chips weight as the operator types it (grams per planing stroke).

Accepted: a plain number of grams ("0.42", "0.42 g", "0.42g", "0.42 grams") or
milligrams ("420 mg"). Refused, each with a message that says what is wrong
and what is expected: nothing typed, not a number, several numbers, a decimal
comma, negative, NaN or infinite, more than :data:`MAX_GRAMS_PER_STROKE` (a
hand-plane stroke takes off well under a gram; tens of grams is a typo or the
bowl weighed with the chips), and any other unit (kg, lb, oz, ...).
"""
from __future__ import annotations

import math
import re

from appliance.errors import UserError

MAX_GRAMS_PER_STROKE = 50.0
EXPECTED = "enter the chips weight in grams, e.g. 0.42 or 0.42 g (or 420 mg)"

_GRAM_UNITS = {"": 1.0, "g": 1.0, "gram": 1.0, "grams": 1.0, "gr": 1.0, "mg": 1e-3}
_KNOWN_OTHER_UNITS = {"kg": "kilograms", "lb": "pounds", "lbs": "pounds", "oz": "ounces",
                      "ug": "micrograms", "µg": "micrograms", "t": "tonnes", "n": "newtons"}
_NUMBER_AND_UNIT = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\d\s.,+-][^\s]*)?\s*$")


class WeightEntryError(UserError):
    """A chips weight the operator typed is refused; the message says why and what is expected."""


def parse_chips_weight(entry: str | float | int) -> float:
    """The chips weight in grams from the operator's entry (text, or a number meaning grams).

    Raises WeightEntryError for anything that is not a plausible weight of one stroke's chips.
    """
    if isinstance(entry, bool):
        raise WeightEntryError(f"a chips weight must be a number, got {entry!r}: {EXPECTED}")
    if isinstance(entry, (int, float)):
        return _checked_grams(float(entry), repr(entry))
    if not isinstance(entry, str):
        raise WeightEntryError(f"a chips weight must be typed as text or a number, got {type(entry).__name__}: {EXPECTED}")
    text = entry.strip()
    if not text:
        raise WeightEntryError(f"no chips weight entered: {EXPECTED}")
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise WeightEntryError(f"{text!r} is not a weight: {EXPECTED}")
    if re.fullmatch(r"[+-]?\d+,\d+\s*\w*", text):
        raise WeightEntryError(f"{text!r} uses a decimal comma: use a decimal point, e.g. "
                               f"{text.replace(',', '.', 1)}")
    match = _NUMBER_AND_UNIT.match(text)
    if match is None:
        raise WeightEntryError(f"{text!r} is not a chips weight: {EXPECTED}")
    number, unit = match.group(1), (match.group(2) or "")
    factor = _GRAM_UNITS.get(unit.lower() if unit != "µg" else unit)
    if factor is None:
        named = _KNOWN_OTHER_UNITS.get(unit.lower())
        what = f"{named} ({unit})" if named else f"the unit {unit!r}"
        raise WeightEntryError(f"{text!r}: {what} is not accepted: {EXPECTED}")
    return _checked_grams(float(number) * factor, text)


def _checked_grams(grams: float, shown: str) -> float:
    if not math.isfinite(grams):
        raise WeightEntryError(f"{shown} is not a finite weight: {EXPECTED}")
    if grams < 0.0:
        raise WeightEntryError(f"{shown} is negative: a chips weight is 0 g or more")
    if grams > MAX_GRAMS_PER_STROKE:
        raise WeightEntryError(f"{shown} is {grams:g} g, more than the {MAX_GRAMS_PER_STROKE:g} g one stroke "
                               "can plane off: weigh the chips of this stroke only (tare the bowl), in grams")
    return grams
