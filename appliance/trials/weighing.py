"""Weighing one stroke's chips on the lab balance (drivers/scale).

The operator puts the empty tray on the pan; the balance is zeroed with it;
the operator tips the chips in; the appliance waits until the load has
arrived (the display leaves zero) and takes the next stable reading. Each
wait has a timeout, and every refusal (:class:`ChipWeighingError`) says what
the balance answered and what to do; the session then asks the operator to
type the weight instead.
"""
from __future__ import annotations

import time
from typing import Callable

from appliance.errors import UserError
from drivers.scale import ScaleError, ScaleSettings, open_scale

# The display must leave zero by this much before the chips count as tipped in (g):
# a few digits of a 0.001 g balance, far below one stroke's chips.
LOAD_ARRIVED_G = 0.005
_POLL_S = 0.1


class ChipWeighingError(UserError):
    """The balance gave no usable reading of the chips; the message says why and what to do."""


class ChipScale:
    """The lab balance of ``config`` ([scale] of appliance.toml: port, baud, protocol, timeouts)."""

    def __init__(self, scale, stable_timeout_s: float = 10.0, load_timeout_s: float = 60.0):
        self.scale = scale
        self.stable_timeout_s = float(stable_timeout_s)
        self.load_timeout_s = float(load_timeout_s)

    @classmethod
    def open(cls, scale_config) -> "ChipScale":
        """Open the balance; UserError naming the port when it is missing or busy."""
        settings = ScaleSettings(port=scale_config.port, baud=scale_config.baud, protocol=scale_config.protocol)
        try:
            return cls(open_scale(settings), scale_config.stable_timeout_s, scale_config.load_timeout_s)
        except ScaleError as exc:
            raise UserError(str(exc)) from None

    def close(self) -> None:
        self.scale.close()

    def weigh(self, say: Callable[[str], None] = lambda message: None) -> float:
        """Zero the empty tray, wait for the chips, return their stable weight (g)."""
        try:
            say("weighing: zeroing the balance with the empty tray on it")
            self.scale.zero(self.stable_timeout_s)
            say(f"weighing: tip the chips into the tray (waiting up to {self.load_timeout_s:g} s)")
            deadline = time.monotonic() + self.load_timeout_s
            while abs(self.scale.read().grams) < LOAD_ARRIVED_G:
                if time.monotonic() > deadline:
                    raise ChipWeighingError(f"no chips on the balance within {self.load_timeout_s:g} s of zeroing "
                                            "(the display stayed at 0): tip them into the tray, or type the weight")
                time.sleep(_POLL_S)
            grams = self.scale.stable_grams(self.stable_timeout_s)
        except ScaleError as exc:
            raise ChipWeighingError(f"the balance gave no reading: {exc}") from None
        say(f"weighing: {grams:.3f} g")
        return grams
