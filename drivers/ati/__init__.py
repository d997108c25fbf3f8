"""ATI force/torque sensor drivers: NETCANOEM and Net F/T over CAN, Net F/T RDT over UDP.

Wrenches are [fx, fy, fz] N and [tx, ty, tz] Nm in the sensor frame, stamped
with the host monotonic clock (see drivers.ati.sensor). The names below are
loaded on first use, so importing a codec (as the emulator does) does not
load the sensor back ends.
"""

import importlib

_EXPORTS = {
    "open_can_bus": "drivers.ati.bus",
    "FtConfigError": "drivers.ati.errors",
    "FtError": "drivers.ati.errors",
    "FtLinkError": "drivers.ati.errors",
    "FtProtocolError": "drivers.ati.errors",
    "FtTimeoutError": "drivers.ati.errors",
    "NetCanOemSensor": "drivers.ati.netcanoem",
    "NetFtCanSensor": "drivers.ati.netft_can",
    "RdtSensor": "drivers.ati.rdt",
    "DeviceInfo": "drivers.ati.sensor",
    "FtSample": "drivers.ati.sensor",
    "FtSensor": "drivers.ati.sensor",
    "PollStats": "drivers.ati.sensor",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'drivers.ati' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
