"""The emulated NETCANOEM board: replies per opcode (bytes), physics, faults."""

import can
import numpy as np
import pytest

from drivers.ati import netcanoem_codec as c
from drivers.ati.mini45 import MINI45_SI_145_5_RANGE
from sim.ati_device import INT16_MAX, EmulatedNetCanOem, calibration_from_response, mini45_gauge_response
from sim.ft_transducer import constant_wrench

TRUE_WRENCH = np.array([3.0, -4.0, 20.0, 0.1, -0.2, 0.05])


def quiet_device(wrench=TRUE_WRENCH, **kwargs):
    options = dict(noise_std=np.zeros(6), offset=np.zeros(6), drift_per_kelvin=np.zeros(6))
    options.update(kwargs)
    return EmulatedNetCanOem(None, constant_wrench(wrench), **options)


def request(can_id, data=b""):
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def replies(device, can_id, data=b""):
    return [(m.arbitration_id, bytes(m.data)) for m in device.handle(request(can_id, data))]


def test_identity_opcodes_answer_on_their_own_id():
    d = quiet_device()
    assert replies(d, 0x205) == [(0x205, b"FT24145\x00")]
    assert replies(d, 0x20F) == [(0x20F, bytes.fromhex("02 01 0133"))]
    assert replies(d, 0x207) == [(0x207, bytes.fromhex("000F4240 000F4240"))]
    assert replies(d, 0x208) == [(0x208, b"\x02\x03")]
    assert replies(d, 0x209, b"\x00") == [(0x209, bytes.fromhex("0800"))]  # 2048
    assert replies(d, 0x209, b"\x63") == [(0x209, b"\x00\x00")]  # unknown channel reads 0


def test_calibration_row_is_three_frames_of_float32():
    d = quiet_device()
    out = replies(d, 0x202, b"\x01")
    assert [i for i, _ in out] == [0x202, 0x203, 0x204]
    values = [v for _, data in out for v in c.decode_calibration_part(data)]
    np.testing.assert_array_equal(values, d.calibration_matrix[1])
    assert replies(d, 0x202, b"\x06") == []


def test_gauge_frames_decode_back_to_the_true_wrench():
    d = quiet_device()
    (id0, first), (id1, second) = replies(d, 0x200)
    assert (id0, len(first), id1, len(second)) == (0x200, 8, 0x201, 6)
    status, sg0, sg2, sg4 = c.decode_gauges_first(first)
    sg1, sg3, sg5 = c.decode_gauges_second(second)
    gauges = np.array([sg0, sg1, sg2, sg3, sg4, sg5], dtype=float)
    wrench = d.calibration_matrix @ gauges / 1_000_000
    # rounding the gauges to integers costs at most half a count per gauge
    bound = 0.5 * np.abs(d.calibration_matrix).sum(axis=1) / 1_000_000
    assert status == 0
    assert np.all(np.abs(wrench - TRUE_WRENCH) <= bound + 1e-9)


def test_settings_opcodes_echo_and_base_id_moves_after_reset():
    d = quiet_device()
    assert replies(d, 0x20E, b"\x01") == [(0x20E, b"\x01")]
    assert d.baud_code == 1
    assert replies(d, 0x20D, b"\x21") == [(0x20D, b"\x21")]
    assert replies(d, 0x205)  # still at 0x20 until reset
    assert replies(d, 0x20C) == []
    assert replies(d, 0x205) == []
    assert replies(d, 0x215) == [(0x215, b"FT24145\x00")]


def test_selecting_a_missing_calibration_sets_the_error_bits():
    d = quiet_device()
    assert replies(d, 0x206, b"\x03") == [(0x206, b"\x03")]
    (_, first), _ = replies(d, 0x200)
    status = c.decode_gauges_first(first)[0]
    assert status == (1 << 6) | (1 << 15)
    replies(d, 0x206, b"\x00")
    assert c.decode_gauges_first(replies(d, 0x200)[0][1])[0] == 0


def test_faults_and_temperature_bits():
    d = quiet_device()
    d.faults = 1 << 4  # supply too high: an error -> bit 15 added
    assert d.status() == 0x8010
    d.faults = 0
    d.measured.temperature_c = 70.0
    assert d.status() == 1 << 11  # a warning only
    d.measured.temperature_c = 0.0
    assert d.status() == 1 << 12


def test_non_requests_are_ignored():
    d = quiet_device()
    assert d.handle(request(0x200, bytes(8))) == []  # a reply layout, not a request
    assert d.handle(request(0x305)) == []  # another board
    assert d.handle(can.Message(arbitration_id=0x205, is_extended_id=True)) == []
    assert d.handle(request(0x201)) == []  # opcode 1 does not exist
    assert d.ignored_frames == 2


def test_gauges_saturate_just_beyond_the_rated_range():
    response = mini45_gauge_response()
    for axis in range(6):
        at_rated = np.zeros(6)
        at_rated[axis] = MINI45_SI_145_5_RANGE[axis]
        assert np.abs(response @ at_rated).max() == pytest.approx(0.8 * INT16_MAX)
        d = quiet_device(wrench=1.5 * at_rated)
        assert max(abs(g) for g in d.gauges()) >= INT16_MAX


def test_temperature_drift_shifts_the_reading():
    drift = np.array([0.1, -0.2, 0.3, 0.001, 0.002, -0.003])
    d = quiet_device(wrench=np.zeros(6), drift_per_kelvin=drift)
    d.measured.temperature_c = 35.0  # 10 K above the 25 degC reference
    wrench = d.calibration_matrix @ np.array(d.gauges(), dtype=float) / 1e6
    np.testing.assert_allclose(wrench, 10 * drift, atol=0.02)


def test_warm_up_model_drifts_slowly():
    clock = [0.0]
    d = quiet_device(wrench=np.zeros(6), drift_per_kelvin=np.array([0.15, 0, 0, 0, 0, 0]), clock=lambda: clock[0])
    start = d.measured.current_temperature_c()
    clock[0] = 600.0
    assert start == 25.0
    assert d.measured.current_temperature_c() == pytest.approx(25.0 + 2.0 * (1 - np.exp(-1)))


def test_noise_matches_the_mini45_figures():
    d = EmulatedNetCanOem(None, constant_wrench(np.zeros(6)), offset=np.zeros(6), drift_per_kelvin=np.zeros(6))
    samples = np.array([d.calibration_matrix @ np.array(d.gauges(), float) / 1e6 for _ in range(2000)])
    np.testing.assert_allclose(samples.std(axis=0), [0.02, 0.02, 0.05, 5e-4, 5e-4, 5e-4], rtol=0.15)


def test_calibration_matrix_inverts_the_gauge_response():
    response = mini45_gauge_response()
    matrix = calibration_from_response(response, 1_000_000, 1_000_000)
    np.testing.assert_allclose(matrix @ response / 1e6, np.eye(6), atol=1e-5)
    assert np.linalg.cond(matrix) < 1e3


def test_fuzzed_frames_never_crash_the_device():
    rng = np.random.default_rng(7)
    d = EmulatedNetCanOem(None, constant_wrench(TRUE_WRENCH))
    for _ in range(5000):
        ext = bool(rng.integers(2))
        can_id = int(rng.integers(0x200, 0x210)) if rng.random() < 0.7 else int(rng.integers(0, 0x800))
        data = bytes(rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8))
        for reply in d.handle(can.Message(arbitration_id=can_id, data=data, is_extended_id=ext)):
            assert 0x200 <= reply.arbitration_id <= 0x7FF and len(reply.data) <= 8
