"""A lab balance on a serial line (pyserial): MT-SICS commands or plain continuous output.

    scale = open_scale(ScaleSettings(port="/dev/ttyUSB0"))   # 9600 8N1, MT-SICS
    scale.zero()                       # empty tray on the pan
    grams = scale.stable_grams(10.0)   # after the chips are in

Every failure is a :class:`ScaleError` subclass whose message says what the
balance answered and what to do: the port missing or busy
(:class:`ScalePortError`), no answer (:class:`ScaleTimeout`), no stable
weight in time (:class:`ScaleUnstable`), over/underload
(:class:`ScaleOverload`), a command the balance refused
(:class:`ScaleRefused`), a line that is not a reply
(:class:`ScaleProtocolError`). Weights are grams.
"""
from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

from drivers.scale.continuous import ContinuousFormatError, parse_line
from drivers.scale.mtsics import (MAX_LINE_BYTES, ErrorReply, MtSicsError, ResetReply, StatusReply,
                                  WeightReply, encode_command, parse_reply)

PROTOCOLS = ("mt-sics", "continuous")
_POLL_S = 0.05  # pyserial read timeout: how often a waiting read looks at its deadline
_RETRY_S = 0.2  # pause before asking again after "not executable now"


class ScaleError(Exception):
    """The balance could not give what was asked; the message says why and what to do."""


class ScalePortError(ScaleError):
    """The serial port is missing, busy or not permitted."""


class ScaleTimeout(ScaleError):
    """No (complete) reply within the time allowed."""


class ScaleUnstable(ScaleError):
    """No stable weight within the time allowed."""


class ScaleOverload(ScaleError):
    """The load is beyond the weighing range (``over`` True) or below it."""

    def __init__(self, message: str, over: bool):
        super().__init__(message)
        self.over = over


class ScaleRefused(ScaleError):
    """The balance refused a command (ES, ET, EL, or "not executable" for too long)."""


class ScaleProtocolError(ScaleError):
    """The balance sent something that is not a reply of its protocol."""


