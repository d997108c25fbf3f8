"""A socketcand-protocol TCP server on 127.0.0.1 bridging to an in-process device.

python-can's ``socketcand`` interface (an unmodified client, in any process)
connects to it and sees a CAN bus on which the emulated device answers.

Protocol (HARDWARE.md 2e, checked against python-can 4.6's client): the
server greets ``< hi >``; the client sends ``< open CHANNEL >`` and then
``< rawmode >``, each answered ``< ok >`` alone (the client compares the
whole received text). In raw mode the client sends ``< send ID LEN B0 .. >``
(ID 3 hex digits standard, 8 extended; LEN and bytes in hex, bytes unpadded)
and the server sends ``< frame ID SECS.USECS HEXDATA >`` (HEXDATA without
spaces; the client splits on single spaces, so empty data gives two spaces).

Bridging: frames from a client go to the other raw-mode clients (a CAN bus
is shared), to ``handler(msg)`` whose returned replies are written to every
raw-mode client in one TCP write (TCP_NODELAY, one segment per poll), and to
``bus`` if given; frames received on ``bus`` are forwarded to the clients.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable

import can

FrameHandler = Callable[[can.Message], Iterable[can.Message]]

_GREETING = b"< hi >"
_OK = b"< ok >"
_MAX_PENDING_BYTES = 4096  # a client line longer than this is garbage: dropped


class SocketcandServerError(Exception):
    """The server cannot be set up as asked."""


@dataclass
class SocketcandServerStats:
    clients: int = 0
    frames_from_clients: int = 0
    frames_to_clients: int = 0
    malformed: int = 0
    handler_errors: int = 0


class _Client:
    __slots__ = ("sock", "pending", "state")

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.pending = b""
        self.state = "greeted"  # -> "open" -> "raw"


def encode_frame(msg: can.Message, now_s: float | None = None) -> bytes:
    """``< frame ID SECS.USECS HEXDATA >`` for one CAN message (wall-clock stamp)."""
    t_us = round((time.time() if now_s is None else now_s) * 1_000_000)
    secs, usecs = divmod(t_us, 1_000_000)
    can_id = f"{msg.arbitration_id & 0x1FFFFFFF:08X}" if msg.is_extended_id else f"{msg.arbitration_id & 0x7FF:03X}"
    return f"< frame {can_id} {secs}.{usecs:06d} {bytes(msg.data).hex().upper()} >".encode("ascii")


def parse_send(tokens: list[bytes]) -> can.Message | None:
    """Message of the tokens ``send ID LEN B0 ..`` (between < and >), or None."""
    if len(tokens) < 3:
        return None
    try:
        can_id = int(tokens[1], 16)
        length = int(tokens[2], 16)
        data = bytes(int(tok, 16) for tok in tokens[3:])
    except ValueError:
        return None
    extended = len(tokens[1]) == 8 or can_id > 0x7FF
    if length != len(data) or length > 8 or can_id > 0x1FFFFFFF:
        return None
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=extended, timestamp=time.time())


def check_loopback(host: str) -> None:
    try:
        loopback = ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        loopback = False
    if not loopback:
        raise SocketcandServerError(f"host {host!r} is not a loopback address: the emulated bus stays on this machine")


class SocketcandServer:
    """Serve one CAN channel over the socketcand protocol on loopback.

    handler: called in the server thread for every frame a client sends;
    the frames it returns are the device's replies. bus: an optional
    python-can bus bridged both ways. port 0 picks a free port (see .port).
    """

    def __init__(
        self,
        handler: FrameHandler | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        channel: str = "can0",
        bus: can.BusABC | None = None,
    ) -> None:
        if handler is None and bus is None:
            raise SocketcandServerError("give a handler, a bus, or both")
        check_loopback(host)
        self.channel = channel
        self.stats = SocketcandServerStats()
        self._handler = handler
        self._bus = bus
        self._listener = socket.create_server((host, port))
        self.host, self.port = self._listener.getsockname()[:2]
        self._clients: dict[socket.socket, _Client] = {}
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # ---- lifecycle ----
    def start(self, threaded: bool = True) -> "SocketcandServer":
        """Serve in a thread of its own, or (``threaded=False``) from the owner's loop: it
        select()s on ``sockets()`` and hands the readable ones to ``serve_ready``, so the
        device answers in the owner's thread, with no GIL hand-over between two threads
        (the lockstep emulator, sim/emulator/cycle.py)."""
        if threaded:
            self._threads.append(threading.Thread(target=self._serve, name="socketcand-server", daemon=True))
        if self._bus is not None:
            self._threads.append(threading.Thread(target=self._forward_bus, name="socketcand-bus", daemon=True))
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        for client in list(self._clients.values()):
            client.sock.close()
        self._clients.clear()
        self._listener.close()

    def __enter__(self) -> "SocketcandServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- sending to clients ----
    def publish(self, messages: Iterable[can.Message], exclude: socket.socket | None = None) -> None:
        """Write frames to every raw-mode client (thread-safe), in one write each."""
        now = time.time()
        blob = b"".join(encode_frame(msg, now) for msg in messages)
        if not blob:
            return
        count = blob.count(b"< frame ")
        with self._write_lock:
            for sock, client in list(self._clients.items()):
                if client.state != "raw" or sock is exclude:
                    continue
                try:
                    sock.sendall(blob)
                    self.stats.frames_to_clients += count
                except OSError:
                    self._drop(sock)

    # ---- serving ----
    def sockets(self) -> list[socket.socket]:
        """The listener and the clients' sockets: what to select() on when not threaded."""
        return [self._listener, *self._clients]

    def owns(self, sock) -> bool:
        """Whether ``sock`` is one of ``sockets()``."""
        return sock is self._listener or sock in self._clients

    def serve_ready(self, readable) -> None:
        """Accept or read each of ``readable`` (sockets of ``sockets()`` select() found readable)."""
        for sock in readable:
            if sock is self._listener:
                self._accept()
            else:
                self._read(sock)

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select(self.sockets(), [], [], 0.2)
            except (OSError, ValueError):  # a client closed by publish() meanwhile
                continue
            self.serve_ready(readable)

    def _accept(self) -> None:
        try:
            sock, _ = self._listener.accept()
        except OSError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(1.0)  # bounds sendall to a client that stopped reading
        try:
            sock.sendall(_GREETING)
        except OSError:
            sock.close()
            return
        with self._write_lock:
            self._clients[sock] = _Client(sock)
            self.stats.clients += 1

    def _read(self, sock: socket.socket) -> None:
        client = self._clients.get(sock)
        if client is None:
            return
        try:
            chunk = sock.recv(65536)
        except OSError:
            chunk = b""
        if not chunk:
            with self._write_lock:
                self._drop(sock)
            return
        buffer = client.pending + chunk
        start = 0
        while True:
            opening = buffer.find(b"<", start)
            if opening < 0:
                buffer = b""
                break
            closing = buffer.find(b">", opening)
            if closing < 0:
                buffer = buffer[opening:]
                if len(buffer) > _MAX_PENDING_BYTES:
                    self.stats.malformed += 1
                    buffer = b""
                break
            self._command(client, buffer[opening + 1:closing].split())
            start = closing + 1
        client.pending = buffer

    def _command(self, client: _Client, tokens: list[bytes]) -> None:
        if not tokens:
            self.stats.malformed += 1
            return
        verb = tokens[0]
        if verb == b"send" and client.state == "raw":
            msg = parse_send(tokens)
            if msg is None:
                self.stats.malformed += 1
                return
            self._on_client_frame(client, msg)
        elif verb == b"open" and client.state == "greeted" and len(tokens) == 2:
            if tokens[1].decode("ascii", "replace") == self.channel:
                client.state = "open"
                self._reply(client, _OK)
            else:
                self._reply(client, b"< error could not open bus >")
        elif verb == b"rawmode" and client.state == "open":
            client.state = "raw"
            self._reply(client, _OK)
        else:
            self.stats.malformed += 1

    def _on_client_frame(self, client: _Client, msg: can.Message) -> None:
        self.stats.frames_from_clients += 1
        if len(self._clients) > 1:
            self.publish((msg,), exclude=client.sock)
        if self._bus is not None:
            try:
                self._bus.send(msg)
            except can.CanError:
                self.stats.handler_errors += 1
        if self._handler is not None:
            try:
                replies = list(self._handler(msg))
            except Exception:  # noqa: BLE001 - the device must not take the bus down
                self.stats.handler_errors += 1
                return
            if replies:
                self.publish(replies)

    def _reply(self, client: _Client, text: bytes) -> None:
        with self._write_lock:
            try:
                client.sock.sendall(text)
            except OSError:
                self._drop(client.sock)

    def _drop(self, sock: socket.socket) -> None:
        """Forget a client (caller holds the write lock)."""
        if self._clients.pop(sock, None) is not None:
            self.stats.clients -= 1
        sock.close()

    # ---- bus bridge thread ----
    def _forward_bus(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=0.1)
            except can.CanError:
                self.stats.handler_errors += 1
                continue
            if msg is not None:
                self.publish((msg,))
