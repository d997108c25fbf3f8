"""FRI 1.0 codec against hand-built bytes at the offsets HARDWARE.md documents."""
import re
import struct

import numpy as np
import pytest

from drivers.fri import codec
from drivers.fri.plausibility import Implausible, MeasurementCheck

PI_BYTES = bytes.fromhex("db0f4940")  # 0x40490FDB little-endian: float32 pi


def test_sizes_match_the_documented_struct_formats():
    assert struct.calcsize(codec.MSR_STRUCT_FORMAT) == codec.MSR_SIZE == 916
    assert struct.calcsize(codec.CMD_STRUCT_FORMAT) == codec.CMD_SIZE == 376


MSR_OFFSETS = {
    "send_seq": 0, "refl_seq": 2, "packet_size": 4, "datagram_id": 6,
    "krl_real": 8, "krl_int": 72, "krl_bool": 136, "krl_fill": 138,
    "timestamp": 140, "state": 144, "quality": 146, "desired_msr_sample_time": 148,
    "desired_cmd_sample_time": 152, "safety_limits": 156,
    "answer_rate": 160, "latency": 164, "jitter": 168, "miss_rate": 172, "miss_counter": 176,
    "power": 180, "control": 182, "error": 184, "warning": 186, "temperature": 188,
    "msr_jnt_pos": 216, "msr_cart_pos": 244, "cmd_jnt_pos": 292, "cmd_jnt_pos_fri_offset": 320,
    "cmd_cart_pos": 348, "cmd_cart_pos_fri_offset": 396, "msr_jnt_trq": 444, "est_ext_jnt_trq": 472,
    "est_ext_tcp_ft": 500, "jacobian": 524, "mass_matrix": 692, "gravity": 888,
}
CMD_OFFSETS = {
    "send_seq": 0, "refl_seq": 2, "packet_size": 4, "datagram_id": 6,
    "krl_real": 8, "krl_int": 72, "krl_bool": 136, "krl_fill": 138,
    "cmd_flags": 140, "jnt_pos": 144, "cart_pos": 172, "add_jnt_trq": 220, "add_tcp_ft": 248,
    "jnt_stiffness": 272, "jnt_damping": 300, "cart_stiffness": 328, "cart_damping": 352,
}


@pytest.mark.parametrize("dtype,offsets", [(codec.MSR_DTYPE, MSR_OFFSETS), (codec.CMD_DTYPE, CMD_OFFSETS)])
def test_field_offsets_are_the_documented_ones(dtype, offsets):
    assert {name: dtype.fields[name][1] for name in dtype.names} == offsets



