"""Wrong-size, wrong-id and fuzzed datagrams are dropped and counted; the link never crashes."""
import struct

import numpy as np
import pytest

from drivers.fri import codec
from drivers.fri.stats import Counter
from drivers.types import LinkMode


def _send_and_poll(bench, data: bytes) -> bool:
    bench.krc.send_raw(data)
    return bench.link.poll()


def test_wrong_sizes_are_dropped_and_counted(bench):
    good = codec.encode(bench.krc.msr)
    for data in (b"", b"\x00", good[:-1], good + b"\x00", good * 2, bytes(5000), bytes(codec.CMD_SIZE)):
        assert not _send_and_poll(bench, data)
    assert bench.link.stats.get(Counter.MALFORMED_SIZE) == 7
    assert bench.krc.try_receive(0.02) is None  # nothing is answered
    bench.cycle()  # and a valid one still is
    assert bench.link.stats.get(Counter.CYCLES) == 1


def test_wrong_id_or_packet_size_is_dropped_and_counted(bench):
    good = bytearray(codec.encode(bench.krc.msr))
    wrong_id = bytearray(good)
    struct.pack_into("<H", wrong_id, 6, codec.CMD_DATAGRAM_ID)
    wrong_size_field = bytearray(good)
    struct.pack_into("<H", wrong_size_field, 4, 915)
    assert not _send_and_poll(bench, bytes(wrong_id))
    assert not _send_and_poll(bench, bytes(wrong_size_field))
    assert bench.link.stats.get(Counter.MALFORMED_ID) == 2
    summary = bench.link.stats.summary()
    assert summary["dropped_datagrams"] == 2
    assert bench.krc.try_receive(0.02) is None


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # NaN/inf in random floats
def test_fuzzed_datagrams_never_crash_and_random_bodies_are_never_answered(bench):
    rng = np.random.default_rng(7)
    bench.link.set_mode(LinkMode.HOLD)
    header = struct.pack("<4H", 0, 0, codec.MSR_SIZE, codec.MSR_DATAGRAM_ID)
    for i in range(400):
        kind = i % 4
        if kind == 0:  # random length, random bytes
            data = rng.integers(0, 256, int(rng.integers(0, 1200)), dtype=np.uint8).tobytes()
        elif kind == 1:  # right size, random bytes
            data = rng.integers(0, 256, codec.MSR_SIZE, dtype=np.uint8).tobytes()
        else:  # valid header, random body: NaN poses, odd states, huge forces
            body = rng.integers(0, 256, codec.MSR_SIZE - 8, dtype=np.uint8).tobytes()
            data = struct.pack("<H", i) + header[2:] + body
        assert not _send_and_poll(bench, data)
    assert bench.krc.try_receive(0.02) is None
    s = bench.link.stats
    assert s.get(Counter.CYCLES) == 0
    assert s.get(Counter.MALFORMED_SIZE) + s.get(Counter.MALFORMED_ID) == 200
    assert s.get(Counter.IMPLAUSIBLE) == 200
    assert sum(s.summary()["implausible_by_reason"].values()) == 200
    assert s.get(Counter.IMPLAUSIBLE_HOLDS) == 1  # one run
    # after the storm a clean measurement is answered normally
    bench.krc.seq = 1000
    assert bench.cycle()["refl_seq"] == 1000


def test_implausible_measurements_from_the_controller_are_dropped_by_reason(bench):
    bench.link.set_mode(LinkMode.HOLD)
    good = bench.run(4)
    assert bench.link.commanding
    m = bench.krc.msr
    bench.krc.track = False
    cases = {
        "enum": lambda: m.__setitem__("quality", 7),
        "sample_time": lambda: m.__setitem__("desired_msr_sample_time", 0.5),
        "not_finite": lambda: m["msr_cart_pos"].__setitem__(3, np.nan),
        "rotation": lambda: m["msr_cart_pos"].__setitem__(0, 0.9),
        "joint_range": lambda: m["msr_jnt_pos"].__setitem__(1, 2.2),  # A2 beyond 120 deg
        "joint_motion": lambda: m["msr_jnt_pos"].__setitem__(4, m["msr_jnt_pos"][4] + 0.05),  # 2900 deg/s
        "pose_motion": lambda: m["msr_cart_pos"].__setitem__(11, m["msr_cart_pos"][11] + 0.05),  # 50 m/s
    }
    for reason, corrupt in cases.items():
        saved = m.copy()
        corrupt()
        bench.krc.send()
        assert not bench.link.poll(), reason
        m[...] = saved
    assert bench.krc.try_receive(0.02) is None  # none was answered
    assert bench.link.stats.summary()["implausible_by_reason"] == {r: 1 for r in cases}
    cmd = bench.cycle()  # the next good one is, and nothing moved
    np.testing.assert_array_equal(cmd["cart_pos"], good["cart_pos"])
    assert bench.link.stats.get(Counter.LOST_MEASUREMENTS) == len(cases)


def test_a_run_of_implausible_measurements_makes_teach_hold_on_the_commanded_pose(bench):
    bench.link.set_mode(LinkMode.HOLD)
    bench.run(4)
    bench.link.set_mode(LinkMode.TEACH)
    held = bench.run(3)["cart_pos"].copy()
    m = bench.krc.msr
    bench.krc.track = False
    for _ in range(12):  # the measured pose jumps about: never followed
        saved = m.copy()
        m["msr_cart_pos"][3] += 0.2
        bench.krc.send()
        assert not bench.link.poll()
        m[...] = saved
    assert bench.link.mode == LinkMode.HOLD
    assert "implausible" in bench.link.hold_reason and "faster than the arm" in bench.link.hold_reason
    assert bench.link.stats.get(Counter.IMPLAUSIBLE_HOLDS) == 1
    cmd = bench.cycle()
    np.testing.assert_allclose(cmd["cart_pos"], held, atol=1e-7)
    np.testing.assert_allclose(cmd["cart_stiffness"][:3], 2000)
