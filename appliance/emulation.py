"""What only the emulator offers, behind one object.

A real KRC gives FRI, the F/T sensor's bus and the lab balance's serial line;
the emulator gives those too (the same drivers talk to them) and, besides,
conveniences no lab has: the scripted demonstrator, the panel's draggable
hand, the emulated board's state and the emulated scale's shortcut reading,
the sensor's mounting read from the model. They all live here.
``Appliance.emulation`` is an :class:`Emulation` when ``robot.hardware =
"emulator"`` and None on a real robot; callers ask it, never the hardware
setting.
"""
from __future__ import annotations

import numpy as np

from appliance.errors import UserError


def configured(config) -> bool:
    """True when ``config`` (appliance.config.Config) runs the appliance on the emulator."""
    return config.robot.hardware == "emulator"


class Emulation:
    """The emulator process of one appliance and its emulator-only conveniences."""

    def __init__(self, config, lockstep: bool):
        self.config = config
        self.lockstep = lockstep
        self.process = None  # sim.emulator.EmulatorProcess

    def start(self, remote: tuple[str, int], timeout_s: float) -> "Emulation":
        """Start the emulated KRC sending to ``remote`` (the link's address); UserError when it cannot."""
        from sim.emulator import EmulatorConfig, EmulatorError, EmulatorProcess

        config = self.config
        try:
            self.process = EmulatorProcess(EmulatorConfig(
                remote=remote, cycle_ms=config.robot.cycle_ms, scene=config.emulator.scene,
                lockstep=self.lockstep, control_port=config.emulator.control_port,
                ft_calibration=config.sensor.calibration)).start(timeout_s)
        except EmulatorError as exc:
            self.process = None
            raise UserError(str(exc)) from None
        return self

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()
            self.process = None

    # --- what the link connects to -------------------------------------------------------
    def ft_connection(self, sensor):
        """The emulated sensor's socketcand server as an FtConnection (None without one)."""
        from drivers.ati.connect import FtConnection

        if self.process is None or self.process.ft_address is None:
            return None
        host, port = self.process.ft_address
        return FtConnection(protocol="netcanoem", interface="socketcand", channel="can0", host=host, port=port,
                            calibration=sensor.calibration)

    @property
    def fri_address(self) -> tuple[str, int]:
        """The emulated KRC's own socket: the one controller the link answers."""
        return self.process.fri_address

    @property
    def scale_device(self) -> str | None:
        """The emulated lab balance's serial device (MT-SICS on a pseudo-terminal)."""
        return self.process.scale_device if self.process is not None else None

    def wrist_frames(self):
        """The sensor's mounting in the reported (TCP) frame, from the model."""
        from appliance.calibration_procedure import emulator_wrist_frames

        return emulator_wrist_frames(self.config.emulator.scene)

    # --- conveniences -----------------------------------------------------------------------
    def control(self):
        """The emulator's control channel client (pushes, truth, board, scale)."""
        if self.process is None or self.process.control_address is None:
            raise UserError("the emulator runs without its control channel")
        from sim.control import EmulatorControl

        # A busy host can keep the emulator's loop from the channel for a while.
        return EmulatorControl(*self.process.control_address, timeout_s=5.0)

    def push_hand(self, app, force_n) -> None:
        """The panel's draggable hand: push the plate's handle (teach mode only)."""
        from drivers.types import LinkMode

        control = self.control()
        force = np.asarray(force_n, dtype=float)
        if np.linalg.norm(force) < 1e-6:
            control.clear_push()
            return
        if app.client.status().mode != LinkMode.TEACH:
            control.clear_push()
            raise UserError("the hand pushes the arm in teach mode only: switch to Teach first")
        control.push("handle", force.tolist(), [0.0, 0.0, 0.0])

    def run_scripted_demonstrator(self, app, board: str, progress=None, *, seed: int = 0, name: str = "", task: str = "planing"):
        """The virtual demonstrator guides the arm in teach mode through one planing stroke on
        ``board`` while it is recorded (as ``task``); returns the EpisodeInfo."""
        from drivers.types import LinkMode
        from sim.demonstrator import DemonstratorError, ScriptedDemonstrator
        from sim.planing.board import PlaningInputError, preset

        try:
            preset(board)  # refused before anything moves or records
        except PlaningInputError as exc:
            raise UserError(str(exc)) from None
        control = self.control()
        app.set_mode("teach")
        app.wait_connected()
        app.start_recording(name or f"scripted {board}", task, board,
                            metadata={"demonstrator": "scripted", "seed": seed})
        report = (lambda phase, fraction: progress(fraction, phase)) if progress else None
        try:
            summary = ScriptedDemonstrator(control, board, seed=seed,
                                           in_teach=lambda: app.client.status().mode == LinkMode.TEACH).run(report)
        except (DemonstratorError, ValueError) as exc:
            app.stop_recording()
            app.set_mode("hold")
            raise UserError(f"the scripted demonstration failed: {exc}") from None
        info = app.stop_recording()
        if app.client.status().mode == LinkMode.STOPPED:
            app.message = "the demonstration latched the e-stop (measured force beyond the stop limit)"
            raise UserError(f"{app.message}; episode {info.episode_id} is kept, reset the e-stop to go on")
        outcome = (summary.get("stroke") or {}).get("outcome", "none")
        app.store.label_episode(info.episode_id, info.name, tags=["scripted", f"stroke:{outcome}"])
        app.set_mode("hold")
        return info

    def stroke_runner(self, app, board: str, seed: int, state_dir):
        """The runner of a session's strokes on the emulated board (its surface kept under ``state_dir``)."""
        from appliance.trials.emulator_runner import EmulatorStrokeRunner

        return EmulatorStrokeRunner(app, board, seed=seed, state_dir=state_dir)
