"""The emulator's control channel: JSON over UDP on 127.0.0.1 only.

Tests, the panel and a scripted demonstrator in another process use it to
push the emulated arm, read the true simulated state and inject link faults.
One request datagram, one reply datagram:

    request  {"id": 7, "op": "push", "site": "handle", "force_n": [0, 0, -5], "torque_nm": [0, 0, 0]}
    reply    {"id": 7, "ok": true, "result": null}
    error    {"id": 7, "ok": false, "error": "message naming the problem"}

Operations (the table of sim/emulator/control_ops.py, which the emulator serves;
its ``control_ops_doc()`` writes this list; * also on a black box's operator port):

    * ping            the KRC's FRI address, its remote and whether it runs in lockstep
    * push            apply "force_n", "torque_nm" (N, Nm, world frame) at model "site" until cleared
    * clear_push      remove the external wrench of push
    * hand_set        set the virtual demonstrator's hand (EmulatedHand.set); returns hand_state
    * hand_programme  run a programme of hand moves (EmulatedHand.run_programme); returns hand_state
    * hand_state      emulator time, TCP pose, contact normal force (N) and the hand's programme
      truth           the true simulated state (joints, TCP pose, contact force, F/T) and the KRC's state
      set_fault       fault injection (FaultConfig fields) on "path" "msr", "cmd" or "both"; returns the settings
      set_power       switch the drives on or off ("on", default true)
      stats           the run's counters, link grading and cycle timing
      shutdown        stop the emulator after this cycle
      planing_begin   arm a stroke on "board" ("A".."D"; "seed", "stroke_seed", ...); returns the board's state
      planing_end     end the stroke now; returns its result summary
      scale_read      one reading (g) of the lab scale (the chips of the last finished stroke)
      board_state     the stroke state and a summary of a board's surface
      board_save      save a board's surface to "path" (.npz); returns the path
      task_begin      put a skill task's ball on the arm ("task", "parameter" cm, "environment", "seed", "duration_s")
      task_end        stop the task's ball; its rollout's reward, success and info (scored as in-process)
      task_state      the task rollout: task, parameter, cycles recorded, the ball's position (m)

Ordered after an FRI answer (lockstep): a request may carry ``"after_seq":
k``, the sendSeqCount of the last measurement its sender's FRI link
answered. The request and that answer travel on different sockets, so
either may reach the emulator first; the server holds such a request (and
the same client's later ones) until the emulator says measurement k has
been answered (``poll``'s ``ready``), so it is served at the same point of
the emulator's cycle whichever came first. ``EmulatorControl(after_seq=...)``
adds the tag to every request.

``ControlServer`` never blocks: the emulator's cycle loop polls it between
FRI datagrams, so the channel needs no thread and no lock. A request the
client sent again (its reply was late or lost) is not executed twice: the
server answers a repeated id from the same client with the reply it already
gave, so a retried "planing_begin" or "scale_read" changes nothing.
"""
from __future__ import annotations

import json
import socket
import time
from collections import deque
from typing import Any, Callable

LOOPBACK = "127.0.0.1"
DEFAULT_CONTROL_PORT = 49950
MAX_DATAGRAM = 65507


class EmulatorControlError(RuntimeError):
    """A control request failed (no reply, or the emulator refused it)."""


class ControlRequestError(ValueError):
    """A handler's complaint about a request; its message goes back to the client."""


Handler = Callable[[dict], Any]


class ControlServer:
    """Non-blocking JSON request/reply socket bound to 127.0.0.1:port (0 = any free)."""

    def __init__(self, port: int = DEFAULT_CONTROL_PORT):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((LOOPBACK, port))
        except OSError as exc:
            self.sock.close()
            raise EmulatorControlError(f"cannot bind the control channel to {LOOPBACK}:{port}: {exc}") from None
        self.sock.setblocking(False)
        self.requests = 0
        self.bad_requests = 0
        self.repeated_requests = 0
        self._last_reply: dict = {}  # client address -> (request id, reply bytes)
        self._pending: deque = deque()  # [address, request id, datagram, held] received, not served yet
        self.held_requests = 0  # requests that had to wait for their FRI answer (after_seq)

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def poll(self, handler: Handler, ready: Callable[[int], bool] | None = None) -> int:
        """Serve every waiting request with ``handler``; returns how many were served.

        ``ready(k)``: whether a request carrying ``"after_seq": k`` may be served now (module
        docstring); until then it waits, and so do its client's later requests. None: serve all."""
        self._receive()
        if not self._pending:  # the usual case, every lockstep cycle: nothing more to allocate
            return 0
        n = 0
        waiting = set()  # clients whose oldest pending request waits for its FRI answer
        kept = deque()
        while self._pending:
            item = self._pending.popleft()
            addr, rid, data = item[:3]
            if addr in waiting:
                kept.append(item)
                continue
            after = _after_seq(data) if ready is not None else None
            if after is not None and not ready(after):
                if not item[3]:  # counted once, however often it is looked at
                    item[3] = True
                    self.held_requests += 1
                waiting.add(addr)
                kept.append(item)
                continue
            n += 1
            reply = json.dumps(self._serve(data, handler)).encode()
            if rid is not None:
                if len(self._last_reply) > 256:  # clients come and go: forget the oldest
                    self._last_reply.pop(next(iter(self._last_reply)))
                self._last_reply[addr] = (rid, reply)
            self._send(addr, reply)
        self._pending = kept
        return n

    def _receive(self) -> None:
        """Take every datagram waiting on the socket into the pending queue (a request the client
        sent again is answered with the reply it already got, or dropped while it still waits)."""
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self.requests += 1
            rid = _request_id(data)
            if rid is not None:
                last = self._last_reply.get(addr)
                if last is not None and last[0] == rid:
                    self.repeated_requests += 1
                    self._send(addr, last[1])
                    continue
                if any(item[0] == addr and item[1] == rid for item in self._pending):
                    self.repeated_requests += 1
                    continue
            if len(self._pending) >= 256:  # a client flooding requests that never become ready
                self._pending.popleft()
            self._pending.append([addr, rid, data, False])

    def _serve(self, data: bytes, handler: Handler) -> dict:
        try:
            request = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            self.bad_requests += 1
            return {"id": None, "ok": False, "error": f"request is not JSON: {exc}"}
        if not isinstance(request, dict) or not isinstance(request.get("op"), str):
            self.bad_requests += 1
            return {"id": None, "ok": False, "error": 'request must be a JSON object with a string "op"'}
        rid = request.get("id")
        if "after_seq" in request:
            after = request.pop("after_seq")
            if not _is_seq(after):
                self.bad_requests += 1
                return {"id": rid, "ok": False, "error": f"after_seq must be an integer 0..65535, got {after!r}"}
        try:
            return {"id": rid, "ok": True, "result": handler(request)}
        except (ControlRequestError, ValueError, KeyError, TypeError) as exc:
            # a bad request must never stop the emulator's cycle loop
            self.bad_requests += 1
            return {"id": rid, "ok": False, "error": f"{type(exc).__name__}: {exc}"}

    def _send(self, addr, reply: bytes) -> None:
        try:
            self.sock.sendto(reply, addr)
        except OSError:
            pass  # the client went away; nothing to tell

    def close(self) -> None:
        self.sock.close()


