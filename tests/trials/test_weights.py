"""Chips-weight entry: what is accepted (in grams) and every refusal with its message."""
import math

import pytest

from appliance.errors import UserError
from appliance.trials.weights import MAX_GRAMS_PER_STROKE, WeightEntryError, parse_chips_weight


@pytest.mark.parametrize("text, grams", [
    ("0.42", 0.42), ("0.42 g", 0.42), ("0.42g", 0.42), (" 0.42 grams ", 0.42), ("420 mg", 0.42),
    ("420mg", 0.42), (".5", 0.5), ("0", 0.0), ("+0.3", 0.3), ("50", 50.0), (0.25, 0.25), (1, 1.0),
])
def test_accepted_entries_in_grams(text, grams):
    assert parse_chips_weight(text) == pytest.approx(grams, abs=1e-12)


@pytest.mark.parametrize("text, words", [
    ("", ["no chips weight entered", "grams"]),
    ("   ", ["no chips weight entered"]),
    ("abc", ["not a chips weight", "0.42 g"]),
    ("0.4 0.5", ["not a chips weight"]),
    ("1.2.3", ["not a chips weight"]),
    ("-0.1", ["negative", "0 g or more"]),
    ("-0.1 g", ["negative"]),
    ("nan", ["not a weight"]),
    ("NaN g", ["not a chips weight"]),
    ("inf", ["not a weight"]),
    ("-inf", ["not a weight"]),
    ("1e400", ["not a finite weight"]),
    (math.nan, ["not a finite weight"]),
    (math.inf, ["not a finite weight"]),
    ("60", ["more than the 50 g", "tare"]),
    ("50001 mg", ["more than the 50 g"]),
    (120.0, ["more than the 50 g"]),
    ("0.42 kg", ["kilograms (kg) is not accepted", "grams", "420 mg"]),
    ("0.42 lb", ["pounds"]),
    ("0.01 oz", ["ounces"]),
    ("42 x", ["the unit 'x' is not accepted"]),
    ("0,42", ["decimal comma", "0.42"]),
    ("0,42 g", ["decimal comma"]),
    (True, ["must be a number"]),
    (None, ["text or a number"]),
])
def test_refusals_say_what_is_wrong_and_what_is_expected(text, words):
    with pytest.raises(WeightEntryError) as refused:
        parse_chips_weight(text)
    assert isinstance(refused.value, UserError)
    for word in words:
        assert word in str(refused.value)


def test_the_limit_is_inclusive():
    assert parse_chips_weight(str(MAX_GRAMS_PER_STROKE)) == MAX_GRAMS_PER_STROKE
    with pytest.raises(WeightEntryError):
        parse_chips_weight(str(MAX_GRAMS_PER_STROKE + 0.001))