@dataclass(frozen=True)
class ScaleSettings:
    """How the balance is connected: port (device path, or any pyserial URL such as
    socket://host:port), line settings, protocol, and the reply timeout (s)."""

    port: str
    baud: int = 9600
    protocol: str = "mt-sics"
    bytesize: int = 8
    parity: str = "N"
    stopbits: float = 1
    reply_timeout_s: float = 2.0
    # continuous output: stable when the readings of this window (s) stay within the band (g)
    stable_window_s: float = 1.0
    stable_band_g: float = 0.02

    def problems(self) -> list[str]:
        found = []
        if not self.port:
            found.append("no port given")
        if self.protocol not in PROTOCOLS:
            found.append(f"protocol must be one of {', '.join(PROTOCOLS)}, got {self.protocol!r}")
        if self.baud not in (300, 600, 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200):
            found.append(f"baud must be a standard rate (300..115200), got {self.baud}")
        for name in ("reply_timeout_s", "stable_window_s", "stable_band_g"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                found.append(f"{name} must be a positive number, got {value!r}")
        return found


@dataclass(frozen=True)
class Reading:
    grams: float
    stable: bool


class Scale(ABC):
    """A connected balance."""

    def __init__(self, port, settings: ScaleSettings):
        self.port = port
        self.settings = settings

    @abstractmethod
    def zero(self, timeout_s: float = 10.0) -> None:
        """Zero (or tare) what lies on the pan now; waits for the balance to settle."""

    @abstractmethod
    def read(self) -> Reading:
        """The weight now, stable or not."""

    @abstractmethod
    def stable_grams(self, timeout_s: float) -> float:
        """The next stable weight (g); ScaleUnstable when none comes within ``timeout_s``."""

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> "Scale":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read_line(self, deadline: float) -> bytes | None:
        """One line ending in LF before ``deadline`` (None at the deadline)."""
        buffer = bytearray()
        while True:
            chunk = self.port.read_until(b"\n", MAX_LINE_BYTES + 2 - len(buffer))
            buffer += chunk
            if buffer.endswith(b"\n"):
                return bytes(buffer)
            if len(buffer) > MAX_LINE_BYTES:
                raise ScaleProtocolError(f"the balance on {self.settings.port} sent {len(buffer)} bytes without "
                                         "a line end: check the baud rate and the protocol setting")
            if time.monotonic() >= deadline:
                return None


class MtSicsScale(Scale):
    """A balance answering MT-SICS commands (S, SI, Z, T, @)."""

    def ask(self, command: str, timeout_s: float | None = None):
        """Send one command and return its parsed reply (general errors included)."""
        timeout = self.settings.reply_timeout_s if timeout_s is None else timeout_s
        self.port.reset_input_buffer()  # stale lines (an earlier reply that came late) are not this reply
        self.port.write(encode_command(command))
        self.port.flush()
        deadline = time.monotonic() + timeout
        while True:
            line = self._read_line(deadline)
            if line is None:
                raise ScaleTimeout(f"the balance on {self.settings.port} did not answer {command} within "
                                   f"{timeout:g} s: is it on, set to MT-SICS at {self.settings.baud} baud, "
                                   "and the cable in?")
            if not line.strip():
                continue
            try:
                return parse_reply(line)
            except MtSicsError as exc:
                raise ScaleProtocolError(f"the balance on {self.settings.port} answered {command} with {line!r}: "
                                         f"{exc}") from None

    def reset(self) -> str:
        """Cancel what the balance is doing; returns its serial number."""
        reply = self.ask("@")
        if not isinstance(reply, ResetReply):
            raise self._unexpected("@", reply)
        return reply.serial_number

    def zero(self, timeout_s: float = 10.0) -> None:
        """Z; a load beyond the zeroing range (a heavy tray) is tared with T instead."""
        deadline = time.monotonic() + timeout_s
        command = "Z"
        while True:
            reply = self.ask(command, max(self.settings.reply_timeout_s, deadline - time.monotonic()))
            if isinstance(reply, StatusReply) and reply.status == "A":
                return
            if isinstance(reply, WeightReply) and command == "T":
                return
            if isinstance(reply, StatusReply) and reply.status == "+" and command == "Z":
                command = "T"
                continue
            if isinstance(reply, StatusReply) and reply.status == "I" and time.monotonic() + _RETRY_S < deadline:
                time.sleep(_RETRY_S)
                continue
            if isinstance(reply, StatusReply) and reply.status == "I":
                raise ScaleUnstable(f"the balance could not {'zero' if command == 'Z' else 'tare'} within "
                                    f"{timeout_s:g} s ({reply.meaning}): keep the pan still, away from draughts")
            raise self._unexpected(command, reply)

    def read(self) -> Reading:
        reply = self.ask("SI")
        if isinstance(reply, WeightReply):
            return Reading(reply.grams, reply.stable)
        raise self._unexpected("SI", reply)

    def stable_grams(self, timeout_s: float) -> float:
        """S, asked again while the balance answers "S I" (its own stability timeout is
        often shorter than ours), until ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            reply = self.ask("S", max(self.settings.reply_timeout_s, remaining))
            if isinstance(reply, WeightReply):
                if not reply.stable:
                    raise ScaleProtocolError(f"the balance answered S with a dynamic weight ({reply})")
                return reply.grams
            if isinstance(reply, StatusReply) and reply.status == "I":
                if time.monotonic() + _RETRY_S < deadline:
                    time.sleep(_RETRY_S)
                    continue
                raise ScaleUnstable(f"no stable weight within {timeout_s:g} s: the reading keeps moving "
                                    "(draught, vibration, or the tray touching something)")
            raise self._unexpected("S", reply)

    def _unexpected(self, command: str, reply) -> ScaleError:
        if isinstance(reply, StatusReply) and reply.command == "S" and reply.status in "+-":
            over = reply.status == "+"
            return ScaleOverload(f"the balance reports {reply.meaning}: "
                                 + ("take the load off" if over else "put the pan and the tray back"), over)
        if isinstance(reply, ErrorReply):
            return ScaleRefused(f"the balance answered {command} with {reply.code}: {reply.meaning}")
        if isinstance(reply, StatusReply):
            return ScaleRefused(f"the balance answered {command} with {reply.command} {reply.status}: {reply.meaning}")
        return ScaleProtocolError(f"the balance answered {command} with an unexpected {reply}")


class ContinuousScale(Scale):
    """A balance that streams its display. Zero is kept on the host (the balance takes no
    commands); a reading is stable when the balance marks it so, or, without marks, when
    every reading of ``stable_window_s`` lies within ``stable_band_g``."""

    def __init__(self, port, settings: ScaleSettings):
        super().__init__(port, settings)
        self.offset_g = 0.0
        self._recent: deque[tuple[float, float]] = deque()

    def _next(self, deadline: float):
        line = self._read_line(deadline)
        if line is None:
            raise ScaleTimeout(f"no reading from the balance on {self.settings.port} within "
                               f"{self.settings.reply_timeout_s:g} s: is it set to continuous output at "
                               f"{self.settings.baud} baud?")
        try:
            reading = parse_line(line)
        except ContinuousFormatError as exc:
            raise ScaleProtocolError(f"the balance on {self.settings.port} sent {line!r}: {exc}") from None
        if reading.overload:
            raise ScaleOverload("the balance reports an overload: take the load off", True)
        return reading

    def _stable_gross(self, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        self.port.reset_input_buffer()
        self._recent.clear()
        while True:
            reading = self._next(min(deadline, time.monotonic() + self.settings.reply_timeout_s))
            now = time.monotonic()
            if reading.marked_stable is True:
                return reading.grams
            if reading.marked_stable is None:
                self._recent.append((now, reading.grams))
                while self._recent and self._recent[0][0] < now - self.settings.stable_window_s:
                    self._recent.popleft()
                values = [g for _, g in self._recent]
                spans_window = now - self._recent[0][0] >= 0.9 * self.settings.stable_window_s
                if spans_window and max(values) - min(values) <= self.settings.stable_band_g:
                    return sum(values) / len(values)
            else:
                self._recent.clear()
            if now >= deadline:
                raise ScaleUnstable(f"no stable weight within {timeout_s:g} s: the reading keeps moving "
                                    "(draught, vibration, or the tray touching something)")

    def zero(self, timeout_s: float = 10.0) -> None:
        self.offset_g = self._stable_gross(timeout_s)

    def read(self) -> Reading:
        self.port.reset_input_buffer()
        reading = self._next(time.monotonic() + self.settings.reply_timeout_s)
        return Reading(reading.grams - self.offset_g, bool(reading.marked_stable))

    def stable_grams(self, timeout_s: float) -> float:
        return self._stable_gross(timeout_s) - self.offset_g


def open_scale(settings: ScaleSettings) -> Scale:
    """Open the balance's port; ScalePortError when it is missing, busy or not permitted."""
    problems = settings.problems()
    if problems:
        raise ScaleError("scale settings: " + "; ".join(problems))
    import serial  # pyserial

    try:
        port = serial.serial_for_url(settings.port, baudrate=settings.baud, bytesize=settings.bytesize,
                                     parity=settings.parity, stopbits=settings.stopbits, timeout=_POLL_S,
                                     write_timeout=settings.reply_timeout_s)
    except (serial.SerialException, ValueError, OSError) as exc:
        raise ScalePortError(f"cannot open the scale's port {settings.port}: {exc} (is the balance plugged in, "
                             "and may this user open the port? on Linux: the dialout group)") from None
    kind = MtSicsScale if settings.protocol == "mt-sics" else ContinuousScale
    return kind(port, settings)


__all__ = ["PROTOCOLS", "ContinuousScale", "MtSicsScale", "Reading", "Scale", "ScaleError", "ScaleOverload",
           "ScalePortError", "ScaleProtocolError", "ScaleRefused", "ScaleSettings", "ScaleTimeout", "ScaleUnstable",
           "open_scale"]
