"""Lab balance drivers: MT-SICS over a serial line, and plain continuous output (pyserial).

The names below are loaded on first use, so importing the MT-SICS codec
(``drivers.scale.mtsics``, as the emulated balance does) does not load the
serial driver.
"""
import importlib

__all__ = ["PROTOCOLS", "ContinuousScale", "MtSicsScale", "Reading", "Scale", "ScaleError", "ScaleOverload",
           "ScalePortError", "ScaleProtocolError", "ScaleRefused", "ScaleSettings", "ScaleTimeout", "ScaleUnstable",
           "open_scale"]


def __getattr__(name: str):
    if name not in __all__:
        raise AttributeError(f"module 'drivers.scale' has no attribute {name!r}")
    return getattr(importlib.import_module("drivers.scale.scale"), name)
