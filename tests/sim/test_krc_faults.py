"""Seeded fault injection on one datagram path."""
import pytest

from sim.faults import REORDER_MAX_HOLD_S, FaultConfig, FaultConfigError, FaultyPath


def pass_through(path, packets, t=0.0, dt=0.001):
    out = []
    for i, p in enumerate(packets):
        path.submit(p, t + i * dt)
        path.release(t + i * dt, out.append)
    path.release(t + len(packets) * dt + 1.0, out.append)
    return out


PACKETS = [bytes([i]) for i in range(8)]


def test_no_faults_delivers_everything_in_order():
    path = FaultyPath()
    assert not path.active
    assert pass_through(path, PACKETS) == PACKETS


def test_loss_is_seeded_and_near_its_rate():
    packets = [i.to_bytes(2, "little") for i in range(10_000)]
    a = pass_through(FaultyPath(FaultConfig(loss_pct=10, seed=5)), packets)
    b = pass_through(FaultyPath(FaultConfig(loss_pct=10, seed=5)), packets)
    c = pass_through(FaultyPath(FaultConfig(loss_pct=10, seed=6)), packets)
    assert a == b and a != c
    assert 8_800 <= len(a) <= 9_200  # 10 % +- 4 sigma of a binomial(10000, 0.1)
    assert a == sorted(a, key=lambda p: int.from_bytes(p, "little"))


def test_total_loss_drops_all():
    path = FaultyPath(FaultConfig(loss_pct=100))
    assert pass_through(path, PACKETS) == []
    assert path.counters.dropped == len(PACKETS)


def test_delay_holds_until_due():
    path = FaultyPath(FaultConfig(delay_ms=5))
    out = []
    path.submit(b"a", 1.0)
    assert path.release(1.0049, out.append) == 0 and out == []
    assert path.next_release_s() == pytest.approx(1.005)
    assert path.release(1.0051, out.append) == 1 and out == [b"a"]


def test_duplicate_sends_twice():
    path = FaultyPath(FaultConfig(duplicate_pct=100))
    assert pass_through(path, PACKETS[:3]) == [b"\x00", b"\x00", b"\x01", b"\x01", b"\x02", b"\x02"]


def test_reorder_swaps_neighbours():
    path = FaultyPath(FaultConfig(reorder_pct=100))
    out = pass_through(path, PACKETS[:4])
    assert out == [PACKETS[1], PACKETS[0], PACKETS[3], PACKETS[2]]


def test_held_datagram_goes_out_after_the_hold_limit():
    path = FaultyPath(FaultConfig(reorder_pct=100))
    out = []
    path.submit(b"x", 0.0)
    path.release(0.0, out.append)
    assert out == []
    path.release(REORDER_MAX_HOLD_S + 1e-6, out.append)
    assert out == [b"x"]


def test_configure_restarts_the_seeded_stream():
    path = FaultyPath(FaultConfig(loss_pct=50, seed=1))
    first = pass_through(path, PACKETS * 4)
    path.configure(FaultConfig(loss_pct=50, seed=1))
    assert pass_through(path, PACKETS * 4) == first


def test_bad_settings_raise_clear_errors():
    with pytest.raises(FaultConfigError, match="loss_pct"):
        FaultConfig(loss_pct=120)
    with pytest.raises(FaultConfigError, match="delay_ms"):
        FaultConfig(delay_ms=-1)
    with pytest.raises(FaultConfigError, match="unknown fault setting"):
        FaultConfig.from_dict({"lost_pct": 3})
    assert FaultConfig.from_dict({"loss_pct": "2.5", "seed": 3}) == FaultConfig(loss_pct=2.5, seed=3)
