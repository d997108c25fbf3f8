"""The emulated lab balance on a serial line: an MT-SICS balance behind a pseudo-terminal.

:class:`BalancePan` is what lies on the pan and what the display shows: the
tray, the chips in it, the zero reference, a first-order settling after
every change of load (the display is "dynamic" until it has settled), noise
and the resolution; overload above the capacity. It also plays the lab
operator around it: when a stroke's chips are ready (``collect``) the
operator empties the tray (back on the pan, empty), and once the balance has
been zeroed with the empty tray, tips the new chips in (``tip_delay_s``
later). A stroke that planed nothing leaves nothing to tip in.

:class:`MtSicsBalance` serves the MT-SICS commands S, SI, Z, T and @
(drivers/scale/mtsics.py formats the replies) on the master side of a
pseudo-terminal; a client opens ``device_path`` as it would /dev/ttyUSB0. S
and Z wait for a stable display up to ``stability_timeout_s``, as a balance
does, and then answer "S I" / "Z I". Runs in a thread of its own.
"""
from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from typing import Callable

import numpy as np

from drivers.scale.mtsics import format_error, format_reset, format_status, format_weight

SERIAL_NUMBER = "EMU-0000001"


class BalancePan:
    """Load, display and the operator's hands of the emulated balance (grams, seconds).

    clock: the time source (time.monotonic); every method is thread-safe.
    """

    def __init__(self, tray_g: float = 12.5, capacity_g: float = 220.0, resolution_g: float = 0.001,
                 noise_g: float = 0.0005, settle_tau_s: float = 0.12, settle_s: float = 0.5,
                 zero_range_g: float = 44.0, tip_delay_s: float = 0.4, seed: int = 0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.tray_g = float(tray_g)
        self.capacity_g = float(capacity_g)
        self.resolution_g = float(resolution_g)
        self.noise_g = float(noise_g)
        self.settle_tau_s = float(settle_tau_s)
        self.settle_s = float(settle_s)
        self.zero_range_g = float(zero_range_g)
        self.tip_delay_s = float(tip_delay_s)
        self.clock = clock
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._power_on_zero_g = 0.0  # the empty pan at power-on
        self._zero_g = 0.0
        self._load_g = self.tray_g  # the tray sits on the pan
        self._previous_g = self._load_g
        self._changed_at = -math.inf
        self._pending_chips_g: float | None = None
        self._tip_at: float | None = None
        self.chips_tipped = 0

    # --- the operator ---------------------------------------------------------------
    def collect(self, chips_g: float) -> None:
        """A stroke's chips are ready: the tray is emptied (and put back); they wait to be tipped in."""
        with self._lock:
            self._advance()
            self._set_load(self.tray_g)
            self._pending_chips_g = max(0.0, float(chips_g))
            self._tip_at = None

    def place(self, grams: float) -> None:
        """Put ``grams`` more on the pan (a test's hand, or an overload)."""
        with self._lock:
            self._advance()
            self._set_load(self._load_g + float(grams))

    # --- the balance ----------------------------------------------------------------
    def display(self) -> tuple[float, bool]:
        """(net grams on the display, stable) now."""
        with self._lock:
            return self._display()

    def gross_g(self) -> float:
        with self._lock:
            self._advance()
            return self._shown_gross()

    def zero(self) -> str:
        """Z: "A" done, "I" not stable, "+"/"-" outside the zeroing range."""
        with self._lock:
            _, stable = self._display()
            if not stable:
                return "I"
            gross = self._shown_gross()
            if gross - self._power_on_zero_g > self.zero_range_g:
                return "+"
            if gross - self._power_on_zero_g < -self.zero_range_g:
                return "-"
            self._zero_g = gross
            self._after_zero()
            return "A"

    def tare(self) -> tuple[str, float]:
        """T: ("S", tare weight g) or ("I", 0) when not stable, ("+", 0) beyond the capacity."""
        with self._lock:
            _, stable = self._display()
            if not stable:
                return "I", 0.0
            gross = self._shown_gross()
            if gross > self.capacity_g:
                return "+", 0.0
            self._zero_g = gross
            self._after_zero()
            return "S", gross - self._power_on_zero_g

    # --- internals (lock held) ----------------------------------------------------------
    def _set_load(self, grams: float) -> None:
        self._previous_g = self._shown_gross()
        self._load_g = grams
        self._changed_at = self.clock()

    def _after_zero(self) -> None:
        if self._pending_chips_g is not None and self._pending_chips_g > 0.0:
            self._tip_at = self.clock() + self.tip_delay_s

    def _advance(self) -> None:
        if self._tip_at is not None and self.clock() >= self._tip_at:
            chips = self._pending_chips_g
            self._pending_chips_g = None
            self._tip_at = None
            self.chips_tipped += 1
            self._set_load(self._load_g + chips)

    def _shown_gross(self) -> float:
        age = self.clock() - self._changed_at
        return self._load_g + (self._previous_g - self._load_g) * math.exp(-age / self.settle_tau_s)

    def _display(self) -> tuple[float, bool]:
        self._advance()
        age = self.clock() - self._changed_at
        settling = abs(self._shown_gross() - self._load_g)
        stable = age >= self.settle_s and settling < 0.5 * self.resolution_g
        noise = self.noise_g * (1.0 if stable else 20.0) * float(self._rng.standard_normal())
        net = self._shown_gross() - self._zero_g + noise
        return round(net / self.resolution_g) * self.resolution_g, stable

    @property
    def decimals(self) -> int:
        return max(0, -math.floor(math.log10(self.resolution_g) + 1e-9))

    @property
    def overloaded(self) -> bool:
        with self._lock:
            return self._load_g > self.capacity_g

    @property
    def underloaded(self) -> bool:
        with self._lock:
            return self._load_g < self._power_on_zero_g - self.zero_range_g


class MtSicsBalance:
    """MT-SICS on a pseudo-terminal for ``pan``; ``start()`` opens it, ``device_path`` names it."""

    def __init__(self, pan: BalancePan, stability_timeout_s: float = 3.0) -> None:
        self.pan = pan
        self.stability_timeout_s = float(stability_timeout_s)
        self._master, self._slave = os.openpty()
        # Raw line discipline: no echo, no CR/LF translation, before any client opens it.
        tty.setraw(self._slave)
        self.device_path = os.ttyname(self._slave)
        self.commands = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="mt-sics-balance", daemon=True)

    def start(self) -> "MtSicsBalance":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def reply(self, command: str) -> bytes:
        """The reply line to one command line (without its CR LF)."""
        pan = self.pan
        self.commands += 1
        if command == "@":
            return format_reset(SERIAL_NUMBER)
        if command in ("S", "SI"):
            if pan.overloaded:
                return format_status("S", "+")
            if pan.underloaded:
                return format_status("S", "-")
            grams, stable = pan.display()
            if command == "S" and not stable:
                grams, stable = self._wait_stable()
                if not stable:
                    return format_status("S", "I")
            return format_weight(command, stable, grams, "g", pan.decimals)
        if command == "Z":
            status = pan.zero()
            if status == "I" and self._wait_stable()[1]:
                status = pan.zero()
            return format_status("Z", status)
        if command == "T":
            status, grams = pan.tare()
            if status == "I" and self._wait_stable()[1]:
                status, grams = pan.tare()
            return format_weight("T", True, grams, "g", pan.decimals) if status == "S" else format_status("T", status)
        return format_error("ES")

    def _wait_stable(self) -> tuple[float, bool]:
        deadline = time.monotonic() + self.stability_timeout_s
        while True:
            grams, stable = self.pan.display()
            if stable or time.monotonic() >= deadline or self._stop.is_set():
                return grams, stable
            time.sleep(0.02)

    def _serve(self) -> None:
        buffer = bytearray()
        while not self._stop.is_set():
            readable, _, _ = select.select([self._master], [], [], 0.1)
            if not readable:
                continue
            try:
                chunk = os.read(self._master, 256)
            except OSError:
                return
            buffer += chunk
            while b"\n" in buffer:
                line, _, rest = bytes(buffer).partition(b"\n")
                buffer = bytearray(rest)
                text = line.rstrip(b"\r").decode("ascii", errors="replace").strip()
                if not text:
                    continue
                answer = self.reply(text) if text.isascii() and len(text) <= 32 else format_error("ET")
                try:
                    os.write(self._master, answer)
                except OSError:
                    return
            if len(buffer) > 256:  # no line end in sight: a transmission error
                buffer.clear()
                os.write(self._master, format_error("ET"))
