"""The emulator in a process of its own (what ``appliance serve`` starts): ``EmulatorProcess``."""
from __future__ import annotations

import multiprocessing
from typing import Any, Callable

from runtime.lifecycle import end_with_parent, single_threaded_children
from sim.emulator.config import EmulatorConfig, EmulatorError
from sim.emulator.emulator import Emulator


def _process_main(config: EmulatorConfig, physics_factory, conn, stop_event) -> None:
    end_with_parent()
    try:
        physics = physics_factory() if physics_factory is not None else None
        emulator = Emulator(config, physics)
    except Exception as exc:  # reported to the parent, which raises it with this message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        conn.close()
        return
    with emulator:
        conn.send(("ready", emulator.fri_address, emulator.control_address, emulator.ft_address,
                   emulator.scale_device))
        try:
            emulator.run(stop_event.is_set)
        except KeyboardInterrupt:
            pass
        conn.send(("stats", emulator.stats()))
        conn.close()


class EmulatorProcess:
    """The emulator in a process of its own (what ``appliance serve`` starts).

    ``physics_factory`` (a picklable zero-argument callable under "spawn")
    replaces the default ArmPhysics(scene); tests pass "fork" to use a local
    stand-in.
    """

    def __init__(self, config: EmulatorConfig, physics_factory: Callable[[], Any] | None = None, start_method: str = "spawn"):
        self.config = config
        ctx = multiprocessing.get_context(start_method)
        self._stop = ctx.Event()
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._process = ctx.Process(
            target=_process_main, args=(config, physics_factory, child_conn, self._stop), name="emulator", daemon=True
        )
        self._child_conn = child_conn
        self.fri_address: tuple[str, int] | None = None
        self.control_address: tuple[str, int] | None = None
        self.ft_address: tuple[str, int] | None = None
        self.scale_device: str | None = None
        self.final_stats: dict | None = None

    def start(self, timeout_s: float = 30.0) -> "EmulatorProcess":
        """Start and wait until the sockets are bound; raises EmulatorError."""
        with single_threaded_children():
            self._process.start()
        self._child_conn.close()
        if not self._conn.poll(timeout_s):
            self._process.kill()
            raise EmulatorError(f"the emulator process did not come up within {timeout_s:g} s")
        try:
            message = self._conn.recv()
        except EOFError:
            raise EmulatorError(f"the emulator process died on start (exit code {self._process.exitcode})") from None
        if message[0] == "error":
            self._process.join(5)
            raise EmulatorError(f"the emulator failed to start: {message[1]}")
        _, self.fri_address, self.control_address, self.ft_address, self.scale_device = message
        return self

    @property
    def alive(self) -> bool:
        return self._process.is_alive()

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop cleanly (kill after ``timeout_s``); returns the exit code."""
        self._stop.set()
        if self._conn.poll(timeout_s):
            try:
                message = self._conn.recv()
                if message[0] == "stats":
                    self.final_stats = message[1]
            except EOFError:
                pass
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(1.0)
        return self._process.exitcode

    def __enter__(self) -> "EmulatorProcess":
        return self.start() if self.fri_address is None else self

    def __exit__(self, *exc) -> None:
        self.stop()
