"""Shared machinery of the polled CAN back ends: a reply of two frames.

Both ATI CAN protocols answer one poll with two frames on fixed ids; this
class sends the prebuilt request frame, drains the bus without blocking,
pairs the two frames and counts everything that does not fit.
"""

from __future__ import annotations

import abc
import time

import can
import numpy as np

from drivers.ati.errors import FtConfigError, FtLinkError, FtProtocolError, FtTimeoutError
from drivers.ati.sensor import RAW_INT16_SATURATION, FtSensor, RequestTracker

# Upper bound of frames handled per _ingest call, so a flooded bus cannot
# stretch one 1 ms cycle without limit.
MAX_FRAMES_PER_INGEST = 256


def checked_base_id(check_base_id, base_id: int) -> int:
    """``base_id`` if the protocol codec's ``check_base_id`` accepts it; a bad id is
    a configuration mistake (FtConfigError), not a protocol fault."""
    try:
        check_base_id(base_id)
    except FtProtocolError as exc:
        raise FtConfigError(str(exc)) from None
    return base_id


class TwoFrameCanSensor(FtSensor):
    """Poll with one request frame, answer = a first and a second frame."""

    def __init__(
        self,
        bus: can.BusABC,
        request_id: int,
        request_data: bytes,
        first_id: int,
        first_length: int,
        second_id: int,
        second_length: int,
        reply_timeout_s: float,
        rated_range: np.ndarray | None,
        raw_saturation: float = RAW_INT16_SATURATION,
    ) -> None:
        super().__init__(rated_range, raw_saturation)
        self.bus = bus
        self._request = can.Message(arbitration_id=request_id, data=request_data, is_extended_id=False)
        self._first_id, self._first_length = first_id, first_length
        self._second_id, self._second_length = second_id, second_length
        self._tracker = RequestTracker(self.stats, reply_timeout_s)
        self._first: bytes | None = None
        self._closed = False

    # ---- decoding duties of the concrete protocol ----
    @abc.abstractmethod
    def _decode_pair(self, first: bytes, second: bytes) -> tuple[np.ndarray, int, int | None]:
        """(raw values (6,), status, device sample number or None)."""

    # ---- poll pair ----
    def request(self) -> None:
        self._require_scaler()
        self._send(self._request)
        self._tracker.sent(time.monotonic())

    def _ingest(self, timeout_s: float) -> None:
        msg = self._recv(timeout_s)
        handled = 0
        while msg is not None:
            self._on_frame(msg)
            handled += 1
            if handled >= MAX_FRAMES_PER_INGEST:
                break
            msg = self._recv(0.0)
        self._tracker.expire(time.monotonic())

    def _on_frame(self, msg: can.Message) -> None:
        stats = self.stats
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            stats.foreign += 1
            return
        can_id = msg.arbitration_id
        data = msg.data
        if can_id == self._first_id and len(data) == self._first_length:
            if self._first is not None:
                stats.incomplete += 1
            self._first = bytes(data)
        elif can_id == self._second_id and len(data) == self._second_length:
            first, self._first = self._first, None
            if first is None:
                stats.incomplete += 1
                return
            now = time.monotonic()
            latency = self._tracker.answered(now)
            try:
                raw, status, device_counter = self._decode_pair(first, bytes(data))
            except Exception:  # noqa: BLE001 - a bad reply must never stop the cycle
                stats.malformed += 1
                return
            counter = device_counter if device_counter is not None else stats.samples + 1
            self._publish(raw, status, counter, now, latency)
        elif can_id in (self._first_id, self._second_id) and len(data) != self._request_length_on(can_id):
            stats.malformed += 1
        else:
            stats.foreign += 1

    def _request_length_on(self, can_id: int) -> int:
        # A frame on a reply id with the request's length is another host's
        # poll (NETCANOEM polls and answers on the same id), not a bad reply.
        return len(self._request.data) if can_id == self._request.arbitration_id else -1

    # ---- configuration queries (connect time, blocking) ----
    def _query(self, can_id: int, data: bytes, replies: list[tuple[int, int]], timeout_s: float, what: str) -> list[bytes]:
        """Send one frame and wait for frames (id, length) in `replies`."""
        self._send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        found: dict[tuple[int, int], bytes] = {}
        deadline = time.monotonic() + timeout_s
        while len(found) < len(replies):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise FtTimeoutError(f"{self.describe()}: no answer to {what} within {timeout_s} s")
            msg = self._recv(remaining)
            if msg is None or msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
                continue
            key = (msg.arbitration_id, len(msg.data))
            if key in replies:
                found[key] = bytes(msg.data)
        return [found[key] for key in replies]

    # ---- transport ----
    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            self.stats.bus_errors += 1
            raise FtLinkError(f"{self.describe()}: sending on the CAN bus failed: {exc}") from exc

    def _recv(self, timeout_s: float) -> can.Message | None:
        try:
            return self.bus.recv(timeout_s)
        except (can.CanError, OSError) as exc:
            self.stats.bus_errors += 1
            raise FtLinkError(f"{self.describe()}: receiving from the CAN bus failed: {exc}") from exc

    def close(self) -> None:
        """Shut the bus down (the sensor owns the bus it was given)."""
        if not self._closed:
            self._closed = True
            self.bus.shutdown()