def test_field_structs_read_at_the_documented_offsets():
    # the link and the plausibility check read these fields at the dtype's offsets
    for names, fmt, offset in [(("send_seq", "refl_seq", "packet_size", "datagram_id"), "<HHHH", 0),
                               (("timestamp",), "<f", 140), (("state", "quality"), "<HH", 144),
                               (("state", "quality", "desired_msr_sample_time"), "<HHf", 144),
                               (("desired_msr_sample_time",), "<f", 148), (("power", "control"), "<HH", 180)]:
        reader, at = codec.field_struct(codec.MSR_DTYPE, *names)
        assert (reader.format, at) == (fmt, offset)
    assert codec.field_struct(codec.CMD_DTYPE, "send_seq", "refl_seq")[1] == 0
    buf = _golden_measurement()
    reader, at = codec.field_struct(codec.MSR_DTYPE, "state", "quality", "desired_msr_sample_time")
    assert reader.unpack_from(buf, at) == (2, 3, pytest.approx(0.001))
    with pytest.raises(ValueError, match="safety_limits.*148"):
        codec.field_struct(codec.MSR_DTYPE, "state", "quality", "safety_limits")  # not consecutive
    with pytest.raises(ValueError, match="temperature"):
        codec.field_struct(codec.MSR_DTYPE, "temperature")  # an array, not a scalar
    assert codec.field_slots(codec.MSR_DTYPE, "msr_cart_pos") == slice(244 // 4, 244 // 4 + 12)


def test_float_slots_are_the_f_fields_of_the_documented_format():
    expected = []
    for count, code in re.findall(r"(\d*)([HfiI])", codec.MSR_STRUCT_FORMAT):
        expected += [code] * int(count or 1)
    # 4-byte slots: an f, i or I fills one; two H share one
    slots, half = [], False
    for code in expected:
        if code == "H":
            if not half:
                slots.append(False)
            half = not half
        else:
            slots.append(code == "f")
    np.testing.assert_array_equal(codec.float32_slots(codec.MSR_DTYPE), slots)

def _golden_measurement() -> bytes:
    buf = bytearray(916)
    struct.pack_into("<4H", buf, 0, 65535, 1234, 916, 0x2006)
    buf[8:12] = PI_BYTES  # krl_real[0] = pi
    struct.pack_into("<i", buf, 72 + 4 * 15, -7)  # krl_int[15]
    struct.pack_into("<H", buf, 136, 0b101)
    struct.pack_into("<fHHfff", buf, 140, 12.5, 2, 3, 0.001, 0.001, 0.0)
    struct.pack_into("<ffffI", buf, 160, 1.0, 0.25, 0.05, 0.0, 42)
    struct.pack_into("<4H", buf, 180, 0x7F, 2, 0, 0)
    struct.pack_into("<7f", buf, 216, *[0.1 * (i + 1) for i in range(7)])
    struct.pack_into("<12f", buf, 244, 1, 0, 0, 0.5, 0, 1, 0, -0.1, 0, 0, 1, 0.8)
    struct.pack_into("<6f", buf, 500, 1, 2, -20, 0.3, 0.2, 0.1)
    buf[524 + 41 * 4 : 524 + 42 * 4] = PI_BYTES  # jacobian[41]
    struct.pack_into("<f", buf, 888 + 6 * 4, -9.5)  # gravity[6]
    return bytes(buf)


def test_decode_golden_measurement():
    msr = codec.decode_measurement(_golden_measurement())
    assert msr["send_seq"] == 65535 and msr["refl_seq"] == 1234
    assert msr["krl_real"][0] == np.float32(np.pi)
    assert msr["krl_int"][15] == -7 and msr["krl_bool"] == 5
    assert msr["timestamp"] == 12.5
    assert msr["state"] == codec.FriState.CMD and msr["quality"] == codec.FriQuality.PERFECT
    assert msr["miss_counter"] == 42 and msr["power"] == 0x7F and msr["control"] == codec.ControlMode.CART_IMP
    np.testing.assert_allclose(msr["msr_jnt_pos"], np.float32([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]))
    frame = codec.frame_to_matrix(msr["msr_cart_pos"])
    np.testing.assert_allclose(frame[:3, 3], [0.5, -0.1, 0.8], atol=1e-7)
    assert msr["est_ext_tcp_ft"][2] == -20.0
    assert msr["jacobian"][41] == np.float32(np.pi)
    assert msr["gravity"][6] == -9.5


def test_encode_golden_measurement_round_trip():
    golden = _golden_measurement()
    assert codec.encode(codec.decode_measurement(golden).copy()) == golden


def test_encode_golden_command():
    cmd = codec.new_command()
    cmd["send_seq"] = 0
    cmd["refl_seq"] = 65535
    cmd["cmd_flags"] = codec.FLAGS_FOR_CONTROL[codec.ControlMode.CART_IMP]
    cmd["jnt_pos"][0] = np.pi
    cmd["add_tcp_ft"][:] = [0, 0, -20, 0, 0, 0]
    cmd["cart_stiffness"][:] = [4000, 4000, 0, 200, 200, 200]
    cmd["cart_damping"][:] = 0.7

    expected = bytearray(376)
    struct.pack_into("<4H", expected, 0, 0, 65535, 376, 0x1005)
    struct.pack_into("<I", expected, 140, 0x0100 | 0x0400 | 0x1000 | 0x2000)
    expected[144:148] = PI_BYTES
    struct.pack_into("<6f", expected, 248, 0, 0, -20, 0, 0, 0)
    struct.pack_into("<6f", expected, 328, 4000, 4000, 0, 200, 200, 200)
    struct.pack_into("<6f", expected, 352, *([0.7] * 6))
    assert codec.encode(cmd) == bytes(expected)
    assert codec.decode_command(bytes(expected))["cmd_flags"] == 0x3500


def test_sequence_counter_wraps():
    assert codec.next_seq(65534) == 65535
    assert codec.next_seq(65535) == 0


def test_flag_values():
    f = codec.CmdFlags
    assert (f.JNTPOS, f.JNTTRQ, f.JNTSTIFF, f.JNTDAMP) == (0x1, 0x4, 0x10, 0x20)
    assert (f.CARTPOS, f.TCPFT, f.CARTSTIFF, f.CARTDAMP) == (0x100, 0x400, 0x1000, 0x2000)
    assert codec.FLAGS_FOR_CONTROL[codec.ControlMode.POSITION] == 0x1
    assert codec.FLAGS_FOR_CONTROL[codec.ControlMode.JNT_IMP] == 0x35


@pytest.mark.parametrize("size", [0, 1, 375, 377, 915, 917, 2000])
def test_wrong_sizes_are_refused(size):
    with pytest.raises(codec.FriDecodeError):
        codec.decode_measurement(bytes(size))
    with pytest.raises(codec.FriDecodeError):
        codec.decode_command(bytes(size))


def test_wrong_id_is_refused():
    buf = bytearray(_golden_measurement())
    struct.pack_into("<H", buf, 6, 0x1005)
    with pytest.raises(codec.FriDecodeError, match="id"):
        codec.decode_measurement(bytes(buf))


def test_mirror_current_command_adds_the_fri_offsets():
    msr = codec.new_measurement()
    msr["cmd_jnt_pos"][:] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    msr["cmd_jnt_pos_fri_offset"][:] = 0.01
    msr["cmd_cart_pos"][:] = codec.matrix_to_frame(np.eye(4))
    msr["cmd_cart_pos_fri_offset"][3] = 0.002
    cmd = codec.new_command()
    codec.mirror_current_command(msr, cmd)
    np.testing.assert_allclose(cmd["jnt_pos"], np.float32([0.11, 0.21, 0.31, 0.41, 0.51, 0.61, 0.71]), rtol=1e-6)
    assert cmd["cart_pos"][3] == np.float32(0.002) and cmd["cart_pos"][0] == 1.0


def test_fri_tcp_ft_order_swaps_torques_both_ways_and_in_batches():
    fri = [1.0, 2.0, 3.0, 6.0, 5.0, 4.0]  # Fx Fy Fz Tz Ty Tx
    np.testing.assert_array_equal(codec.wrench_from_tcp_ft(fri), [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(codec.wrench_to_tcp_ft([1, 2, 3, 4, 5, 6]), fri)
    batch = np.array([fri, [0, 0, -20.0, 0.5, 0.25, 0.125]], dtype=np.float32)
    np.testing.assert_array_equal(codec.wrench_from_tcp_ft(batch), [[1, 2, 3, 4, 5, 6], [0, 0, -20, 0.125, 0.25, 0.5]])
    np.testing.assert_array_equal(codec.wrench_to_tcp_ft(codec.wrench_from_tcp_ft(batch)), batch)


def test_frames_are_row_major_rotation_then_position():
    values = np.array([0, -1, 0, 0.5, 1, 0, 0, -0.2, 0, 0, 1, 0.9])
    T = codec.frame_to_matrix(values)
    np.testing.assert_array_equal(T, [[0, -1, 0, 0.5], [1, 0, 0, -0.2], [0, 0, 1, 0.9], [0, 0, 0, 1]])
    np.testing.assert_array_equal(codec.matrix_to_frame(T), values)
    np.testing.assert_array_equal(codec.frame_to_matrix(T), T)  # a 4x4 passes through
    np.testing.assert_array_equal(codec.frame_to_matrix(T[:3]), T)
    R, p = codec.frames_to_rotations_positions(np.stack([values, codec.matrix_to_frame(np.eye(4))]))
    np.testing.assert_array_equal(R, [T[:3, :3], np.eye(3)])
    np.testing.assert_array_equal(p, [[0.5, -0.2, 0.9], [0, 0, 0]])
    for bad in (np.zeros(11), np.zeros((3, 3))):
        with pytest.raises(ValueError, match="12 values"):
            codec.frame_to_matrix(bad)


@pytest.mark.parametrize("size,datagram_id,decode", [(916, 0x2006, codec.decode_measurement),
                                                      (376, 0x1005, codec.decode_command)])
def test_random_bodies_behind_a_valid_header_decode_to_their_own_bytes(size, datagram_id, decode):
    """A valid header gets past the size and id checks, so every field of a random body is decoded:
    the record must be the datagram's bytes at the documented offsets, whatever they hold (NaNs too)."""
    rng = np.random.default_rng(0)
    offsets = MSR_OFFSETS if size == 916 else CMD_OFFSETS
    for _ in range(300):
        buf = bytearray(rng.integers(0, 256, size, dtype=np.uint8).tobytes())
        struct.pack_into("<4H", buf, 0, int(rng.integers(65536)), int(rng.integers(65536)), size, datagram_id)
        rec = decode(bytes(buf))
        assert codec.encode(rec.copy()) == bytes(buf)
        for name, offset in offsets.items():
            assert rec[name].tobytes() == bytes(buf[offset:offset + rec.dtype.fields[name][0].itemsize]), name


def test_random_bodies_never_pass_or_crash_the_plausibility_check():
    rng = np.random.default_rng(1)
    rx = bytearray(916)
    check = MeasurementCheck(rx, max_gap_cycles=10)
    for _ in range(300):
        rx[:] = rng.integers(0, 256, 916, dtype=np.uint8).tobytes()
        struct.pack_into("<4H", rx, 0, int(rng.integers(65536)), 0, 916, 0x2006)
        assert check.check() != Implausible.NONE
