"""Shared-memory ring: order, overrun accounting, cross-process reading."""
import multiprocessing as mp

import numpy as np
import pytest

from drivers.ring import RingError, ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE


@pytest.fixture
def ring():
    r = ShmRing(CYCLE_SAMPLE_DTYPE, capacity=64, create=True)
    yield r
    r.close()


def _write(ring, first, count):
    for i in range(first, first + count):
        slot = ring.slot()
        slot["cycle"] = i
        slot["msr_jnt_pos"][:] = i
        ring.commit()


def test_reader_sees_every_record_in_order(ring):
    reader = ring.reader()
    _write(ring, 0, 50)
    got = reader.read()
    assert list(got["cycle"]) == list(range(50)) and reader.lost == 0
    _write(ring, 50, 30)  # wraps the 64-slot ring
    got = reader.read()
    assert list(got["cycle"]) == list(range(50, 80)) and reader.lost == 0


def test_overrun_is_counted_not_silent(ring):
    reader = ring.reader()
    _write(ring, 0, 200)
    got = reader.read()
    assert reader.lost == 200 - 64
    assert list(got["cycle"]) == list(range(136, 200))


def test_max_records_reads_in_batches(ring):
    reader = ring.reader()
    _write(ring, 0, 40)
    assert list(reader.read(max_records=25)["cycle"]) == list(range(25))
    assert list(reader.read()["cycle"]) == list(range(25, 40))


def _child_reads(name, queue):
    ring = ShmRing(CYCLE_SAMPLE_DTYPE, name=name)
    reader = ring.reader(from_start=True)
    got = reader.read()
    queue.put((got["cycle"].tolist(), float(got["msr_jnt_pos"][-1, 3])))
    ring.close()


def test_another_process_attaches_by_name(ring):
    _write(ring, 0, 10)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child_reads, args=(ring.name, queue))
    proc.start()
    cycles, last = queue.get(timeout=30)
    proc.join(timeout=10)
    assert cycles == list(range(10)) and last == 9.0


def test_attaching_with_the_wrong_record_type_is_refused(ring):
    with pytest.raises(RingError, match="byte records"):
        ShmRing(np.dtype([("x", "<f8")]), name=ring.name)


def test_attaching_a_missing_ring_is_refused():
    with pytest.raises(RingError, match="no shared-memory ring"):
        ShmRing(CYCLE_SAMPLE_DTYPE, name="no_such_ring_here")
