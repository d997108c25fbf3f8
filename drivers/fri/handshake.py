"""The start/stop handshake over FRI's KRL data fields.

FRI itself only moves $FRI_FRM_* (remote -> KRL) and $FRI_TO_* (KRL ->
remote); how a remote asks the KRL program to call friStart/friStop is each
lab's convention. This is ours, every index and value configurable so it can
match an existing KRL program (KRL index n is C index n - 1):

- ``$FRI_FRM_INT[1]`` (command ``krl_int[0]``): 1 = please friStart (enter
  CMD), 2 = please friStop (back to MON), 0 = no request.
- ``$FRI_FRM_INT[2]`` (command ``krl_int[1]``): the control strategy the
  remote wants (10 joint position, 20 Cartesian impedance, 30 joint
  impedance); the KRL program applies it only in MON.
- ``$FRI_TO_BOOL[1]`` (measurement ``krl_bool`` bit 0): the KRL program's
  acknowledgement: set while it has granted CMD.

The matching KRL program is in the README ("Real KRC").
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KrlHandshake:
    request_index: int = 0
    start_value: int = 1
    stop_value: int = 2
    strategy_index: int = 1
    ack_bit: int = 0

    def __post_init__(self) -> None:
        for name in ("request_index", "strategy_index"):
            value = getattr(self, name)
            if not 0 <= value < 16:
                raise ValueError(f"handshake {name} must be a KRL int index 0..15, got {value}")
        if not 0 <= self.ack_bit < 16:
            raise ValueError(f"handshake ack_bit must be 0..15, got {self.ack_bit}")
        if self.start_value == self.stop_value:
            raise ValueError("handshake start_value and stop_value must differ")

    def request_start(self, cmd) -> None:
        cmd["krl_int"][self.request_index] = self.start_value

    def request_stop(self, cmd) -> None:
        cmd["krl_int"][self.request_index] = self.stop_value

    def clear_request(self, cmd) -> None:
        cmd["krl_int"][self.request_index] = 0

    def set_strategy(self, cmd, strategy: int) -> None:
        cmd["krl_int"][self.strategy_index] = int(strategy)

    def requested(self, cmd) -> int:
        """What the remote asks for: start_value, stop_value or 0."""
        return int(cmd["krl_int"][self.request_index])

    def requested_strategy(self, cmd) -> int:
        return int(cmd["krl_int"][self.strategy_index])

    def acknowledged(self, msr) -> bool:
        return bool(int(msr["krl_bool"]) >> self.ack_bit & 1)

    def set_ack(self, msr, granted: bool) -> None:
        bits = int(msr["krl_bool"])
        mask = 1 << self.ack_bit
        msr["krl_bool"] = (bits | mask) if granted else (bits & ~mask)
