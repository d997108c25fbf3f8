"""A web page from another origin, open in the operator's browser, cannot
talk to the panel: its websocket is closed before a single message, while
the panel's own page works (headless Chromium)."""
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
import viser

from tests.support.browser import LOAD_TIMEOUT_MS, open_panel, wait_for_button
from ui.access import POLICY_VIOLATION, origin_allowed

PROBE_JS = """
(url) => new Promise((resolve) => {
  const result = {opened: false, messages: 0, code: null};
  const ws = new WebSocket(url, ["viser-v%s"]);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { result.opened = true; };
  // served: resolved at the third message (the close handshake may wait behind the server's sends)
  ws.onmessage = () => { result.messages += 1; if (result.messages >= 3) { resolve(result); ws.close(); } };
  ws.onclose = (event) => { result.code = event.code; resolve(result); };
  setTimeout(() => { try { ws.close(); } catch (e) {} resolve(result); }, 30000);  // a loaded host's first messages
})
""" % viser.__version__


@pytest.fixture
def foreign_site():
    """Another origin on this host: a page on a port of its own."""

    class Page(BaseHTTPRequestHandler):
        def do_GET(self):
            body = b"<html><body>somebody else's page</body></html>"
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *_args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Page)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()


def test_a_websocket_from_another_origin_is_refused_the_panels_own_page_works(
    fake_api, panel_factory, browser_context_factory, foreign_site
):
    panel = panel_factory(fake_api)
    ws_url = f"ws://127.0.0.1:{panel.port}/"
    stranger = browser_context_factory.new_page()
    try:
        stranger.goto(foreign_site)
        result = stranger.evaluate(PROBE_JS, ws_url)
    finally:
        stranger.close()
    assert result["messages"] == 0, result
    assert result["code"] == POLICY_VIOLATION, result
    # the panel's own page: loads, and the same probe from its origin is served
    page = open_panel(browser_context_factory, panel.url)
    try:
        wait_for_button(page, "Take control", timeout_ms=LOAD_TIMEOUT_MS)
        own = page.evaluate(PROBE_JS, ws_url)
        assert own["opened"] and own["messages"] >= 1, own
    finally:
        page.close()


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
