"""Plain continuous output lines of several makers."""
import math

import pytest

from drivers.scale.continuous import ContinuousFormatError, parse_line


@pytest.mark.parametrize("line, grams, stable", [
    (b"+    12.345 g\r\n", 12.345, None),
    (b"     12.345 g ?\r\n", 12.345, False),
    (b"-     0.020 g\r\n", -0.02, None),
    (b"+    12.345\r\n", 12.345, False),
    (b"ST,+00012.34  g\r\n", 12.34, True),
    (b"US,+00012.34  g\r\n", 12.34, False),
    (b"S S      0.420 g\r\n", 0.42, True),
    (b"S D      0.420 g\r\n", 0.42, False),
    (b"   420 mg\r\n", 0.42, None),
])
def test_readings(line, grams, stable):
    reading = parse_line(line)
    assert reading.grams == pytest.approx(grams) and reading.marked_stable is stable and not reading.overload


def test_overload_lines():
    assert parse_line(b"OL,+9999999  g\r\n").overload
    assert parse_line(b"S +\r\n").overload
    assert math.isnan(parse_line(b"S +\r\n").grams)


@pytest.mark.parametrize("line", [b"\r\n", b"hello\r\n", b"+ 12.3 lb\r\n", b"S I\r\n", b"12.3.4 g\r\n"])
def test_non_readings_are_refused(line):
    with pytest.raises(ContinuousFormatError):
        parse_line(line)