def _request_id(data: bytes):
    """The integer id of a request datagram, or None (cheap: no full parse of a bad request)."""
    try:
        request = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    rid = request.get("id") if isinstance(request, dict) else None
    return rid if isinstance(rid, int) and not isinstance(rid, bool) else None


def _is_seq(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 0xFFFF


def _after_seq(data: bytes) -> int | None:
    """The valid ``after_seq`` of a request datagram, or None (a bad one is refused when served)."""
    try:
        request = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    after = request.get("after_seq") if isinstance(request, dict) else None
    return after if _is_seq(after) else None


class EmulatorControl:
    """Client of an emulator's control channel (loopback only).

    ``after_seq``: a callable giving the sendSeqCount of the last measurement this process's
    FRI link answered (None before the first); every request then carries it (module docstring)."""

    def __init__(self, host: str = LOOPBACK, port: int = DEFAULT_CONTROL_PORT, timeout_s: float = 1.0, retries: int = 2,
                 after_seq: Callable[[], int | None] | None = None):
        if host not in (LOOPBACK, "localhost"):
            raise EmulatorControlError(f"the emulator control channel is loopback only, not {host!r}")
        self.address = (LOOPBACK, int(port))
        self.timeout_s = timeout_s
        self.retries = retries
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((LOOPBACK, 0))
        self._next_id = 0
        self.after_seq = after_seq

    def call(self, op: str, **args) -> Any:
        """Send one request and return its result; raises EmulatorControlError."""
        self._next_id += 1
        rid = self._next_id
        request = {"id": rid, "op": op, **args}
        after = self.after_seq() if self.after_seq is not None else None
        if after is not None:
            request["after_seq"] = int(after)
        payload = json.dumps(request).encode()
        for _ in range(self.retries + 1):
            self._sock.sendto(payload, self.address)
            deadline = time.monotonic() + self.timeout_s
            while (left := deadline - time.monotonic()) > 0:
                self._sock.settimeout(left)
                try:
                    data = self._sock.recv(MAX_DATAGRAM)
                except socket.timeout:
                    break
                except ConnectionRefusedError:
                    raise EmulatorControlError(f"no emulator control channel at {self.address[0]}:{self.address[1]}") from None
                reply = json.loads(data)
                if reply.get("id") != rid:
                    continue  # a late reply to an earlier, retried request
                if not reply.get("ok"):
                    raise EmulatorControlError(f"emulator refused {op}: {reply.get('error')}")
                return reply.get("result")
        raise EmulatorControlError(
            f"no reply from the emulator control channel at {self.address[0]}:{self.address[1]} to {op}"
        )

    def ping(self) -> dict:
        return self.call("ping")

    def push(self, site: str, force_n, torque_nm=(0.0, 0.0, 0.0)) -> None:
        """Apply an external wrench (N, Nm, world frame) at a model site until cleared."""
        self.call("push", site=site, force_n=[float(v) for v in force_n], torque_nm=[float(v) for v in torque_nm])

    def clear_push(self) -> None:
        self.call("clear_push")

    def truth(self) -> dict:
        """The true simulated state: q_rad, tcp_pose (4x4), contact_normal_force_n,
        sensor_wrench, plus the KRC's state, quality, control, error, warning."""
        return self.call("truth")

    def set_fault(self, path: str = "both", **settings) -> dict:
        """Set faults on "msr", "cmd" or "both" paths (FaultConfig fields, e.g. loss_pct=10, seed=1)."""
        return self.call("set_fault", path=path, **settings)

    def set_power(self, on: bool) -> None:
        self.call("set_power", on=bool(on))

    def stats(self) -> dict:
        return self.call("stats")

    def shutdown(self) -> None:
        self.call("shutdown")

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "EmulatorControl":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
