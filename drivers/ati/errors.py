"""Exceptions raised by the ATI force/torque drivers."""


class FtError(Exception):
    """Base class of every F/T driver error."""


class FtProtocolError(FtError):
    """A frame, record or argument does not fit the wire protocol."""


class FtTimeoutError(FtError):
    """The sensor did not answer within the allowed time."""


class FtConfigError(FtError):
    """A driver setting is invalid (base id, interface, scaling...)."""


class FtLinkError(FtError):
    """The transport (CAN bus, TCP or UDP socket) failed."""
