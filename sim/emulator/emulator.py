"""The Emulator: the emulated KRC on a UDP socket, the ATI sensor on a socketcand
CAN bus, the lab balance on a pseudo-terminal and the control channel, set up
and closed here, with the addresses and reports; its cycle loops are its base
class's (sim/emulator/cycle.py).
"""
from __future__ import annotations

import socket
import time
from dataclasses import asdict
from time import perf_counter
from typing import Any

import numpy as np

from drivers.fri.udp import STAMP_ANCILLARY_BYTES, enable_kernel_timestamps
from sim.control import LOOPBACK, ControlServer
from sim.emulated_hand import EmulatedHand
from sim.emulator.config import EmulatorConfig, EmulatorError
from sim.emulator.control_ops import serve_control_request
from sim.emulator.cycle import EmulatorCycle
from sim.emulator.cycle_timing import TimingRing
from sim.faults import FaultConfig, FaultConfigError, FaultyPath
from sim.krc import Krc
from sim.planing_emulation import PlaningEmulation
from sim.task_emulation import TASKS, TaskEmulation
from sim.task_emulation import home_q as task_home_q

#: Linux IP_RECVERR: ICMP errors of unconnected UDP sends are reported on the
#: socket (ECONNREFUSED on the next receive) instead of being dropped.
_IP_RECVERR = 11


def default_physics(scene: str):
    """The project's MuJoCo arm (sim/arm_physics.py) for ``scene``."""
    try:
        from sim.arm_physics import ArmPhysics
    except ImportError as exc:
        raise EmulatorError(f"the MuJoCo arm physics (sim.arm_physics) is not available: {exc}") from None
    return ArmPhysics(scene=scene, timestep_s=0.001)


def _start_ft_device(config: EmulatorConfig, wrench_source, clock):
    from sim.ati_device import EmulatedNetCanOem
    from sim.socketcand_server import SocketcandServer

    from drivers.ati.mini45 import MINI45_CALIBRATIONS

    device = EmulatedNetCanOem(None, wrench_source, seed=config.ft_seed, clock=clock,
                               rated_range=MINI45_CALIBRATIONS[config.ft_calibration])
    # Lockstep: the loop serves the bus between its steps (sim/emulator/cycle.py), so a poll is
    # answered in the emulator's own thread, with no GIL hand-over to a server thread mid-step.
    return SocketcandServer(device.handle, port=config.ft_port).start(threaded=not config.lockstep)


