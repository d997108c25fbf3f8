"""Byte-level vectors of every NETCANOEM opcode (hand-built bytes, big-endian)."""

import pytest

from drivers.ati import netcanoem_codec as c
from drivers.ati.errors import FtProtocolError


def test_id_scheme_is_base_shifted_by_four_or_opcode():
    assert c.frame_id(0x20, c.OP_READ_GAUGES) == 0x200
    assert c.frame_id(0x20, c.OP_FIRMWARE) == 0x20F
    assert c.frame_id(0x7F, 0xF) == 0x7FF
    assert c.frame_id(0x00, c.OP_SERIAL) == 0x005
    assert c.split_id(0x2A7) == (0x2A, 0x7)


@pytest.mark.parametrize("base, opcode", [(0x80, 0), (-1, 0), (0x20, 0x10)])
def test_id_out_of_range_is_refused(base, opcode):
    with pytest.raises(FtProtocolError):
        c.frame_id(base, opcode)


def test_read_gauges_interleaved_order():
    # status 0x8001; sg0..sg5 = 1, -2, 300, -400, 32767, -32768
    first, second = c.encode_gauges(0x8001, [1, -2, 300, -400, 32767, -32768])
    assert first == bytes.fromhex("8001 0001 012C 7FFF")  # status, sg0, sg2, sg4
    assert second == bytes.fromhex("FFFE FE70 8000")  # sg1, sg3, sg5
    assert c.decode_gauges_first(first) == (0x8001, 1, 300, 32767)
    assert c.decode_gauges_second(second) == (-2, -400, -32768)
    assert c.merge_gauges((1, 300, 32767), (-2, -400, -32768)) == (1, -2, 300, -400, 32767, -32768)


def test_calibration_row_three_frames_of_two_float32():
    parts = c.encode_calibration_row([1.0, -2.5, 0.5, 100.0, -0.25, 3.0])
    assert parts == (bytes.fromhex("3F800000 C0200000"), bytes.fromhex("3F000000 42C80000"),
                     bytes.fromhex("BE800000 40400000"))
    assert c.decode_calibration_part(bytes.fromhex("42C80000 BE800000")) == (100.0, -0.25)
    assert c.request_calibration_row(5) == b"\x05"
    with pytest.raises(FtProtocolError):
        c.request_calibration_row(6)


def test_serial_eight_ascii_bytes():
    assert c.encode_serial("FT24145") == bytes.fromhex("46 54 32 34 31 34 35 00")
    assert c.decode_serial(bytes.fromhex("46 54 32 34 31 34 35 00")) == "FT24145"
    assert c.decode_serial(b"ABCDEFGH") == "ABCDEFGH"
    with pytest.raises(FtProtocolError):
        c.encode_serial("TOO-LONG-9")


def test_set_calibration_base_and_baud_one_byte():
    assert c.request_set_calibration(15) == b"\x0f"
    assert c.request_set_base_id(0x7F) == b"\x7f"
    assert c.request_set_baud(2) == b"\x02"
    assert c.request_diagnostic_adc(3) == b"\x03"
    for bad in (lambda: c.request_set_calibration(16), lambda: c.request_set_base_id(0x80)):
        with pytest.raises(FtProtocolError):
            bad()


def test_counts_per_unit_two_u32():
    assert c.encode_counts_per_unit(1_000_000, 752) == bytes.fromhex("000F4240 000002F0")
    assert c.decode_counts_per_unit(bytes.fromhex("000F4240 000002F0")) == (1_000_000, 752)


def test_unit_codes_and_factors():
    assert c.encode_unit_codes(2, 3) == b"\x02\x03"
    assert c.decode_unit_codes(b"\x01\x02") == (1, 2)
    assert c.FORCE_UNITS[1] == ("lbf", pytest.approx(4.4482216152605))
    assert c.TORQUE_UNITS[1][1] == pytest.approx(4.4482216152605 * 0.0254)  # lbf*in in Nm
    assert c.TORQUE_UNITS[2][1] == pytest.approx(4.4482216152605 * 0.3048)


def test_diagnostic_adc_u16_and_firmware():
    assert c.encode_diagnostic_adc(0x0ABC) == b"\x0a\xbc"
    assert c.decode_diagnostic_adc(b"\xff\xfe") == 0xFFFE
    assert c.encode_firmware(2, 1, 307) == bytes.fromhex("02 01 0133")
    assert c.decode_firmware(bytes.fromhex("03 0A FFFF")) == (3, 10, 65535)


@pytest.mark.parametrize("decode, good_length", [
    (c.decode_gauges_first, 8), (c.decode_gauges_second, 6), (c.decode_calibration_part, 8),
    (c.decode_serial, 8), (c.decode_counts_per_unit, 8), (c.decode_unit_codes, 2),
    (c.decode_diagnostic_adc, 2), (c.decode_firmware, 4)])
def test_wrong_length_is_a_protocol_error(decode, good_length):
    decode(bytes(good_length))
    for length in (0, good_length - 1, good_length + 1):
        with pytest.raises(FtProtocolError):
            decode(bytes(length))


def test_status_bits_become_named_errors_and_warnings():
    assert c.status_errors(0) == [] and c.status_warnings(0) == []
    status = (1 << 0) | (1 << 5) | (1 << 11) | (1 << 15)
    assert c.status_errors(status) == ["SUPPLY_TOO_LOW", "ANY_ERROR"]
    assert c.status_warnings(status) == ["WATCHDOG_RESET", "TEMPERATURE_TOO_HIGH"]
    assert c.status_is_error(1 << 7) and not c.status_is_error(1 << 14)
    assert c.status_warnings(1 << 14) == ["CAN_BUS_ERROR"]
    assert c.status_errors(1 << 6 | 1 << 8) == ["BAD_ACTIVE_CALIBRATION", "INVALID_CONFIGURATION"]
