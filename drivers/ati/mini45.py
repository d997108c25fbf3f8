"""The ATI Mini45 transducer's calibrations (HARDWARE.md 3): facts the sensor
back ends and the emulated devices share.

A calibration is named by ATI's SI code and fixes the rated range: Fx, Fy,
Fz in newtons, Tx, Ty, Tz in newton-metres. Loads beyond it count as
saturated.
"""
import numpy as np

MINI45_SI_145_5_RANGE = np.array([145.0, 145.0, 290.0, 5.0, 5.0, 5.0])
MINI45_SI_580_20_RANGE = np.array([580.0, 580.0, 1160.0, 20.0, 20.0, 20.0])
MINI45_CALIBRATIONS = {"SI-145-5": MINI45_SI_145_5_RANGE, "SI-580-20": MINI45_SI_580_20_RANGE}
# A plane's cutting force (~100 N along the grain, HARDWARE.md 3) acts some
# 8 cm below the sensing origin: ~8 Nm, beyond SI-145-5's 5 Nm.
DEFAULT_CALIBRATION = "SI-580-20"