class Emulator(EmulatorCycle):
    """One emulated KRC bound to 127.0.0.1; ``run()`` until stopped."""

    def __init__(self, config: EmulatorConfig, physics=None):
        self.config = config
        self.cycle_s = config.cycle_ms / 1000.0
        self.physics = physics if physics is not None else default_physics(config.scene)
        if physics is None and config.scene in TASKS:
            self.physics.reset(task_home_q(config.scene))  # the arm starts where the task's rollouts do
        self.krc = Krc(self.physics, config.krc_config())
        self.remote = (config.remote[0], int(config.remote[1]))
        self.msr_path = FaultyPath(config.msr_faults)
        self.cmd_path = FaultyPath(config.cmd_faults)
        self.fri_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.fri_sock.bind((LOOPBACK, config.local_port))
        except OSError as exc:
            self.fri_sock.close()
            raise EmulatorError(f"cannot bind the KRC socket to {LOOPBACK}:{config.local_port}: {exc}") from None
        self.fri_sock.setblocking(False)
        # kernel arrival stamps: the grading sees when an answer arrived, not when this process read it
        self.kernel_timestamps = enable_kernel_timestamps(self.fri_sock)
        self._ancbufsize = STAMP_ANCILLARY_BYTES
        if config.lockstep:
            # a measurement sent before the link listens must be sent again (same cycle)
            self.fri_sock.setsockopt(socket.IPPROTO_IP, _IP_RECVERR, 1)
        self._refused = False  # lockstep: the last measurement found no listener
        self._sent_sim_s = 0.0  # lockstep: the emulator time of the last measurement sent (its clock for grading)
        self._wall_minus_perf_s = time.time() - perf_counter()
        self.control = None
        self.operator_only = config.control_port is None and config.operator_port is not None
        if config.control_port is not None or self.operator_only:
            try:
                self.control = ControlServer(config.control_port if not self.operator_only else config.operator_port)
            except Exception:
                self.fri_sock.close()
                raise
        self._ft_truth = self.physics.sensor_wrench() if config.ft_port is not None else None
        self._ft_next = self._ft_truth  # the wrench of the measurement about to be sent
        self.ft_server = None
        if config.ft_port is not None:
            try:
                # The sensor warms up on the emulator's clock, like everything it computes; in
                # lockstep on the time of the measurement its poll belongs to (the sensor's thread
                # must not see the next cycle's step half done).
                self.ft_server = _start_ft_device(config, lambda: self._ft_truth, self._ft_clock_s)
            except Exception:
                self.fri_sock.close()
                if self.control:
                    self.control.close()
                raise
        self.balance = None  # sim.planing.balance.MtSicsBalance
        self.planing = None  # sim.planing_emulation.PlaningEmulation, made on the first planing request
        try:
            if config.balance:
                from sim.planing.balance import BalancePan, MtSicsBalance

                self.balance = MtSicsBalance(BalancePan(seed=config.balance_seed)).start()
            if config.black_box and config.scene == "planing":
                self.planing_emulation().clamp(config.board, config.board_seed, config.board_state_path)
        except Exception as exc:
            self.close()
            if isinstance(exc, (OSError, ValueError)):
                raise EmulatorError(f"cannot set up the bench: {exc}") from None
            raise
        self._fds = [self.fri_sock] + ([self.control.sock] if self.control else [])
        self.ft_in_loop = self.ft_server if config.lockstep else None  # the F/T bus served by the cycle loop
        self._ft_polls_seen = 0  # the F/T bus's frames from clients when the last step began (lockstep)
        self._rxbuf = bytearray(4096)
        self._rxview = memoryview(self._rxbuf)
        self.send_jitter = TimingRing()
        self.step_time = TimingRing()
        self.overruns = 0
        self.lockstep_timeouts = 0
        self.lockstep_probes = 0
        self.send_errors = 0
        self.sent = 0
        self._stop_requested = False
        self.wall_time_s = 0.0
        self.hand = None  # sim.emulated_hand.EmulatedHand, made on the first hand op
        self.task = None  # sim.task_emulation.TaskEmulation, made on the first task op (or by a task scene)
        if config.scene in TASKS:
            self.task_emulation()

    def _ft_clock_s(self) -> float:
        return self._sent_sim_s if self.config.lockstep else self.krc.sim_time_s

    # ----- addresses -------------------------------------------------------

    @property
    def fri_address(self) -> tuple[str, int]:
        """The KRC's own UDP address (where the remote's answers go)."""
        return self.fri_sock.getsockname()

    @property
    def control_address(self) -> tuple[str, int] | None:
        return self.control.address if self.control else None

    @property
    def scale_device(self) -> str | None:
        """The emulated balance's serial device (a pseudo-terminal), e.g. /dev/pts/7."""
        return self.balance.device_path if self.balance else None

    def planing_emulation(self) -> PlaningEmulation:
        """The planing emulation: made on the first planing request (a black box clamps its board at start)."""
        if self.planing is None:
            self.planing = PlaningEmulation(self.physics, pan=self.balance.pan if self.balance else None)
        return self.planing

    def task_emulation(self) -> TaskEmulation:
        """The skill task's ball (ball-in-a-cup, basketball) on the arm, made on the first task request."""
        if self.task is None:
            default = self.config.scene if self.config.scene in TASKS else None
            self.task = TaskEmulation(self.physics, default, self.config.task_environment)
        return self.task

    def emulated_hand(self) -> EmulatedHand:
        """The virtual demonstrator's hand (sim/emulated_hand.py), made on the first hand op."""
        if self.hand is None:
            self.hand = EmulatedHand(self.physics)
        return self.hand

    @property
    def ft_address(self) -> tuple[str, int] | None:
        """The emulated F/T sensor's socketcand server (python-can interface "socketcand")."""
        return (LOOPBACK, self.ft_server.port) if self.ft_server else None

    def request_stop(self) -> None:
        self._stop_requested = True

    # ----- control channel -------------------------------------------------

    def truth(self) -> dict:
        """The true simulated state and the KRC's state."""
        p, krc = self.physics, self.krc
        return {
            "q_rad": np.asarray(p.q_rad, dtype=float).tolist(),
            "tcp_pose": np.asarray(p.tcp_pose(), dtype=float).tolist(),
            "contact_normal_force_n": float(p.contact_normal_force_n()),
            "sensor_wrench": np.asarray(p.sensor_wrench(), dtype=float).tolist(),
            "state": krc.state.name,
            "quality": krc.quality.name,
            "control": krc.control.name,
            "error": int(krc.error),
            "warning": int(krc.warning),
            "power_on": krc.power_on,
            "sim_time_s": krc.sim_time_s,
        }

    def stats(self) -> dict:
        """Counters and timing of this run (durations in microseconds)."""
        s = self.krc.grader.stats
        wall = self.wall_time_s or 0.0
        return {
            "cycles": self.krc.counters.cycles,
            "sent": self.sent,
            "send_errors": self.send_errors,
            "overruns": self.overruns,
            "lockstep_timeouts": self.lockstep_timeouts,
            "lockstep_probes": self.lockstep_probes,
            "send_jitter": self.send_jitter.summary_us(),
            "step_time": self.step_time.summary_us(),
            "krc": asdict(self.krc.counters),
            "link": {
                "quality": s.quality.name,
                "answer_rate": s.answer_rate,
                "latency_us": s.latency_s * 1e6,
                "jitter_us": s.jitter_s * 1e6,
                "miss_rate": s.miss_rate,
                "miss_counter": s.miss_counter,
            },
            "state": self.krc.state.name,
            "msr_faults": asdict(self.msr_path.counters),
            "cmd_faults": asdict(self.cmd_path.counters),
            "sim_time_s": self.krc.sim_time_s,
            "wall_time_s": wall,
        }

    def set_faults(self, path: str, config: FaultConfig) -> None:
        """Set fault injection on the "msr", "cmd" or "both" paths."""
        if path not in ("msr", "cmd", "both"):
            raise FaultConfigError(f'fault path must be "msr", "cmd" or "both", got {path!r}')
        if path in ("msr", "both"):
            self.msr_path.configure(config)
        if path in ("cmd", "both"):
            self.cmd_path.configure(config)

    def _serve_control(self, req: dict) -> Any:
        return serve_control_request(self, req)  # the ops' table: sim/emulator/control_ops.py

    def close(self) -> None:
        self.fri_sock.close()
        if self.control:
            self.control.close()
        if getattr(self, "ft_server", None):
            self.ft_server.stop()
        if getattr(self, "balance", None):
            self.balance.stop()
        if getattr(self, "planing", None):
            self.planing.flush()

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
