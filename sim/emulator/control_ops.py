"""The operations of the emulator's control channel (sim/control.py): one table, op name -> handler.

Each entry carries the one line that documents it; ``control_ops_doc()`` turns the table into the op
list of sim/control.py's docstring (a test keeps the two equal). ``serve_control_request`` is the
handler the emulator's ControlServer calls; requests are served between FRI cycles, never inside
one, so a table look-up per request costs the cycle nothing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from sim.control import ControlRequestError
from sim.faults import FaultConfig
from sim.planing_emulation import PLANING_OPS, handle_planing_request
from sim.task_emulation import TASK_OPS, TaskEmulationError, handle_task_request

Emulator = Any  # sim.emulator.emulator.Emulator: it imports this table, so it is not imported here


@dataclass(frozen=True)
class ControlOp:
    """One control-channel operation."""

    name: str
    doc: str  # one line: what it does, what it returns
    serve: Callable[[Emulator, dict], Any]  # (emulator, request) -> the JSON result
    operator: bool = False  # a black box's operator port serves it too (a person's hands on the plane)


CONTROL_OPS: dict[str, ControlOp] = {}


def _op(name: str, doc: str, operator: bool = False):
    def register(serve: Callable[[Emulator, dict], Any]):
        CONTROL_OPS[name] = ControlOp(name, doc, serve, operator)
        return serve
    return register


def _vector(value, n: int, name: str) -> list[float]:
    try:
        out = [float(v) for v in value]
    except TypeError:
        raise ControlRequestError(f"{name} must be a list of {n} numbers") from None
    if len(out) != n:
        raise ControlRequestError(f"{name} must have {n} values, got {len(out)}")
    return out


def _hand_state(emulator: Emulator) -> dict:
    p, hand = emulator.physics, emulator.hand
    return {
        "sim_time_s": emulator.krc.sim_time_s,
        "tcp_pose": np.asarray(p.tcp_pose(), dtype=float).tolist(),
        "contact_normal_force_n": float(p.contact_normal_force_n()),
        "programme": hand.programme_state() if hand is not None else None,
    }


@_op("ping", "the KRC's FRI address, its remote and whether it runs in lockstep", operator=True)
def _ping(emulator: Emulator, req: dict) -> dict:
    return {"fri_port": emulator.fri_address[1], "remote": list(emulator.remote), "lockstep": emulator.config.lockstep}


@_op("push", 'apply "force_n", "torque_nm" (N, Nm, world frame) at model "site" until cleared', operator=True)
def _push(emulator: Emulator, req: dict) -> None:
    if not isinstance(req.get("site"), str):
        raise ControlRequestError('push needs a string "site"')
    force = _vector(req.get("force_n", (0, 0, 0)), 3, "force_n")
    torque = _vector(req.get("torque_nm", (0, 0, 0)), 3, "torque_nm")
    emulator.physics.apply_external_wrench(req["site"], np.array(force), np.array(torque))


@_op("clear_push", "remove the external wrench of push", operator=True)
def _clear_push(emulator: Emulator, req: dict) -> None:
    emulator.physics.clear_external_wrench()


@_op("hand_set", "set the virtual demonstrator's hand (EmulatedHand.set); returns hand_state", operator=True)
def _hand_set(emulator: Emulator, req: dict) -> dict:
    emulator.emulated_hand().set(req)
    return _hand_state(emulator)


@_op("hand_programme", "run a programme of hand moves (EmulatedHand.run_programme); returns hand_state", operator=True)
def _hand_programme(emulator: Emulator, req: dict) -> dict:
    emulator.emulated_hand().run_programme(req)
    return _hand_state(emulator)


@_op("hand_state", "emulator time, TCP pose, contact normal force (N) and the hand's programme", operator=True)
def _hand_state_op(emulator: Emulator, req: dict) -> dict:
    return _hand_state(emulator)


@_op("truth", "the true simulated state (joints, TCP pose, contact force, F/T) and the KRC's state")
def _truth(emulator: Emulator, req: dict) -> dict:
    return emulator.truth()


@_op("set_fault", 'fault injection (FaultConfig fields) on "path" "msr", "cmd" or "both"; returns the settings')
def _set_fault(emulator: Emulator, req: dict) -> dict:
    settings = {k: v for k, v in req.items() if k not in ("id", "op", "path")}
    config = FaultConfig.from_dict(settings)
    emulator.set_faults(req.get("path", "both"), config)
    return config.to_dict()


@_op("set_power", 'switch the drives on or off ("on", default true)')
def _set_power(emulator: Emulator, req: dict) -> None:
    emulator.krc.set_power(bool(req.get("on", True)))


@_op("stats", "the run's counters, link grading and cycle timing")
def _stats(emulator: Emulator, req: dict) -> dict:
    return emulator.stats()


@_op("shutdown", "stop the emulator after this cycle")
def _shutdown(emulator: Emulator, req: dict) -> None:
    emulator.request_stop()


_PLANING_DOCS = {
    "planing_begin": 'arm a stroke on "board" ("A".."D"; "seed", "stroke_seed", ...); returns the board\'s state',
    "planing_end": "end the stroke now; returns its result summary",
    "scale_read": "one reading (g) of the lab scale (the chips of the last finished stroke)",
    "board_state": "the stroke state and a summary of a board's surface",
    "board_save": 'save a board\'s surface to "path" (.npz); returns the path',
}


def _planing_op(op: str) -> Callable[[Emulator, dict], Any]:
    def serve(emulator: Emulator, req: dict) -> Any:
        return handle_planing_request(emulator.planing_emulation(), op, req)
    return serve


for _name in PLANING_OPS:  # served by sim/planing_emulation.py
    CONTROL_OPS[_name] = ControlOp(_name, _PLANING_DOCS[_name], _planing_op(_name))

_TASK_DOCS = {
    "task_begin": 'put a skill task\'s ball on the arm ("task", "parameter" cm, "environment", "seed", "duration_s")',
    "task_end": "stop the task's ball; its rollout's reward, success and info (scored as in-process)",
    "task_state": "the task rollout: task, parameter, cycles recorded, the ball's position (m)",
}


def _task_op(op: str) -> Callable[[Emulator, dict], Any]:
    def serve(emulator: Emulator, req: dict) -> Any:
        try:
            return handle_task_request(emulator.task_emulation(), op, req)
        except (TaskEmulationError, TypeError, ValueError) as exc:
            raise ControlRequestError(str(exc)) from None
    return serve


for _name in TASK_OPS:  # served by sim/task_emulation.py
    CONTROL_OPS[_name] = ControlOp(_name, _TASK_DOCS[_name], _task_op(_name))

#: What a black box's operator port serves: a person's hands on the plane (sim/emulated_hand.py EmulatedHand).
OPERATOR_OPS = tuple(name for name, op in CONTROL_OPS.items() if op.operator)


def serve_control_request(emulator: Emulator, req: dict) -> Any:
    """Serve one control request (a JSON object with a string "op"); raises ControlRequestError."""
    op = req["op"]
    if emulator.operator_only and op not in OPERATOR_OPS:
        raise ControlRequestError(f"the operator's hands do {', '.join(OPERATOR_OPS)} only, not {op!r}")
    entry = CONTROL_OPS.get(op)
    if entry is None:
        raise ControlRequestError(f"unknown op {op!r}; known: {', '.join(CONTROL_OPS)}")
    return entry.serve(emulator, req)


def control_ops_doc(indent: str = "    ") -> str:
    """The op list of the control channel's documentation, one line per op."""
    width = max(len(name) for name in CONTROL_OPS)
    return "\n".join(f"{indent}{'*' if op.operator else ' '} {op.name:<{width}}  {op.doc}" for op in CONTROL_OPS.values())
