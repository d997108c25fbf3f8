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

#: The draggable hand's damping (N s/m): the most a push of F newtons drives the arm is F / this.
HAND_DAMPING_N_S_M = 250.0


def configured(config) -> bool:
    """True when ``config`` (appliance.config.Config) runs the appliance on the emulator."""
    return config.robot.hardware == "emulator"


class Emulation:
    """The emulator process of one appliance and its emulator-only conveniences."""

    def __init__(self, config, lockstep: bool, paced: bool = False):
        """``paced``: a lockstep emulator at the robot's real speed (sim/emulator/config.py)."""
        self.config = config
        self.lockstep = lockstep
        self.paced = bool(paced and lockstep)
        self.process = None  # sim.emulator.EmulatorProcess
        # Lockstep with the clock held: the sendSeqCount of the last measurement the link answered
        # (LinkClient.answered_krc_seq); every control request carries it, so the emulator serves
        # it after that answer whichever socket it read first (sim/control.py, after_seq).
        self.observed_seq = None
        self._hand_grip = None  # the draggable hand's hold on the plane's orientation (3x3), None when let go

    def start(self, remote: tuple[str, int], timeout_s: float) -> "Emulation":
        """Start the emulated KRC sending to ``remote`` (the link's address); UserError when it cannot."""
        from sim.emulator import EmulatorConfig, EmulatorError, EmulatorProcess

        config = self.config
        try:
            self.process = EmulatorProcess(EmulatorConfig(
                remote=remote, cycle_ms=config.robot.cycle_ms, scene=config.emulator.scene,
                lockstep=self.lockstep, lockstep_paced=self.paced, control_port=config.emulator.control_port,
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
        return EmulatorControl(*self.process.control_address, timeout_s=5.0, after_seq=self.observed_seq)

    def push_hand(self, app, force_n) -> None:
        """The panel's draggable hand: push the plate's handle with ``force_n`` (N, world frame;
        teach mode only; zero lets go). The push goes through the emulated person's hand
        (sim/emulated_hand.py ``hand_set``): a hand, not a bare force on a free arm. It damps the
        motion it drives with ``HAND_DAMPING_N_S_M``, so the arm runs at most |force| / damping
        (0.16 m/s at the panel's 40 N, inside T1's 250 mm/s), and it holds the plane's orientation
        from when it took hold. A bare force accelerated the gravity-compensated arm for as long as
        the mouse was held (12 N for 1 s: 16 cm and 55 degrees), and the next demonstration's wrist
        then turned axis 7 faster than an LWR can, which the link drops as implausible."""
        from drivers.types import LinkMode

        control = self.control()
        force = np.asarray(force_n, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise UserError("the hand's push needs 3 finite numbers (N)")
        if np.linalg.norm(force) < 1e-6:
            self._let_go(control)
            return
        if app.client.status().mode != LinkMode.TEACH:
            self._let_go(control)
            raise UserError("the hand pushes the arm in teach mode only: switch to Teach first")
        if self._hand_grip is None:  # taking hold: keep the plane turned as it is now
            tcp = np.asarray(control.call("hand_state")["tcp_pose"], dtype=float)
            self._hand_grip = tcp[:3, :3].tolist()
        control.call("hand_set", position_m=[0.0, 0.0, 0.0], stiffness_n_m=[0.0, 0.0, 0.0],
                     damping_n_s_m=[HAND_DAMPING_N_S_M] * 3, force_n=force.tolist(), orientation=self._hand_grip)

    def _let_go(self, control) -> None:
        self._hand_grip = None
        control.call("hand_set", release=True)

    def run_scripted_demonstrator(self, app, board: str, progress=None, *, seed: int = 0, name: str = "",
                                  task: str = "planing"):
        """The virtual demonstrator guides the arm in teach mode through one planing stroke on
        ``board`` while it is recorded (as ``task``); returns the EpisodeInfo. A demonstration that
        fails (the hand let go, the arm left teach, the e-stop latched) is kept, flagged and said."""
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
        episode_id = app.start_recording(name or f"scripted {board}", task, board,
                                         metadata={"demonstrator": "scripted", "seed": seed})
        report = DemonstratorProgress(progress) if progress else None
        wait_for_s = None
        if app.client.clock_held:  # lockstep: the emulator runs the hand's programme while we wait for it
            from drivers.fri.client import LinkCommandError
            from drivers.fri.shm_protocol import GateEvent

            def wait_for_s(seconds: float) -> None:
                try:
                    app.client.run_for_s(seconds, GateEvent.MODE_CHANGE, "the scripted demonstration")
                except LinkCommandError as exc:
                    raise DemonstratorError(str(exc)) from None
        try:
            summary = ScriptedDemonstrator(control, board, seed=seed, wait_for_s=wait_for_s,
                                           in_teach=lambda: app.client.status().mode == LinkMode.TEACH).run(report)
        except (DemonstratorError, ValueError) as exc:
            app.end_failed_demonstration(episode_id, f"the demonstration failed: {exc}")
            raise UserError(f"the scripted demonstration failed: {exc}; episode {episode_id} is kept, flagged "
                            "and left out of imitation and exports") from None
        if app.client.status().mode == LinkMode.STOPPED:
            app.end_failed_demonstration(episode_id, "the e-stop latched during the demonstration")
            info = app.estop_info()
            app.message = "the demonstration latched the e-stop" + (f" ({info.why}, by {info.who})" if info else "")
            raise UserError(f"{app.message}; episode {episode_id} is kept and flagged: reset the e-stop to go on")
        outcome = (summary.get("stroke") or {}).get("outcome", "none")
        row = app.store.get_episode(episode_id)
        app.store.label_episode(episode_id, row.name, tags=list(row.tags) + ["scripted", f"stroke:{outcome}"])
        info = app.stop_recording()
        app.set_mode("hold")
        return info

    def stroke_runner(self, app, board: str, seed: int, state_dir):
        """The runner of a session's strokes on the emulated board (its surface kept under ``state_dir``)."""
        from appliance.trials.emulator_runner import EmulatorStrokeRunner

        return EmulatorStrokeRunner(app, board, seed=seed, state_dir=state_dir)


class DemonstratorProgress:
    """The scripted demonstrator's ``(phase, fraction of the phase)`` as one rising fraction of the
    whole demonstration for ``progress(fraction, message)`` (carry and set down, the stroke, the lift)."""

    SPANS = {"carry": (0.0, 0.2), "set down": (0.2, 0.25), "stroke": (0.25, 0.9), "lift": (0.9, 1.0),
             "done": (1.0, 1.0)}

    def __init__(self, progress):
        self._progress = progress
        self.fraction = 0.0

    def __call__(self, phase: str, fraction: float) -> None:
        low, high = self.SPANS.get(phase, (self.fraction, self.fraction))
        self.fraction = max(self.fraction, low + (high - low) * min(max(float(fraction), 0.0), 1.0))
        self._progress(self.fraction, phase)
