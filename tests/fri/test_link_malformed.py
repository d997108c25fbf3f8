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
def test_fuzzed_datagrams_never_crash_and_valid_headers_are_answered(bench):
    rng = np.random.default_rng(7)
    bench.link.set_mode(LinkMode.HOLD)
    header = struct.pack("<4H", 0, 0, codec.MSR_SIZE, codec.MSR_DATAGRAM_ID)
    answered = 0
    for i in range(400):
        kind = i % 4
        if kind == 0:  # random length, random bytes
            data = rng.integers(0, 256, int(rng.integers(0, 1200)), dtype=np.uint8).tobytes()
        elif kind == 1:  # right size, random bytes
            data = rng.integers(0, 256, codec.MSR_SIZE, dtype=np.uint8).tobytes()
        else:  # valid header, random body: NaN poses, odd states, huge forces
            body = rng.integers(0, 256, codec.MSR_SIZE - 8, dtype=np.uint8).tobytes()
            data = struct.pack("<H", i) + header[2:] + body
        if _send_and_poll(bench, data):
            answered += 1
            cmd = bench.krc.receive()
            assert cmd["refl_seq"] == i
    assert answered == 200
    s = bench.link.stats
    assert s.get(Counter.CYCLES) == 200
    assert s.get(Counter.MALFORMED_SIZE) + s.get(Counter.MALFORMED_ID) == 200
    # after the storm a clean measurement is answered normally
    bench.krc.seq = 1000
    assert bench.cycle()["refl_seq"] == 1000


def test_nonfinite_measured_pose_never_reaches_the_command(bench):
    bench.link.set_mode(LinkMode.HOLD)
    good = bench.run(4)
    bench.krc.track = False
    bench.krc.msr["msr_cart_pos"][3] = np.nan
    cmd = bench.cycle()
    np.testing.assert_array_equal(cmd["cart_pos"], good["cart_pos"])
