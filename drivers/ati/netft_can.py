"""Net F/T box over CAN, short request (HARDWARE.md 2b; partly unconfirmed)."""

from __future__ import annotations

import can
import numpy as np

from drivers.ati import netft_can_codec as codec
from drivers.ati.can_poller import TwoFrameCanSensor, checked_base_id
from drivers.ati.sensor import RAW_INT16_SATURATION, DeviceInfo, WrenchScaler


class NetFtCanSensor(TwoFrameCanSensor):
    """Net F/T box polled with the short request.

    The unconfirmed wire details (reply ids, status/sample layout, the
    int16 counts per N / Nm) come from ``layout``; serial and firmware are not
    available over this protocol. ``device_bias()`` sends the box's bias
    command; ``tare()`` is the host-side alternative.
    """

    protocol = "netft-can"

    def __init__(
        self,
        bus: can.BusABC,
        base_id: int,
        *,
        layout: codec.NetFtCanLayout = codec.NetFtCanLayout(),
        reply_timeout_s: float = 0.05,
        connect_timeout_s: float = 0.5,
        raw_saturation: float = RAW_INT16_SATURATION,
        rated_range: np.ndarray | None = None,
    ) -> None:
        self.base_id = checked_base_id(codec.check_base_id, base_id)
        self.layout = layout
        self._connect_timeout_s = connect_timeout_s
        super().__init__(
            bus,
            request_id=base_id,
            request_data=codec.request_short(layout),
            first_id=base_id + layout.force_frame_offset,
            first_length=codec.FRAME_LENGTH,
            second_id=base_id + layout.torque_frame_offset,
            second_length=codec.FRAME_LENGTH,
            reply_timeout_s=reply_timeout_s,
            rated_range=rated_range,
            raw_saturation=raw_saturation,
        )

    def describe(self) -> str:
        return f"Net F/T CAN box at base id 0x{self.base_id:03X} ({self.bus.channel_info})"

    def connect(self) -> DeviceInfo:
        first_id, second_id = self.base_id + self.layout.force_frame_offset, self.base_id + self.layout.torque_frame_offset
        self._query(self.base_id, codec.request_short(self.layout),
                    [(first_id, codec.FRAME_LENGTH), (second_id, codec.FRAME_LENGTH)],
                    self._connect_timeout_s, "short request")
        identity = np.eye(6)
        self._scaler = WrenchScaler(identity, self.layout.counts_per_force, self.layout.counts_per_torque)
        self.info = DeviceInfo(
            protocol=self.protocol,
            serial="unknown",
            firmware="unknown",
            calibration_matrix=None,
            counts_per_force=self.layout.counts_per_force,
            counts_per_torque=self.layout.counts_per_torque,
            force_unit="N",
            torque_unit="N·m",
        )
        return self.info

    def device_bias(self) -> None:
        """Ask the box to zero itself with the current load (no reply expected)."""
        self._send(can.Message(arbitration_id=self.base_id, data=codec.request_bias(self.layout), is_extended_id=False))

    def _decode_pair(self, first: bytes, second: bytes) -> tuple[np.ndarray, int, int]:
        force = codec.decode_force_frame(first)
        torque = codec.decode_torque_frame(second)
        raw = np.array(codec.merge_short(force, torque), dtype=float)
        return raw, torque[2], torque[3]
