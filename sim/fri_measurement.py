"""The FRI robot-data fields the emulated arm measures, staged and written into a measurement.

ArmPhysics.fill_measurement computes every value into one float64 staging
buffer (``MeasurementStaging.views``, FRI's own order); ``write`` copies it
into a 0-d structured record with one call per run of consecutive float32
fields (two for the FRI measurement), or into any other mutable mapping
field by field.
"""
from __future__ import annotations

import numpy as np

from sim.kinematics import JOINT_COUNT

#: The FRI robot-data fields fill_measurement writes, in the order of its
#: float64 staging buffer (FRI's own order), with their sizes.
MEASUREMENT_FIELDS = (
    ("msr_jnt_pos", 7),
    ("msr_cart_pos", 12),
    ("msr_jnt_trq", 7),
    ("est_ext_jnt_trq", 7),
    ("est_ext_tcp_ft", 6),
    ("jacobian", 42),
    ("mass_matrix", 49),
    ("gravity", 7),
)


def record_runs(dtype: np.dtype) -> list[tuple[int, int, int]] | None:
    """(first staging index, end staging index, byte offset) of each run of MEASUREMENT_FIELDS
    that lies in ``dtype`` as consecutive float32 values in staging order; None if a field is
    missing or not float32 of its size."""
    fields = dtype.fields or {}
    runs: list[list[int]] = []
    index = 0
    for name, size in MEASUREMENT_FIELDS:
        if name not in fields:
            return None
        sub, offset = fields[name][:2]
        if sub.base != np.dtype("<f4") or sub.shape != (size,):
            return None
        if runs and runs[-1][2] + 4 * (index - runs[-1][0]) == offset:  # continues the last run
            runs[-1][1] = index + size
        else:
            runs.append([index, index + size, offset])
        index += size
    return [tuple(run) for run in runs]


class MeasurementStaging:
    """The staging buffer, views of each field (``views[name]``, and the frame's,
    Jacobian's and mass matrix's shapes), and the copy into the target record."""

    def __init__(self) -> None:
        n = JOINT_COUNT
        self.values = np.zeros(sum(size for _, size in MEASUREMENT_FIELDS))
        self.views: dict[str, np.ndarray] = {}
        index = 0
        for name, size in MEASUREMENT_FIELDS:
            self.views[name] = self.values[index : index + size]
            index += size
        cart = self.views["msr_cart_pos"].reshape(3, 4)
        self.cart_rot, self.cart_p = cart[:, :3], cart[:, 3]
        self.jacobian = self.views["jacobian"].reshape(6, n)
        self.mass = self.views["mass_matrix"].reshape(n, n)
        self._target = None  # the last measurement record and how to write into it
        self._runs: list[tuple[np.ndarray, np.ndarray]] | None = []

    def write(self, msr) -> None:
        """Copy the staged values into ``msr`` (a structured record or mutable mapping)."""
        if msr is not self._target:
            self._target = msr
            self._runs = []
            runs = record_runs(msr.dtype) if isinstance(msr, np.ndarray) and msr.shape == () else None
            for first, end, offset in runs or ():
                view = np.ndarray((end - first,), dtype="<f4", buffer=msr, offset=offset)
                self._runs.append((view, self.values[first:end]))
            if runs is None:
                self._runs = None
        if self._runs is None:
            for name, values in self.views.items():
                msr[name] = values.copy()  # a mapping would keep a view of the buffer
            return
        for view, values in self._runs:
            np.copyto(view, values)
