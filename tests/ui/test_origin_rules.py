"""The panel's origin rules: which browser pages may open its websocket (the browser check of a
foreign page against the real appliance: tests/ui/test_browser_jobs.py)."""
import pytest

from ui.access import origin_allowed


@pytest.mark.parametrize(
    "origin,host,port,header,allowed",
    [
        (None, "127.0.0.1", 8080, None, True),  # not a browser
        ("http://127.0.0.1:8080", "127.0.0.1", 8080, None, True),
        ("http://localhost:8080", "127.0.0.1", 8080, None, True),
        ("http://[::1]:8080", "127.0.0.1", 8080, None, True),
        ("http://127.0.0.1:8081", "127.0.0.1", 8080, None, False),  # another port: another origin
        ("http://evil.example:8080", "127.0.0.1", 8080, "evil.example:8080", False),  # DNS rebinding
        ("null", "127.0.0.1", 8080, None, False),
        ("file://", "127.0.0.1", 8080, None, False),
        ("http://10.0.0.5:8080", "0.0.0.0", 8080, "10.0.0.5:8080", True),  # wildcard bind, by IP
        ("http://10.0.0.6:8080", "0.0.0.0", 8080, "10.0.0.5:8080", False),
        ("http://evil.example:8080", "0.0.0.0", 8080, "evil.example:8080", False),
        ("https://lab-pc:443", "lab-pc", 443, None, True),
        ("https://lab-pc", "lab-pc", 443, None, True),
    ],
)
def test_origin_rules(origin, host, port, header, allowed):
    assert origin_allowed(origin, host, port, header) is allowed
