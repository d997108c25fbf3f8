"""Mettler Toledo MT-SICS: the command set of lab balances (HARDWARE.md section 5).

ASCII lines closed by CR LF. Commands used here (level 0 unless noted):

    S    stable net weight     -> "S S <value> <unit>", or "S I" / "S +" / "S -"
    SI   weight immediately    -> "S S ..." (stable) or "S D ..." (dynamic)
    Z    zero                  -> "Z A" done, "Z I" not now, "Z +" / "Z -" out of the zero range
    T    tare (level 1)        -> "T S <value> <unit>" (the tare weight), or "T I" / "T +" / "T -"
    @    reset (cancel)        -> "I4 A \"<serial number>\""

and for any command the general errors "ES" (syntax), "ET" (transmission),
"EL" (logical). ``parse_reply`` turns one received line into a typed reply;
``encode_command`` one command into bytes. Both sides (the scale driver and
the emulated balance) use them.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

TERMINATOR = b"\r\n"
COMMANDS = ("S", "SI", "Z", "T", "@")
WEIGHT_UNITS_G = {"g": 1.0, "mg": 1e-3, "kg": 1e3}  # what a weight reply may carry, in grams
GENERAL_ERRORS = {"ES": "syntax error: the balance did not recognise the command",
                  "ET": "transmission error: the balance received a corrupted command",
                  "EL": "logical error: the command is not allowed now or its parameter is invalid"}
# (command, status) of the non-weight replies and what they mean
STATUS_MEANINGS = {
    ("S", "I"): "not executable now (busy, or no stable weight within the balance's timeout)",
    ("S", "+"): "overload: the load is above the balance's weighing range",
    ("S", "-"): "underload: the load is below the balance's weighing range (the pan lifted off?)",
    ("Z", "A"): "zeroed",
    ("Z", "I"): "zero not executable now (busy, or the weight is not stable)",
    ("Z", "+"): "zero refused: the load is above the zeroing range (tare instead)",
    ("Z", "-"): "zero refused: the load is below the zeroing range",
    ("T", "I"): "tare not executable now (busy, or the weight is not stable)",
    ("T", "+"): "tare refused: the load is above the taring range",
    ("T", "-"): "tare refused: the load is below the taring range",
}
MAX_LINE_BYTES = 128  # a reply longer than this is not MT-SICS

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)$")


class MtSicsError(ValueError):
    """A line that is not a valid MT-SICS reply, or a command that cannot be encoded."""


@dataclass(frozen=True)
class WeightReply:
    """``S S``/``S D`` (commands S, SI) or ``T S`` (tare): a weight with its unit.

    stable: S (stable) versus D (dynamic); value: as sent, in ``unit``.
    """

    command: str
    stable: bool
    value: float
    unit: str

    @property
    def grams(self) -> float:
        return self.value * WEIGHT_UNITS_G[self.unit]


@dataclass(frozen=True)
class StatusReply:
    """A reply without a value: ``Z A``, ``Z I``, ``S I``, ``S +``, ``T -``, ... (see STATUS_MEANINGS)."""

    command: str
    status: str

    @property
    def meaning(self) -> str:
        return STATUS_MEANINGS.get((self.command, self.status), f"status {self.status}")


@dataclass(frozen=True)
class ErrorReply:
    """A general error: ``ES``, ``ET`` or ``EL``."""

    code: str

    @property
    def meaning(self) -> str:
        return GENERAL_ERRORS[self.code]


@dataclass(frozen=True)
class ResetReply:
    """``I4 A "<serial number>"``: the answer to ``@``."""

    serial_number: str


Reply = WeightReply | StatusReply | ErrorReply | ResetReply


def encode_command(command: str) -> bytes:
    """The bytes of one command (upper case, CR LF)."""
    if command not in COMMANDS:
        raise MtSicsError(f"unknown MT-SICS command {command!r} (this driver sends {', '.join(COMMANDS)})")
    return command.encode("ascii") + TERMINATOR


def format_weight(command: str, stable: bool, value: float, unit: str = "g", decimals: int = 2) -> bytes:
    """A weight reply line as a balance sends it: the value right-aligned in a 10-character field."""
    if command not in ("S", "SI", "T"):
        raise MtSicsError(f"a weight reply answers S, SI or T, not {command!r}")
    if unit not in WEIGHT_UNITS_G or not math.isfinite(value):
        raise MtSicsError(f"cannot format {value!r} {unit!r} as a weight")
    head = "T" if command == "T" else "S"
    status = "S" if stable or command == "T" else "D"
    return f"{head} {status} {value:10.{decimals}f} {unit}".encode("ascii") + TERMINATOR


def format_status(command: str, status: str) -> bytes:
    head = {"SI": "S"}.get(command, command)
    if (head, status) not in STATUS_MEANINGS:
        raise MtSicsError(f"no MT-SICS reply {head} {status}")
    return f"{head} {status}".encode("ascii") + TERMINATOR


def format_error(code: str) -> bytes:
    if code not in GENERAL_ERRORS:
        raise MtSicsError(f"no MT-SICS error {code!r}")
    return code.encode("ascii") + TERMINATOR


def format_reset(serial_number: str) -> bytes:
    return f'I4 A "{serial_number}"'.encode("ascii") + TERMINATOR


def parse_reply(line: bytes | str) -> Reply:
    """One reply line (with or without CR LF) as a typed reply; MtSicsError when it is none.

    Weight replies are "<S|T> <S|D> <value> <unit>" with any run of spaces
    between the fields (balances right-align the value). Units other than
    g, mg and kg are refused: the caller cannot weigh chips in them.
    """
    if isinstance(line, bytes):
        if len(line) > MAX_LINE_BYTES:
            raise MtSicsError(f"reply of {len(line)} bytes is too long for MT-SICS")
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            raise MtSicsError(f"reply {line!r} is not ASCII") from None
    else:
        text = line
    text = text.rstrip("\r\n")
    if "\r" in text or "\n" in text:
        raise MtSicsError(f"reply {text!r} holds more than one line")
    fields = text.split()
    if not fields:
        raise MtSicsError("empty reply")
    head = fields[0]
    if len(fields) == 1 and head in GENERAL_ERRORS:
        return ErrorReply(head)
    if head == "I4":
        match = re.fullmatch(r'I4 +A +"([^"]*)"', text.strip())
        if match is None:
            raise MtSicsError(f"malformed reset reply {text!r}")
        return ResetReply(match.group(1))
    if head not in ("S", "Z", "T") or len(fields) < 2:
        raise MtSicsError(f"not an MT-SICS reply: {text!r}")
    status = fields[1]
    if len(fields) == 2:
        if (head, status) not in STATUS_MEANINGS:
            raise MtSicsError(f"unknown MT-SICS status reply {text!r}")
        return StatusReply(head, status)
    if head == "Z" or len(fields) != 4:
        raise MtSicsError(f"malformed MT-SICS reply {text!r}")
    value_text, unit = fields[2], fields[3]
    if (head, status) not in (("S", "S"), ("S", "D"), ("T", "S")):
        raise MtSicsError(f"unknown MT-SICS weight reply {text!r}")
    if not _NUMBER.match(value_text):
        raise MtSicsError(f"weight {value_text!r} in {text!r} is not a number")
    if unit not in WEIGHT_UNITS_G:
        raise MtSicsError(f"the balance sends weights in {unit!r}: set it to g or mg")
    return WeightReply("T" if head == "T" else "S", status == "S", float(value_text), unit)
