"""Reading the fields of FRI command records cheaply, for the emulated arm's control laws.

A command is a numpy structured record (drivers.fri.codec's CMD_DTYPE), a
mapping, or an object with attributes; ``command_field`` reads any of them,
``RecordFields`` reads a record's float32 fields from its bytes and says
which changed since the last record.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.arm_scene import ArmPhysicsError


def command_field(cmd, name: str, size: int) -> np.ndarray:
    """Field ``name`` of a command record, mapping or attribute object, checked to ``size``."""
    try:
        if isinstance(cmd, (np.ndarray, np.void, Mapping)):
            value = cmd[name]
        else:
            value = getattr(cmd, name)
    except (KeyError, ValueError, IndexError, AttributeError):
        raise ArmPhysicsError(f"command has no field {name!r}") from None
    arr = np.asarray(value)
    if arr.shape != (size,):
        raise ArmPhysicsError(f"command field {name!r} must have {size} values, got shape {arr.shape}")
    return arr


class RecordFields:
    """Reads a few float fields of 0-d structured records (FRI commands) from their bytes.

    ``changed(cmd)`` answers per field whether its bytes differ from the last
    record seen, with the new float32 values, or None when ``cmd`` is not a
    record with those fields as little-endian float32 (read it with command_field
    then). Slicing the record's bytes costs far less than indexing numpy
    fields, and an unchanged field (gains held for a whole trajectory,
    every physics step of a multi-step FRI cycle) needs no work at all.
    """

    def __init__(self, fields: tuple[tuple[str, int], ...]) -> None:
        self._fields = fields
        self._dtype: np.dtype | None = None
        self._spans: tuple[tuple[int, int], ...] | None = None
        self._raw = b""
        self._parts: list[bytes | None] = [None] * len(fields)

    def forget(self) -> None:
        """Treat every field as changed at the next read."""
        self._raw = b""
        self._parts = [None] * len(self._fields)

    def changed(self, cmd) -> list[np.ndarray | None] | None:
        if not (isinstance(cmd, np.void) or (isinstance(cmd, np.ndarray) and cmd.shape == ())):
            return None
        if cmd.dtype is not self._dtype:
            self._dtype, self._spans = cmd.dtype, self._float32_spans(cmd.dtype)
            self.forget()
        spans = self._spans
        if spans is None:
            return None
        raw = cmd.tobytes()
        if raw == self._raw:
            return [None] * len(spans)
        self._raw = raw
        out: list[np.ndarray | None] = []
        for i, (start, stop) in enumerate(spans):
            part = raw[start:stop]
            if part == self._parts[i]:
                out.append(None)
            else:
                self._parts[i] = part
                out.append(np.frombuffer(part, dtype="<f4"))
        return out

    def _float32_spans(self, dtype: np.dtype) -> tuple[tuple[int, int], ...] | None:
        fields = dtype.fields or {}
        spans = []
        for name, size in self._fields:
            if name not in fields:
                return None
            sub, offset = fields[name][:2]
            if sub.base != np.dtype("<f4") or sub.shape != (size,):
                return None
            spans.append((offset, offset + 4 * size))
        return tuple(spans)


CART_FIELDS = (("cart_pos", 12), ("cart_stiffness", 6), ("cart_damping", 6), ("add_tcp_ft", 6))
JNT_IMP_FIELDS = (("jnt_pos", 7), ("add_jnt_trq", 7), ("jnt_stiffness", 7), ("jnt_damping", 7))
POSITION_FIELDS = (("jnt_pos", 7),)
