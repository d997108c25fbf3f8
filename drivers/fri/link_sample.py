"""What each FRI cycle hands on (FriLink's base class): the F/T sensor's poll of the cycle and the
sample written into the sample ring after the answer has left. Per-cycle code: the sample is written
field by field into the ring's preallocated slot.
"""
from __future__ import annotations

import numpy as np

from drivers.ati.errors import FtError, FtTimeoutError
from drivers.fri import codec
from drivers.fri.codec import MSR_DTYPE
from drivers.fri.stats import Counter
from drivers.types import LinkMode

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

    def _publish(self, krc_seq: int, arrival: float, latency: float, flags: int, ft_sample=None) -> None:
        ring = self.sample_ring
        s = ring.slot()
        m = self._msr
        s["cycle"] = self.cycle
        s["t_host_s"] = arrival
        s["krc_time_s"] = _KRC_TIME.unpack_from(self._rx, _KRC_TIME_AT)[0]
        s["krc_seq"] = krc_seq
        # u16 on the wire, u8 in the sample: out-of-range values saturate
        s["fri_state"] = min(self.fri_state, 255)
        s["quality"] = min(self.quality, 255)
        s["control"] = min(self.control, 255)
        s["mode"] = self.mode
        s["power"] = self.power
        s["answer_latency_s"] = latency
        s["safety_flags"] = flags
        s["cmd_flags"] = self._c_flags
        s["msr_jnt_pos"] = m["msr_jnt_pos"]
        np.add(m["cmd_jnt_pos"], m["cmd_jnt_pos_fri_offset"], out=s["cmd_jnt_pos"])
        s["msr_jnt_trq"] = m["msr_jnt_trq"]
        s["est_ext_jnt_trq"] = m["est_ext_jnt_trq"]
        s["msr_cart_pos"] = self._m_msr_cart
        np.add(self._m_cmd_cart, self._m_cmd_cart_off, out=s["cmd_cart_pos"])
        s["est_ext_tcp_ft"] = self._m_ext_ft
        s["setpoint_cart_pos"] = self._c_cart_pos
        s["setpoint_tcp_ft"] = self._c_tcp_ft
        s["setpoint_cart_stiffness"] = self._c_stiff
        s["setpoint_cart_damping"] = self._c_damp
        ex = self._execute
        executing = self.mode == LinkMode.EXECUTE
        s["trajectory_id"] = ex.trajectory_id if executing else 0
        s["trajectory_index"] = ex.index if executing else 0
        if ft_sample is None:
            s["ft_valid"] = 0
        else:
            s["ft_valid"] = 1
            s["ft_saturated"] = ft_sample.saturated
            s["ft_status"] = ft_sample.status
            s["ft_counter"] = ft_sample.counter
            s["ft_t_host_s"] = ft_sample.t_host_s
            s["ft_wrench"] = ft_sample.wrench
        ring.commit()
