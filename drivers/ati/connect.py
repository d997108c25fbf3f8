"""Open the configured F/T sensor: one place that maps settings to a back end.

``FtConnection`` is picklable, so the link process can open the sensor
itself (the socket must belong to the process that polls it).
"""
from __future__ import annotations

from dataclasses import dataclass

from drivers.ati.bus import SOCKETCAND_DEFAULT_PORT, open_can_bus
from drivers.ati.errors import FtConfigError, FtError
from drivers.ati.mini45 import DEFAULT_CALIBRATION, MINI45_CALIBRATIONS
from drivers.ati.netcanoem import NetCanOemSensor
from drivers.ati.netft_can import NetFtCanSensor
from drivers.ati.netft_can_codec import NetFtCanLayout
from drivers.ati.rdt import RdtSensor
from drivers.ati.rdt_codec import RDT_PORT
from drivers.ati.sensor import FtSensor

PROTOCOLS = ("netcanoem", "netft-can", "rdt")


@dataclass(frozen=True)
class FtConnection:
    protocol: str = "netcanoem"
    interface: str = "socketcand"  # python-can interface for the CAN protocols
    channel: str = "can0"
    host: str = "127.0.0.1"
    port: int | None = None  # None: socketcand 29536 / RDT 49152
    base_id: int = 0x20
    bitrate: int = 1_000_000  # bit/s, for adapters that take one
    timeout_s: float = 0.5  # connect / probe timeout
    counts_per_force: float | None = None  # RDT / Net F/T CAN only (unconfirmed defaults)
    counts_per_torque: float | None = None
    calibration: str = DEFAULT_CALIBRATION  # the sensor's calibration: its rated range, for saturation

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise FtConfigError(f"unknown F/T protocol {self.protocol!r}: use one of {', '.join(PROTOCOLS)}")
        if self.calibration not in MINI45_CALIBRATIONS:
            raise FtConfigError(
                f"unknown sensor calibration {self.calibration!r}: use one of {', '.join(MINI45_CALIBRATIONS)}"
            )


def open_sensor(conn: FtConnection) -> FtSensor:
    """The sensor for ``conn``, not yet connected; raises FtError subclasses."""
    rated = MINI45_CALIBRATIONS[conn.calibration]
    if conn.protocol == "rdt":
        options = {
            k: v for k, v in (("counts_per_force", conn.counts_per_force), ("counts_per_torque", conn.counts_per_torque))
            if v is not None
        }
        return RdtSensor(conn.host, conn.port or RDT_PORT, connect_timeout_s=conn.timeout_s, rated_range=rated, **options)
    bus = open_can_bus(
        conn.interface, conn.channel, host=conn.host, port=conn.port or SOCKETCAND_DEFAULT_PORT,
        bitrate=conn.bitrate, probe_timeout_s=conn.timeout_s,
    )
    try:
        if conn.protocol == "netcanoem":
            return NetCanOemSensor(bus, conn.base_id, connect_timeout_s=conn.timeout_s, rated_range=rated)
        default = NetFtCanLayout()
        layout = NetFtCanLayout(
            counts_per_force=conn.counts_per_force or default.counts_per_force,
            counts_per_torque=conn.counts_per_torque or default.counts_per_torque,
        )
        return NetFtCanSensor(bus, conn.base_id, layout=layout, connect_timeout_s=conn.timeout_s, rated_range=rated)
    except FtError:
        bus.shutdown()
        raise
