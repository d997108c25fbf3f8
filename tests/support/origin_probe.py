"""A web page of another origin for the panel's origin check (tests/ui/test_browser_jobs.py): a
tiny HTTP server on a port of its own, and the websocket probe a page runs against the panel."""
import contextlib
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import viser

PROBE_JS = """
(url) => new Promise((resolve) => {
  const result = {opened: false, messages: 0, code: null};
  const ws = new WebSocket(url, ["viser-v%s"]);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { result.opened = true; };
  // served: resolved at the first message (an idle panel may send no second one for a while)
  ws.onmessage = () => { result.messages += 1; resolve(result); ws.close(); };
  ws.onclose = (event) => { result.code = event.code; resolve(result); };
  setTimeout(() => { try { ws.close(); } catch (e) {} resolve(result); }, 30000);  // a loaded host's first messages
})
""" % viser.__version__


class _Page(BaseHTTPRequestHandler):
    def do_GET(self):
        body = b"<html><body>somebody else's page</body></html>"
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *_args):
        pass


@contextlib.contextmanager
def foreign_site():
    """Another origin on this host (127.0.0.1, a port of its own); yields its URL."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Page)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
