"""Suite-wide set-up: Ctrl-C reaches the processes the tests start.

A shell starts a background job with SIGINT ignored, and an ignored signal
stays ignored across exec: every `appliance` process a test interrupts
(SIGINT, as the operator's Ctrl-C) would then run on. With Python's own
handler installed here instead, children start with the default action.
"""
import signal


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(session, config, items):
    """Modules marked ``early`` (the few that take minutes) run first: on two workers
    (make test) one of them left to the end would run on alone while the other worker idles."""
    items.sort(key=lambda item: item.get_closest_marker("early") is None)  # stable: file order otherwise
