"""Exceptions of the calibration package: each message names the problem."""


class CalibrationError(Exception):
    """Base class: a calibration input or result that cannot be used."""


class FrameError(CalibrationError):
    """A transform, rotation or FRI frame that is malformed or not rigid."""


class FitQualityError(CalibrationError):
    """A tool-load fit whose residuals or conditioning exceed the limits."""


class ClockAlignmentError(CalibrationError):
    """Two streams whose relative delay or clock offset cannot be estimated."""


class CalibrationFileError(CalibrationError):
    """A calibration file that cannot be written or read back."""
