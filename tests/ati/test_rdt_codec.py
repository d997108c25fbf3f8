"""Byte-level vectors of Net F/T RDT requests and records (big-endian)."""

import pytest

from drivers.ati import rdt_codec as c
from drivers.ati.errors import FtProtocolError

RECORD_BYTES = bytes.fromhex(
    "00000001" "01020304" "80000000"  # rdt_sequence, ft_sequence, status
    "000F4240" "FFFFFFFF" "00000000"  # Fx=1e6, Fy=-1, Fz=0
    "FFF0BDC0" "7FFFFFFF" "80000000"  # Tx=-1e6, Ty=max, Tz=min
)
RECORD = c.RdtRecord(1, 0x01020304, 0x80000000, (1_000_000, -1, 0, -1_000_000, 2**31 - 1, -(2**31)))


@pytest.mark.parametrize("command, count, expected", [
    (c.CMD_STOP, 0, "1234 0000 00000000"),
    (c.CMD_START_REALTIME, 0, "1234 0002 00000000"),
    (c.CMD_START_BUFFERED, 10, "1234 0003 0000000A"),
    (c.CMD_START_MULTI_UNIT, 1, "1234 0004 00000001"),
    (c.CMD_RESET_THRESHOLD_LATCH, 0, "1234 0041 00000000"),
    (c.CMD_SET_SOFTWARE_BIAS, 0, "1234 0042 00000000"),
])
def test_request_vectors(command, count, expected):
    assert c.encode_request(command, count) == bytes.fromhex(expected)
    assert c.decode_request(bytes.fromhex(expected)) == (command, count)


def test_bad_requests():
    with pytest.raises(FtProtocolError):
        c.encode_request(0x0099)
    with pytest.raises(FtProtocolError):
        c.decode_request(bytes.fromhex("4321 0002 00000000"))  # wrong header
    with pytest.raises(FtProtocolError):
        c.decode_request(bytes.fromhex("1234 0002 000000"))  # short


def test_record_vector():
    assert len(RECORD_BYTES) == 36
    assert c.encode_record(RECORD) == RECORD_BYTES
    assert c.decode_datagram(RECORD_BYTES) == [RECORD]


def test_buffered_datagram_holds_several_records():
    second = c.RdtRecord(2, 0x01020305, 0, (5, 6, 7, 8, 9, 10))
    datagram = RECORD_BYTES + c.encode_record(second)
    assert c.decode_datagram(datagram) == [RECORD, second]
    assert c.decode_newest(datagram) == (second, 2)


@pytest.mark.parametrize("length", [0, 1, 35, 37, 71, 100])
def test_datagram_not_a_multiple_of_36_is_rejected(length):
    with pytest.raises(FtProtocolError):
        c.decode_datagram(bytes(length))
    with pytest.raises(FtProtocolError):
        c.decode_newest(bytes(length))
