"""Wrist F/T calibration, pure math (numpy, scipy, filterpy). The guided procedure that
moves the arm and uses it is appliance/calibration_procedure.py.

- :mod:`calibration.frames`: base -> flange -> sensor -> tool, wrench transforms, quaternion sign continuity;
- :mod:`calibration.tare`: window averages (bias) and re-taring a known tool;
- :mod:`calibration.tool_load`: the static tool model, mass / centre of mass / bias identification, fit quality;
- :mod:`calibration.poses`: the orientations to visit (+-axis set, cone), planned and dry-run before moving;
- :mod:`calibration.static_window`: whether a window of cycle samples is still, and its mean orientation;
- :mod:`calibration.gravity_compensation`: contact wrench at run time in sensor, tool, base frames;
- :mod:`calibration.filters`: Kalman (steady-state and filterpy) and low-pass wrench filters;
- :mod:`calibration.clock_alignment`: F/T vs FRI delay, clock offset, resampling at cycle times;
- :mod:`calibration.store`: dated JSON calibration files.

Units everywhere: metres, kilograms, seconds, newtons, newton-metres.
Wrenches are ``[fx, fy, fz, tx, ty, tz]``.
"""
