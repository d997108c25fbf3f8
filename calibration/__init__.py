"""Wrist F/T calibration, pure math (numpy, scipy, filterpy).

- :mod:`calibration.frames`: base -> flange -> sensor -> tool, FRI 3x4 frames, wrench transforms;
- :mod:`calibration.tare`: window averages (bias) and re-taring a known tool;
- :mod:`calibration.tool_load`: mass / centre of mass / bias identification, suggested poses;
- :mod:`calibration.gravity_compensation`: contact wrench at run time in sensor, tool, base frames;
- :mod:`calibration.filters`: Kalman (steady-state and filterpy) and low-pass wrench filters;
- :mod:`calibration.clock_alignment`: F/T vs FRI delay, clock offset, resampling at cycle times;
- :mod:`calibration.store`: dated JSON calibration files.

Units everywhere: metres, kilograms, seconds, newtons, newton-metres.
Wrenches are ``[fx, fy, fz, tx, ty, tz]``.
"""
