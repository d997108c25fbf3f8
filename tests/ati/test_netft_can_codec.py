"""Byte-level vectors of the Net F/T CAN short request (little-endian)."""

import pytest

from drivers.ati import netft_can_codec as c
from drivers.ati.errors import FtProtocolError


def test_requests_are_one_byte():
    assert c.request_short() == b"\x02"
    assert c.request_bias() == b"\x04"
    assert c.request_short(c.NetFtCanLayout(request_short_byte=0x12)) == b"\x12"


def test_short_reply_frames():
    # Fx=1 Fy=0x1234 Fz=1000 Tx=-1 Ty=-300 Tz=-2, status 0x0102, sample 65535
    first, second = c.encode_short_reply([1, 0x1234, 1000, -1, -300, -2], status=0x0102, sample=0xFFFF)
    assert first == bytes.fromhex("0100 FFFF 3412 D4FE")  # Fx, Tx, Fy, Ty
    assert second == bytes.fromhex("E803 FEFF 0201 FFFF")  # Fz, Tz, status, sample
    f = c.decode_force_frame(first)
    t = c.decode_torque_frame(second)
    assert f == (1, -1, 0x1234, -300)
    assert t == (1000, -2, 0x0102, 0xFFFF)
    assert c.merge_short(f, t) == (1, 0x1234, 1000, -1, -300, -2)


def test_bad_lengths_and_values():
    with pytest.raises(FtProtocolError):
        c.decode_force_frame(bytes(7))
    with pytest.raises(FtProtocolError):
        c.decode_torque_frame(bytes(9))
    with pytest.raises(FtProtocolError):
        c.encode_short_reply([40000, 0, 0, 0, 0, 0], 0, 0)
    with pytest.raises(FtProtocolError):
        c.check_base_id(0x7FA)
