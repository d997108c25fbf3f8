"""NETCANOEM board over any python-can bus (HARDWARE.md 2a)."""

from __future__ import annotations

import can
import numpy as np

from drivers.ati import netcanoem_codec as codec
from drivers.ati.can_poller import TwoFrameCanSensor, checked_base_id
from drivers.ati.errors import FtProtocolError
from drivers.ati.sensor import RAW_INT16_SATURATION, DeviceInfo, WrenchScaler


class NetCanOemSensor(TwoFrameCanSensor):
    """ATI NETCANOEM board polled over a python-can bus.

    connect() reads serial, firmware, the 6x6 calibration matrix, counts per
    unit and unit codes (optionally selecting the active calibration first).
    Wrenches are converted from the board's units to N and Nm. Saturation:
    a raw gauge at or beyond ``gauge_saturation`` counts, or (when
    ``rated_range`` (6,) N/Nm is given) an untared axis beyond it.

    reply_timeout_s: a poll not answered within it counts as lost (replies
    are matched to polls oldest first; the board has no sequence number).
    A reply that comes after the next poll was sent counts as late.
    """

    protocol = "netcanoem"

    def __init__(
        self,
        bus: can.BusABC,
        base_id: int = 0x20,
        *,
        reply_timeout_s: float = 0.05,
        connect_timeout_s: float = 0.5,
        gauge_saturation: float = RAW_INT16_SATURATION,
        rated_range: np.ndarray | None = None,
        active_calibration: int | None = None,
    ) -> None:
        self.base_id = checked_base_id(codec.check_base_id, base_id)
        self._connect_timeout_s = connect_timeout_s
        self._active_calibration = active_calibration
        super().__init__(
            bus,
            request_id=codec.frame_id(base_id, codec.OP_READ_GAUGES),
            request_data=b"",
            first_id=codec.frame_id(base_id, 0),
            first_length=codec.GAUGES_FIRST_LENGTH,
            second_id=codec.frame_id(base_id, 1),
            second_length=codec.GAUGES_SECOND_LENGTH,
            reply_timeout_s=reply_timeout_s,
            rated_range=rated_range,
            raw_saturation=gauge_saturation,
        )

    def describe(self) -> str:
        return f"NETCANOEM board at base id 0x{self.base_id:02X} ({self.bus.channel_info})"

    def connect(self) -> DeviceInfo:
        t = self._connect_timeout_s
        fid = lambda op: codec.frame_id(self.base_id, op)  # noqa: E731
        if self._active_calibration is not None:
            payload = codec.request_set_calibration(self._active_calibration)
            (echo,) = self._query(fid(codec.OP_SET_CALIBRATION), payload,
                                  [(fid(codec.OP_SET_CALIBRATION), 1)], t, "set active calibration")
            if echo != payload:
                raise FtProtocolError(f"{self.describe()}: calibration select echoed {echo.hex()}, sent {payload.hex()}")
        (serial,) = self._query(fid(codec.OP_SERIAL), b"", [(fid(codec.OP_SERIAL), codec.SERIAL_LENGTH)], t, "serial number")
        (firmware,) = self._query(fid(codec.OP_FIRMWARE), b"", [(fid(codec.OP_FIRMWARE), codec.FIRMWARE_LENGTH)], t, "firmware version")
        matrix = np.zeros((6, 6))
        row_replies = [(fid(op), codec.CALIBRATION_PART_LENGTH) for op in (2, 3, 4)]
        for row in range(6):
            parts = self._query(fid(codec.OP_CALIBRATION_ROW), codec.request_calibration_row(row),
                                row_replies, t, f"calibration row {row}")
            matrix[row] = [v for part in parts for v in codec.decode_calibration_part(part)]
        (counts,) = self._query(fid(codec.OP_COUNTS_PER_UNIT), b"",
                                [(fid(codec.OP_COUNTS_PER_UNIT), codec.COUNTS_PER_UNIT_LENGTH)], t, "counts per unit")
        (units,) = self._query(fid(codec.OP_UNIT_CODES), b"",
                               [(fid(codec.OP_UNIT_CODES), codec.UNIT_CODES_LENGTH)], t, "unit codes")
        counts_per_force, counts_per_torque = codec.decode_counts_per_unit(counts)
        force_code, torque_code = codec.decode_unit_codes(units)
        if force_code not in codec.FORCE_UNITS or torque_code not in codec.TORQUE_UNITS:
            raise FtProtocolError(f"{self.describe()}: unknown unit codes force={force_code} torque={torque_code}")
        force_name, force_factor = codec.FORCE_UNITS[force_code]
        torque_name, torque_factor = codec.TORQUE_UNITS[torque_code]
        if counts_per_force == 0 or counts_per_torque == 0 or not np.all(np.isfinite(matrix)):
            raise FtProtocolError(f"{self.describe()}: invalid calibration (counts per unit "
                                  f"{counts_per_force}/{counts_per_torque}, matrix finite: {np.all(np.isfinite(matrix))})")
        major, minor, build = codec.decode_firmware(firmware)
        self._scaler = WrenchScaler(matrix, counts_per_force, counts_per_torque, force_factor, torque_factor)
        self.info = DeviceInfo(
            protocol=self.protocol,
            serial=codec.decode_serial(serial),
            firmware=f"{major}.{minor}.{build}",
            calibration_matrix=matrix,
            counts_per_force=float(counts_per_force),
            counts_per_torque=float(counts_per_torque),
            force_unit=force_name,
            torque_unit=torque_name,
            active_calibration=self._active_calibration,
        )
        return self.info

    def _decode_pair(self, first: bytes, second: bytes) -> tuple[np.ndarray, int, None]:
        status, sg0, sg2, sg4 = codec.decode_gauges_first(first)
        sg1, sg3, sg5 = codec.decode_gauges_second(second)
        return np.array((sg0, sg1, sg2, sg3, sg4, sg5), dtype=float), status, None

    def read_diagnostic_adc(self, channel: int, timeout_s: float | None = None) -> int:
        """One diagnostic ADC value (raw u16) of the given channel (blocking)."""
        fid = codec.frame_id(self.base_id, codec.OP_DIAGNOSTIC_ADC)
        (data,) = self._query(fid, codec.request_diagnostic_adc(channel), [(fid, codec.DIAGNOSTIC_ADC_LENGTH)],
                              timeout_s or self._connect_timeout_s, f"diagnostic ADC channel {channel}")
        return codec.decode_diagnostic_adc(data)
