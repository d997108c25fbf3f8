"""Net F/T box over UDP, Raw Data Transfer (HARDWARE.md 2c)."""

from __future__ import annotations

import math
import select
import socket
import time

import numpy as np

from drivers.ati import rdt_codec as codec
from drivers.ati.errors import FtConfigError, FtLinkError, FtProtocolError, FtTimeoutError
from drivers.ati.sensor import DeviceInfo, FtSensor, WrenchScaler

# Upper bound of datagrams drained per _ingest call (a 7 kHz box read at 1 kHz
# leaves ~7 per cycle; the bound keeps one cycle short after a stall).
MAX_DATAGRAMS_PER_INGEST = 512
_SEQUENCE_MOD = 1 << 32


class RdtSensor(FtSensor):
    """Net F/T RDT stream: the box streams, the host keeps the newest record.

    counts_per_force / counts_per_torque: counts per N and per Nm from the
    box's configuration (TCP 49151 or its XML page; not read here, so pass
    them). ``buffered`` starts the buffered mode (several records per
    datagram). ``request()`` does nothing while streaming: records arrive
    on their own; ``collect()`` drains the socket and returns the newest.
    Missing records are counted from rdt_sequence gaps (stats.gaps).
    """

    protocol = "rdt"

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = codec.RDT_PORT,
        *,
        counts_per_force: float = 1_000_000.0,
        counts_per_torque: float = 1_000_000.0,
        buffered: bool = False,
        connect_timeout_s: float = 0.5,
        rated_range: np.ndarray | None = None,
        receive_buffer_bytes: int = 1 << 20,
    ) -> None:
        if counts_per_force <= 0 or counts_per_torque <= 0:
            raise FtConfigError(f"counts per unit must be positive, got {counts_per_force} / {counts_per_torque}")
        super().__init__(rated_range, raw_saturation=math.inf)
        self.host, self.port = host, port
        self.buffered = buffered
        self._counts = (counts_per_force, counts_per_torque)
        self._connect_timeout_s = connect_timeout_s
        self._receive_buffer_bytes = receive_buffer_bytes
        self._sock: socket.socket | None = None
        self._last_sequence: int | None = None
        self._buffer = bytearray(65536)
        self.streaming = False

    def describe(self) -> str:
        return f"Net F/T RDT at {self.host}:{self.port}"

    # ---- connection ----
    def connect(self) -> DeviceInfo:
        if self._sock is None:
            try:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._receive_buffer_bytes)
                sock.connect((self.host, self.port))
                sock.setblocking(False)
            except OSError as exc:
                raise FtLinkError(f"{self.describe()}: cannot open the UDP socket: {exc}") from exc
            self._sock = sock
        self._scaler = WrenchScaler(np.eye(6), *self._counts)
        self.start()
        if self.poll(self._connect_timeout_s) is None:
            raise FtTimeoutError(f"{self.describe()}: no RDT record within {self._connect_timeout_s} s")
        self.info = DeviceInfo(
            protocol=self.protocol, serial="unknown", firmware="unknown", calibration_matrix=None,
            counts_per_force=self._counts[0], counts_per_torque=self._counts[1],
            force_unit="N", torque_unit="N·m",
        )
        return self.info

    def start(self, sample_count: int = 0) -> None:
        """Start streaming (sample_count 0 = until stop())."""
        command = codec.CMD_START_BUFFERED if self.buffered else codec.CMD_START_REALTIME
        self._command(command, sample_count)
        self.streaming = True

    def stop(self) -> None:
        self._command(codec.CMD_STOP)
        self.streaming = False

    def device_bias(self) -> None:
        """The box's software bias: it zeroes itself with the current load."""
        self._command(codec.CMD_SET_SOFTWARE_BIAS)

    def reset_threshold_latch(self) -> None:
        self._command(codec.CMD_RESET_THRESHOLD_LATCH)

    def request(self) -> None:
        """Nothing to send while streaming (records arrive on their own)."""
        self._require_scaler()

    def close(self) -> None:
        if self._sock is not None:
            try:
                if self.streaming:
                    self.stop()
            except FtLinkError:
                pass
            self._sock.close()
            self._sock = None

    # ---- receiving ----
    def _ingest(self, timeout_s: float) -> None:
        sock = self._require_socket()
        if timeout_s > 0:
            readable, _, _ = select.select([sock], [], [], timeout_s)
            if not readable:
                return
        newest: codec.RdtRecord | None = None
        buffer = self._buffer
        for _ in range(MAX_DATAGRAMS_PER_INGEST):
            try:
                size = sock.recv_into(buffer)
            except BlockingIOError:
                break
            except ConnectionRefusedError:
                self.stats.bus_errors += 1  # ICMP port unreachable: nobody at the box address yet
                break
            except OSError as exc:
                self.stats.bus_errors += 1
                raise FtLinkError(f"{self.describe()}: receiving failed: {exc}") from exc
            try:
                record, count = codec.decode_newest(memoryview(buffer)[:size])
            except FtProtocolError:
                self.stats.malformed += 1
                continue
            self._count_gaps(record.rdt_sequence, count)
            if newest is not None:
                self.stats.superseded += 1
            self.stats.superseded += count - 1
            newest = record
        if newest is not None:
            raw = np.array(newest.counts, dtype=float)
            self._publish(raw, newest.status, newest.ft_sequence, time.monotonic(), math.nan)

    def _count_gaps(self, last_sequence: int, records_in_datagram: int) -> None:
        previous = self._last_sequence
        if previous is not None:
            advance = (last_sequence - previous) % _SEQUENCE_MOD
            if 0 < advance < _SEQUENCE_MOD // 2:
                self.stats.gaps += max(advance - records_in_datagram, 0)
        self._last_sequence = last_sequence

    # ---- transport ----
    def _command(self, command: int, sample_count: int = 0) -> None:
        sock = self._require_socket()
        try:
            sock.send(codec.encode_request(command, sample_count))
        except OSError as exc:
            self.stats.bus_errors += 1
            raise FtLinkError(f"{self.describe()}: sending command 0x{command:04X} failed: {exc}") from exc

    def _require_socket(self) -> socket.socket:
        if self._sock is None:
            raise FtLinkError(f"{self.describe()}: not connected (call connect())")
        return self._sock
