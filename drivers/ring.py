"""Single-writer shared-memory ring of fixed-size numpy records.

The real-time link process writes one record per cycle and never waits for a
reader; every reader keeps its own cursor and learns how many records it
lost when it fell more than a ring's length behind (nothing is dropped
silently). Layout of the shared block: a 64-byte header (u64 write count,
u64 capacity, u64 record size) followed by ``capacity`` records.

The writer stores the record first and the count after it; x86-64 keeps
stores in order, and a reader re-checks the count after copying so a slot
overwritten during the copy is reported as lost, never returned torn.
"""
from __future__ import annotations

import multiprocessing
from multiprocessing import resource_tracker, shared_memory

import numpy as np

_HEADER_BYTES = 64


class RingError(RuntimeError):
    pass


def _attach(name: str) -> shared_memory.SharedMemory:
    try:
        shm = shared_memory.SharedMemory(name=name, create=False)
    except FileNotFoundError:
        raise RingError(f"no shared-memory ring named {name}") from None
    # Python < 3.13 registers attached blocks with the resource tracker,
    # which would unlink the owner's block when this process exits. A
    # multiprocessing child shares its parent's tracker, where that entry is
    # the owner's own: leave it alone there.
    if multiprocessing.parent_process() is None:
        resource_tracker.unregister(shm._name, "shared_memory")
    return shm


class ShmRing:
    """One shared-memory ring; create it in the owner, attach elsewhere by name."""

    def __init__(self, dtype: np.dtype, capacity: int = 0, name: str | None = None, create: bool = False):
        self.dtype = np.dtype(dtype)
        if create:
            if capacity <= 0:
                raise RingError("ring capacity must be positive")
            size = _HEADER_BYTES + capacity * self.dtype.itemsize
            self._shm = shared_memory.SharedMemory(name=name, create=True, size=size)
            self._header = np.ndarray((3,), dtype=np.uint64, buffer=self._shm.buf)
            self._header[:] = (0, capacity, self.dtype.itemsize)
        else:
            if name is None:
                raise RingError("attaching a ring needs its name")
            self._shm = _attach(name)
            self._header = np.ndarray((3,), dtype=np.uint64, buffer=self._shm.buf)
            if int(self._header[2]) != self.dtype.itemsize:
                raise RingError(
                    f"ring {name} holds {int(self._header[2])}-byte records, this reader expects {self.dtype.itemsize}"
                )
        self._owner = create
        self.capacity = int(self._header[1])
        self.records = np.ndarray((self.capacity,), dtype=self.dtype, buffer=self._shm.buf, offset=_HEADER_BYTES)

    @property
    def name(self) -> str:
        return self._shm.name

    @property
    def write_count(self) -> int:
        """Records written since creation."""
        return int(self._header[0])

    def slot(self) -> np.ndarray:
        """The record the next commit() publishes; fill it in place."""
        return self.records[int(self._header[0]) % self.capacity]

    def commit(self) -> None:
        self._header[0] += 1

    def push(self, record) -> None:
        self.records[int(self._header[0]) % self.capacity] = record
        self._header[0] += 1

    def push_many(self, records: np.ndarray) -> None:
        for rec in records:
            self.push(rec)

    def reader(self, from_start: bool = False) -> "RingReader":
        return RingReader(self, 0 if from_start else self.write_count)

    def close(self) -> None:
        self.records = None
        self._header = None
        self._shm.close()
        if self._owner:
            self._shm.unlink()


class RingReader:
    """A cursor into a ring; read() returns copies of the records since the last call."""

    def __init__(self, ring: ShmRing, cursor: int):
        self._ring = ring
        self.cursor = cursor
        self.lost = 0

    def available(self) -> int:
        return self._ring.write_count - self.cursor

    def read(self, max_records: int | None = None) -> np.ndarray:
        ring = self._ring
        end = ring.write_count
        start = self.cursor
        if end - start > ring.capacity:
            self.lost += end - start - ring.capacity
            start = end - ring.capacity
        if max_records is not None:
            end = min(end, start + max_records)
        n = end - start
        out = np.empty(n, dtype=ring.dtype)
        if n:
            i0 = start % ring.capacity
            first = min(n, ring.capacity - i0)
            out[:first] = ring.records[i0 : i0 + first]
            out[first:] = ring.records[: n - first]
            # Slots the writer reused while we copied are lost, not torn.
            overwritten = ring.write_count - ring.capacity - start
            if overwritten > 0:
                skip = min(overwritten, n)
                self.lost += skip
                out = out[skip:]
        self.cursor = end
        return out
