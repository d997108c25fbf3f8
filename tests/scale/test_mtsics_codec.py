"""MT-SICS replies: every kind a balance sends, parsed byte-exact; and the malformed ones refused."""
import pytest

from drivers.scale.mtsics import (ErrorReply, MtSicsError, ResetReply, StatusReply, WeightReply, encode_command,
                                  format_error, format_reset, format_status, format_weight, parse_reply)


@pytest.mark.parametrize("line, reply", [
    (b"S S      100.00 g\r\n", WeightReply("S", True, 100.0, "g")),
    (b"S S      0.123 g\r\n", WeightReply("S", True, 0.123, "g")),
    (b"S D       12.7 g\r\n", WeightReply("S", False, 12.7, "g")),
    (b"S S     -0.004 g\r\n", WeightReply("S", True, -0.004, "g")),
    (b"S S        420 mg\r\n", WeightReply("S", True, 420.0, "mg")),
    (b"T S     12.500 g\r\n", WeightReply("T", True, 12.5, "g")),
    (b"S I\r\n", StatusReply("S", "I")),
    (b"S +\r\n", StatusReply("S", "+")),
    (b"S -\r\n", StatusReply("S", "-")),
    (b"Z A\r\n", StatusReply("Z", "A")),
    (b"Z I\r\n", StatusReply("Z", "I")),
    (b"Z +\r\n", StatusReply("Z", "+")),
    (b"Z -\r\n", StatusReply("Z", "-")),
    (b"T I\r\n", StatusReply("T", "I")),
    (b"T +\r\n", StatusReply("T", "+")),
    (b"T -\r\n", StatusReply("T", "-")),
    (b"ES\r\n", ErrorReply("ES")),
    (b"ET\r\n", ErrorReply("ET")),
    (b"EL\r\n", ErrorReply("EL")),
    (b'I4 A "B021002593"\r\n', ResetReply("B021002593")),
])
def test_every_reply_kind_parses(line, reply):
    assert parse_reply(line) == reply


def test_weights_in_grams_whatever_the_unit():
    assert parse_reply(b"S S        420 mg\r\n").grams == pytest.approx(0.42)
    assert parse_reply(b"S S      0.0012 kg\r\n").grams == pytest.approx(1.2)


def test_status_replies_say_what_they_mean():
    assert "overload" in parse_reply(b"S +\r\n").meaning
    assert "underload" in parse_reply(b"S -\r\n").meaning
    assert "not executable" in parse_reply(b"S I\r\n").meaning
    assert "zeroing range" in parse_reply(b"Z +\r\n").meaning
    assert "syntax" in parse_reply(b"ES\r\n").meaning


@pytest.mark.parametrize("line, words", [
    (b"", "empty"),
    (b"\r\n", "empty"),
    (b"S S      1.00 lb\r\n", "'lb'"),
    (b"S S      1.00 oz\r\n", "'oz'"),
    (b"S S      1,00 g\r\n", "not a number"),
    (b"S S      abc g\r\n", "not a number"),
    (b"S X      1.00 g\r\n", "unknown"),
    (b"Z S      1.00 g\r\n", "malformed"),
    (b"S Q\r\n", "unknown"),
    (b"S S 1.0\r\n", "malformed"),
    (b"HELLO\r\n", "not an MT-SICS reply"),
    (b"I4 A B02\r\n", "malformed reset"),
    (b"S S \xff 1.0 g\r\n", "not ASCII"),
    (b"S S " + b"1" * 200 + b" g\r\n", "too long"),
    (b"S S 1.0 g\r\nS S 2.0 g\r\n", "more than one line"),
])
def test_malformed_replies_are_refused_with_the_reason(line, words):
    with pytest.raises(MtSicsError, match=words):
        parse_reply(line)


def test_formatting_is_what_a_balance_sends_and_round_trips():
    assert encode_command("S") == b"S\r\n"
    assert encode_command("SI") == b"SI\r\n"
    assert format_weight("S", True, 100.0) == b"S S     100.00 g\r\n"
    assert format_weight("SI", False, 0.123, decimals=3) == b"S D      0.123 g\r\n"
    assert format_weight("T", True, 12.5, decimals=3) == b"T S     12.500 g\r\n"
    assert format_status("SI", "I") == b"S I\r\n"
    assert format_status("Z", "A") == b"Z A\r\n"
    assert format_error("EL") == b"EL\r\n"
    assert format_reset("X1") == b'I4 A "X1"\r\n'
    for line in (format_weight("S", True, -1.5), format_status("T", "-"), format_reset("SN 7")):
        assert parse_reply(line) is not None
    with pytest.raises(MtSicsError):
        encode_command("PWR")
    with pytest.raises(MtSicsError):
        format_status("Z", "S")
