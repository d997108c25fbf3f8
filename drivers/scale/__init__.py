"""Lab balance drivers: MT-SICS over a serial line, and plain continuous output (pyserial)."""
from drivers.scale.scale import (PROTOCOLS, ContinuousScale, MtSicsScale, Reading, Scale, ScaleError, ScaleOverload,
                                 ScalePortError, ScaleProtocolError, ScaleRefused, ScaleSettings, ScaleTimeout,
                                 ScaleUnstable, open_scale)

__all__ = ["PROTOCOLS", "ContinuousScale", "MtSicsScale", "Reading", "Scale", "ScaleError", "ScaleOverload",
           "ScalePortError", "ScaleProtocolError", "ScaleRefused", "ScaleSettings", "ScaleTimeout", "ScaleUnstable",
           "open_scale"]
