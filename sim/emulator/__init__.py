"""The emulator: the emulated KRC on a UDP socket, the ATI sensor on a
socketcand CAN bus, the lab balance on a pseudo-terminal, plus its control channel.

    python -m sim.emulator --remote HOST:PORT [--cycle-ms 1] [--scene NAME]
                           [--lockstep] [--control-port P] [--duration S]
                           [--black-box --board A [--board-seed N] [--board-state FILE]] ...

Black box (``--black-box``): only what a lab has, FRI over UDP, the F/T
sensor on the CAN bus and the balance's serial line; no control channel. The
planing scene's board is clamped on the bench (sim/planing_emulation.py
``clamp``): a stroke begins whenever the sole touches it, and its chips go to
the balance's tray. Nothing tells the client where the board lies.

One concept per module:

    config.py       EmulatorConfig, the settings of one run, checked when made
    emulator.py     Emulator: its sockets and devices, addresses and reports
    cycle.py        its cycle loops, real time and lockstep (single-threaded: FRI
                    commands, delayed datagrams of the fault paths and control
                    requests all served from one select() between sends)
    cycle_timing.py the timing rings the loops measure themselves with
    control_ops.py  the control channel's ops, a table that documents itself
    process.py      EmulatorProcess, the emulator in a process of its own
    cli.py          the command line (``python -m sim.emulator``, ``appliance emulator``)
"""
from sim.emulator.cli import add_emulator_arguments, config_from_args, run_from_args
from sim.emulator.config import DEFAULT_REMOTE, SCENES, EmulatorConfig, EmulatorError
from sim.emulator.emulator import Emulator
from sim.emulator.process import EmulatorProcess

__all__ = ["DEFAULT_REMOTE", "SCENES", "Emulator", "EmulatorConfig", "EmulatorError", "EmulatorProcess",
           "add_emulator_arguments", "config_from_args", "run_from_args"]
