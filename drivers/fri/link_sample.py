"""What each FRI cycle hands on (FriLink's base class): the F/T sensor's poll of the cycle and the
sample written into the sample ring after the answer has left. Per-cycle code: the sample is written
into the ring's preallocated slot in one structured assignment (two with an F/T sample).
"""
from __future__ import annotations

import numpy as np

from drivers.ati.errors import FtError, FtTimeoutError
from drivers.fri import codec
from drivers.fri.codec import MSR_DTYPE, NUM_JOINTS
from drivers.fri.stats import Counter
from drivers.types import CYCLE_SAMPLE_DTYPE, LinkMode

_KRC_TIME, _KRC_TIME_AT = codec.field_struct(MSR_DTYPE, "timestamp")
#: Lockstep: the F/T reply to a poll is awaited this long (wall clock); longer is a lockstep fault.
LOCKSTEP_FT_TIMEOUT_S = 5.0


class LinkSample:
    """The F/T and sample half of FriLink's cycle; uses FriLink's attributes (its ``__init__`` makes them)."""

    def _request_ft_lockstep(self) -> bool:
        """Lockstep: send this cycle's F/T poll; True (counted) when it could not be sent."""
        try:
            self._ft.begin_read()
        except (FtError, OSError):
            self.stats.count(Counter.FT_ERRORS)
            return True
        return False

    def _collect_ft_lockstep(self, arrival: float):
        """Lockstep: wait for the reply to this cycle's poll before answering, so the sample is the
        wrench of this cycle's measurement (the emulator moves on to the next measurement only once
        it has the answer); stamped with its arrival. A silent sensor is a lockstep fault."""
        try:
            sample = self._ft.finish_read(LOCKSTEP_FT_TIMEOUT_S)
        except FtTimeoutError:
            self.stats.count(Counter.FT_MISSING)
            self.lockstep_fault = (f"the F/T sensor did not answer a lockstep poll within "
                                   f"{LOCKSTEP_FT_TIMEOUT_S:g} s (cycle {self.cycle})")
            return None
        except (FtError, OSError):
            self.stats.count(Counter.FT_ERRORS)
            return None
        sample.t_host_s = arrival
        return sample

    def _poll_ft(self):
        """The F/T reply to last cycle's poll (or None), then the next poll.
        After the FRI answer, so the sensor never delays it."""
        try:
            sample = self._ft.collect()
            self._ft.request()
        except (FtError, OSError):
            self.stats.count(Counter.FT_ERRORS)
            return None
        if sample is None:
            self.stats.count(Counter.FT_MISSING)
        return sample

    def _init_sample_views(self) -> None:
        """Views of the sample ring made once: a cycle's sample is written in one or two
        structured assignments (one call per field costs several times more at 1 kHz)."""
        ring = self.sample_ring
        self._sample_cycle = ring.records.view(_SAMPLE_CYCLE_DTYPE) if ring is not None else None
        self._sample_ft = ring.records.view(_SAMPLE_FT_DTYPE) if ring is not None else None
        self._sample_cmd_jnt = np.zeros(NUM_JOINTS)
        self._sample_cmd_cart = np.zeros(12)

    def _publish(self, krc_seq: int, arrival: float, latency: float, flags: int, ft_sample=None) -> None:
        ring = self.sample_ring
        index = ring.write_count % ring.capacity
        m = self._msr
        np.add(self._m_cmd_jnt, self._m_cmd_jnt_off, out=self._sample_cmd_jnt)
        np.add(self._m_cmd_cart, self._m_cmd_cart_off, out=self._sample_cmd_cart)
        ex = self._execute
        executing = self.mode == LinkMode.EXECUTE
        # in _SAMPLE_CYCLE_FIELDS' order; u16 on the wire, u8 in the sample: out-of-range values saturate
        self._sample_cycle[index] = (
            self.cycle,
            arrival,
            _KRC_TIME.unpack_from(self._rx, _KRC_TIME_AT)[0],
            krc_seq,
            min(self.fri_state, 255),
            min(self.quality, 255),
            min(self.control, 255),
            self.mode,
            self.power,
            latency,
            flags,
            self._m_msr_jnt,
            self._sample_cmd_jnt,
            m["msr_jnt_trq"],
            m["est_ext_jnt_trq"],
            self._m_msr_cart,
            self._sample_cmd_cart,
            self._m_ext_ft,
            self._c_cart_pos,
            self._c_tcp_ft,
            self._c_stiff,
            ex.trajectory_id if executing else 0,
            ex.index if executing else 0,
            0 if ft_sample is None else 1,
            self._c_flags,
            self._c_damp,
        )
        if ft_sample is not None:
            self._sample_ft[index] = (ft_sample.saturated, ft_sample.status, ft_sample.counter, ft_sample.t_host_s,
                                      ft_sample.wrench)
        ring.commit()


def _sub_dtype(names: tuple[str, ...]) -> np.dtype:
    """The fields ``names`` of CYCLE_SAMPLE_DTYPE at their offsets (a view of the same records)."""
    fields = CYCLE_SAMPLE_DTYPE.fields
    return np.dtype({"names": list(names), "formats": [fields[n][0] for n in names],
                     "offsets": [fields[n][1] for n in names], "itemsize": CYCLE_SAMPLE_DTYPE.itemsize})


_SAMPLE_CYCLE_FIELDS = (
    "cycle", "t_host_s", "krc_time_s", "krc_seq", "fri_state", "quality", "control", "mode", "power",
    "answer_latency_s", "safety_flags", "msr_jnt_pos", "cmd_jnt_pos", "msr_jnt_trq", "est_ext_jnt_trq",
    "msr_cart_pos", "cmd_cart_pos", "est_ext_tcp_ft", "setpoint_cart_pos", "setpoint_tcp_ft",
    "setpoint_cart_stiffness", "trajectory_id", "trajectory_index", "ft_valid", "cmd_flags", "setpoint_cart_damping",
)
_SAMPLE_FT_FIELDS = ("ft_saturated", "ft_status", "ft_counter", "ft_t_host_s", "ft_wrench")
_SAMPLE_CYCLE_DTYPE = _sub_dtype(_SAMPLE_CYCLE_FIELDS)
_SAMPLE_FT_DTYPE = _sub_dtype(_SAMPLE_FT_FIELDS)
# every field of a sample is written by one of the two
assert set(_SAMPLE_CYCLE_FIELDS) | set(_SAMPLE_FT_FIELDS) == set(CYCLE_SAMPLE_DTYPE.names)
