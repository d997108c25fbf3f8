"""The cutting model inside the emulator: planing strokes on the MuJoCo board, chips on the scale.

MuJoCo gives the plane's motion and the sole-board contact force; this module
runs sim/planing's cutting model on them while a stroke is active and pushes
back on the plane with what the blade does:

* ``begin`` arms one stroke on a preset board (boards persist in the emulator
  process, keyed by preset and seed: the next stroke meets the surface the
  last one left). The stroke starts when the sole touches the board
  (contact normal force above ``TOUCH_FORCE_N``).
* ``before_cycle`` (called by the emulator once per FRI cycle, before the
  physics steps) reads the blade's position along the grain, its speed and
  the contact normal force, calls ``PlaningStroke.cutting_force_n`` and applies
  ``-resistance`` along the grain plus the pull-in toward the board at the
  "tcp" site (sole bottom, under the iron) through the physics' external
  wrench, so the arm, its torque sensing and the F/T sensor all feel it.
* The stroke ends when the plane is lifted (contact below ``LIFT_FORCE_N`` with
  the sole ``LIFT_HEIGHT_M`` above the board for ``LIFT_CYCLES`` cycles; a bounce
  does not end it), after ``LOST_CONTACT_CYCLES`` without contact, when the recording buffer is full, or on ``end``;
  then ``PlaningStroke.finish`` evaluates it, lowers the board's surface and
  the chips go on the emulated lab scale.

Board frame: the MuJoCo board geom "board" is the bench; its long horizontal
axis is the grain (+ direction = the scene's positive axis, where the plane's
toe points at the home pose). A preset board (sim/planing/board.py) is
centred on the geom: ``along_m = 0`` at ``centre - length / 2``, ``across_m``
from the centre line. The contact force passed to the model is the measured
sole-board normal force minus the pull-in applied in the previous cycle
(the model's calibration assumes the force without the blade's own pull),
through a first-order lag whose time constant is the longer of 10 ms and
the time the blade takes to travel 8 mm (``NORMAL_FORCE_LAG_S``,
``NORMAL_FORCE_RELAXATION_M``): the depth of cut follows the force over the
blade's travel, so a plane at rest keeps the force it had.

Costs per cycle: nothing when idle, one contact read while armed, about
10 us while cutting (the model call and one external-wrench update). Once
per stroke, ``begin`` (about 2 ms: the stroke's random draws and surface
reference) runs in a control request and ``finish`` (about 1 ms) runs in the
cycle at lift-off, while the plane is in the air.
"""
from __future__ import annotations

import enum
import threading
from pathlib import Path

import numpy as np

from sim.board_placement import BoardPlacement
from sim.board_surface_file import board_surface_bytes, load_board_surface, save_board_surface, write_atomically
from sim.planing import (Board, EmulatedScale, PlaningInputError, PlaningStroke, StrokeResult, begin_stroke,
                         make_board, preset)
from sim.planing_control import PlaningControl
from sim.planing_errors import PlaningEmulationError

TOUCH_FORCE_N = 0.5
LIFT_FORCE_N = 0.5
LIFT_HEIGHT_M = 0.002  # the sole this far above the board top counts as lifted
LIFT_CYCLES = 20
#: A board clamped on the bench (``clamp``): a stroke begins only when the sole, on the board,
#: also moves along the grain this fast. A plane set down and held still cuts nothing (the
#: blade needs travel), and the model, run at rest under load, would dig in.
CLAMPED_START_SPEED_M_S = 0.01
LOST_CONTACT_CYCLES = 1000  # or this long without contact at any height (pushed off the board)
MAX_STROKE_S = 30.0
WRENCH_SITE = "tcp"
#: The resistance is applied one step late (explicitly): near rest its slope
#: (the model's tanh regularisation) would be a damper stiff enough to reverse
#: the plane within one step and make it chatter, so it is capped at this
#: fraction of the rate that stops the plane's apparent mass along the grain in one step.
RESISTANCE_STEP_FRACTION = 0.25
APPARENT_MASS_EVERY_CYCLES = 10
#: The normal force reaches the blade through a first-order lag: the depth of
#: cut follows the force over the blade's travel, not within one step. Without
#: it the resistance (several times the normal force) and the arm's coupling of
#: along-grain force into the contact close a one-step loop that oscillates.
NORMAL_FORCE_LAG_S = 0.010
#: ... and over the blade's travel: the sole seats the blade into a new depth only
#: as it moves on, so the force relaxes over this much travel when that takes
#: longer than NORMAL_FORCE_LAG_S (slow motion; frozen at rest). Without it a
#: force that rises while the plane is still at rest, or the spike of a few
#: milliseconds MuJoCo's rigid contact gives when the rocking plane lands
#: again near the stroke's end, reads as a sustained push on a slow plane and
#: jams the blade (the model digs in at low speed), which the in-process
#: runner (the commanded force, no contact dynamics) never sees.
NORMAL_FORCE_RELAXATION_M = 0.008


class StrokeState(enum.Enum):
    IDLE = "idle"  # no stroke armed
    ARMED = "armed"  # waiting for the sole to touch the board
    CUTTING = "cutting"  # the sole is on the board: the model runs every cycle
    FINISHED = "finished"  # evaluated; the chips are on the scale


def stroke_result_summary(result: StrokeResult) -> dict:
    """The JSON-friendly scalars of a StrokeResult (no per-sample profiles)."""
    return {
        "chips_mass_g": float(result.chips_mass_g),
        "removed_volume_mm3": float(result.removed_volume_mm3),
        "engaged_fraction": float(result.engaged_fraction),
        "stalled": bool(result.stalled),
        "stall_position_m": None if result.stall_position_m is None else float(result.stall_position_m),
        "rode_over": bool(result.rode_over),
        "slipped": bool(result.slipped),
        "cut_length_m": float(result.cut_length_m),
        "mean_depth_mm": float(result.mean_depth_mm),
        "blade_projection_mm": float(result.blade_projection_mm),
        "outcome": result.outcome,
        "peak_resistance_n": float(np.abs(result.resistance_profile_n).max(initial=0.0)),
    }


class PlaningEmulation:
    """The planing strokes of one emulator: boards, the stroke in progress, the lab scale."""

    def __init__(self, physics, placement: BoardPlacement | None = None, scale_seed: int = 0,
                 max_stroke_s: float = MAX_STROKE_S, pan=None) -> None:
        self.physics = physics
        self.placement = placement or BoardPlacement.from_physics(physics)
        self.scale = EmulatedScale(seed=scale_seed)
        self.pan = pan  # sim.planing.balance.BalancePan: the lab balance's pan, when the emulator serves one
        self.clamped: tuple[str, int] | None = None  # see clamp()
        self.clamped_state_path: str | None = None
        self._writer: threading.Thread | None = None
        self.boards: dict[tuple[str, int], Board] = {}
        self.state = StrokeState.IDLE
        self.strokes_finished = 0
        self.last_result: dict | None = None
        self._stroke: PlaningStroke | None = None
        self._board_key: tuple[str, int] | None = None
        self._tcp_site = physics.model.site(WRENCH_SITE).id
        self._tcp_xpos = physics.data.site_xpos[self._tcp_site]
        nv = physics.model.nv
        self._jacp = np.zeros((3, nv))
        self._jac_along = np.zeros((1, nv))
        self._minv_jac = np.zeros((1, nv))
        self._max_damping = 0.0  # N per (m/s): the resistance cap's slope
        self._mass_countdown = 0
        self._along = np.asarray(self.placement.along_axis, dtype=float)
        self._across = np.asarray(self.placement.across_axis, dtype=float)
        self._up = np.asarray(self.placement.up_axis, dtype=float)
        self._centre = np.asarray(self.placement.centre_m, dtype=float)
        self._origin = self._centre
        capacity = int(max_stroke_s * 1000.0) + 1
        self._t = np.zeros(capacity)
        self._x = np.zeros(capacity)
        self._y = np.zeros(capacity)
        self._v = np.zeros(capacity)
        self._n = np.zeros(capacity)
        self._count = 0
        self._force = np.zeros(3)
        self._zero3 = np.zeros(3)
        self._wrench_applied = False
        self._last_pull_in = 0.0
        self._normal_lagged = 0.0
        self._x_prev = 0.0
        self._t_prev = 0.0
        self._low_cycles = 0
        self._peak_normal = 0.0
        self._armed_at: tuple[float, float] | None = None  # (sim time, along) of the last armed cycle
        self._stroke_info: dict = {}
        self._stroke_seed: int | None = None
        self._scale_seed = int(scale_seed)

    # ----- a board clamped on the bench (black-box mode) ----------------------

    def clamp(self, board: str, seed: int = 0, state_path: str | None = None) -> dict:
        """Clamp preset ``board`` on the bench for good: every time the sole touches it a
        stroke begins, every lift ends it (the chips go to the tray), no request needed.
        ``state_path``: the board's surface is loaded from it if it exists and saved to it
        after every stroke (written by a thread, atomically), so a board survives restarts."""
        self.clamped = (preset(board).name, _int_arg("seed", seed))
        self.clamped_state_path = state_path
        return self.begin(*self.clamped, state_path=state_path)

    def _after_clamped_stroke(self) -> None:
        board = self.board(*self.clamped)
        if self.clamped_state_path is not None:
            if self._writer is not None:
                self._writer.join()
            data = board_surface_bytes(board)
            self._writer = threading.Thread(target=write_atomically, args=(self.clamped_state_path, data),
                                            name="board-state-writer", daemon=True)
            self._writer.start()
        self.begin(*self.clamped)

    def flush(self) -> None:
        """Wait for the last board-state write."""
        if self._writer is not None:
            self._writer.join()

    # ----- requests (control channel) --------------------------------------

    @property
    def active(self) -> bool:
        """True while the hook has work to do (a stroke armed or cutting)."""
        return self.state is StrokeState.ARMED or self.state is StrokeState.CUTTING

    def board(self, name: str, seed: int = 0) -> Board:
        """The persistent board of preset ``name`` with grain ``seed`` (made on first use)."""
        key = (preset(name).name, int(seed))
        if key not in self.boards:
            self.boards[key] = make_board(key[0], seed=key[1])
        return self.boards[key]

    def begin(self, board: str, seed: int = 0, stroke_seed: int | None = None,
              blade_projection_mm: float | None = None, lane_across_m: float = 0.0,
              fresh_board: bool = False, state_path: str | None = None) -> dict:
        """Arm one stroke on ``board`` (preset "A".."D", grain ``seed``); returns the board's state.

        ``stroke_seed`` draws the stroke's randomness and the scale's reading
        noise of its chips (default: the board's own stroke generator and the
        scale's, so a sequence of strokes is reproducible from the board seed;
        a session seeds every stroke from its seed and the stroke's index). ``fresh_board`` replaces the board by a new one;
        ``state_path`` loads the board's surface saved by ``save_board`` when
        the file exists. A stroke still cutting is ended first.
        """
        spec = preset(board)
        key = (spec.name, _int_arg("seed", seed))
        if self.state is StrokeState.CUTTING:
            self._finish()
        if fresh_board:
            self.boards.pop(key, None)
        target = self.board(*key)
        if state_path is not None and Path(state_path).exists():
            load_board_surface(target, state_path)
        blade = spec.blade_projection_mm if blade_projection_mm is None else float(blade_projection_mm)
        seed_arg = None if stroke_seed is None else _int_arg("stroke_seed", stroke_seed)
        self._stroke = begin_stroke(target, blade, seed=seed_arg, lane_across_m=float(lane_across_m))
        self._stroke_seed = seed_arg
        self._board_key = key
        self._origin = self._centre - 0.5 * target.length_m * self._along
        self._clear_wrench()
        self._count = 0
        self._low_cycles = 0
        self._mass_countdown = 0
        self._last_pull_in = 0.0
        self._normal_lagged = 0.0
        self._peak_normal = 0.0
        self._armed_at: tuple[float, float] | None = None
        self.last_result = None
        self.state = StrokeState.ARMED
        return self.board_state()

    def end(self) -> dict:
        """End the stroke now (if it is still armed or cutting) and return its result summary."""
        if self.state is StrokeState.IDLE:
            raise PlaningEmulationError("no stroke was begun: send planing_begin first")
        if self.active:
            self._finish()
        return dict(self.last_result)

    def read_scale_g(self) -> float:
        """One reading (g) of the emulated lab scale (the chips of the last finished stroke)."""
        return self.scale.read_g()

    def board_state(self, board: str | None = None, seed: int | None = None) -> dict:
        """The stroke state and a summary of a board's surface (default: the board of the last stroke)."""
        if board is None and self._board_key is None:
            return {"stroke_state": self.state.value, "board": None, "strokes_finished": self.strokes_finished}
        key = self._board_key if board is None else (preset(board).name, _int_arg("seed", seed or 0))
        target = self.board(*key)
        removed = target.removed_depth_mm()
        return {
            "stroke_state": self.state.value,
            "board": key[0],
            "seed": key[1],
            "length_m": target.length_m,
            "width_m": target.width_m,
            "strokes_cut": target.strokes_cut,
            "strokes_finished": self.strokes_finished,
            "removed_volume_mm3": float(np.sum(removed * np.diff(target.row_edges_m)[:, None])
                                        * target.cell_along_m * 1e6),
            "max_removed_depth_mm": float(removed.max()),
            "near_end_world_m": (self._centre - 0.5 * target.length_m * self._along).tolist(),
            "along_axis": self._along.tolist(),
            "up_axis": self._up.tolist(),
        }

    def save_board(self, path: str, board: str | None = None, seed: int | None = None) -> str:
        """Save a board's surface (default: the last stroke's) to ``path`` (.npz, atomic); returns the path."""
        if board is None and self._board_key is None:
            raise PlaningEmulationError("no board in use yet: name one (board, seed) or begin a stroke")
        key = self._board_key if board is None else (preset(board).name, _int_arg("seed", seed or 0))
        save_board_surface(self.board(*key), path)
        return str(path)

    # ----- the per-cycle hook ---------------------------------------------------

    def before_cycle(self) -> None:
        """Run the cutting model on the last step's state and apply its forces for the next step(s)."""
        contact = self.physics.contact_normal_force_n()
        if self.state is StrokeState.ARMED:
            if self.clamped is not None and not self._moving_along():
                return
            if contact < TOUCH_FORCE_N:
                return
            self.state = StrokeState.CUTTING
            self._x_prev = self._along_m()
            self._t_prev = self.physics.data.time - self.physics.dt_s
        t = self.physics.data.time
        x = self._along_m()
        dt = t - self._t_prev
        speed = (x - self._x_prev) / dt if dt > 0.0 else 0.0
        x_prev = self._x_prev
        self._x_prev, self._t_prev = x, t
        measured = contact - self._last_pull_in
        if measured < 0.0:
            measured = 0.0
        # first order, time constant max(NORMAL_FORCE_LAG_S, NORMAL_FORCE_RELAXATION_M / |speed|)
        normal = self._normal_lagged + (measured - self._normal_lagged) * _force_gain(dt, abs(x - x_prev))
        self._normal_lagged = normal
        i = self._count
        if dt > 0.0:  # time must increase strictly for finish()
            self._t[i] = t
            self._x[i] = x
            self._y[i] = self._across_m()
            self._v[i] = speed
            self._n[i] = normal
            self._count = i + 1
        if normal > self._peak_normal:
            self._peak_normal = normal
        resistance, pull_in = self._stroke.cutting_force_n(x, normal, speed)
        self._last_pull_in = pull_in
        if resistance != 0.0:
            if self._mass_countdown <= 0:
                self._update_max_damping(dt)
            self._mass_countdown -= 1
            cap = self._max_damping * abs(speed)
            if resistance > cap:
                resistance = cap
            elif resistance < -cap:
                resistance = -cap
        if resistance != 0.0 or pull_in != 0.0:
            force = self._force
            force[:] = self._along
            force *= -resistance
            force -= pull_in * self._up
            self.physics.apply_external_wrench(WRENCH_SITE, force, self._zero3)
            self._wrench_applied = True
        elif self._wrench_applied:
            self._clear_wrench()
        if contact < LIFT_FORCE_N:
            self._low_cycles += 1
            if self._low_cycles >= LOST_CONTACT_CYCLES or (
                    self._low_cycles >= LIFT_CYCLES and self._height_m() > LIFT_HEIGHT_M):
                self._finish()
                return
        else:
            self._low_cycles = 0
        if self._count >= self._t.size:
            self._finish()

    # ----- internals ----------------------------------------------------------------

    def _moving_along(self) -> bool:
        """Armed on a clamped board: is the tool moving along the grain at CLAMPED_START_SPEED_M_S?"""
        t, x = self.physics.data.time, self._along_m()
        last = self._armed_at
        self._armed_at = (t, x)
        return last is not None and t > last[0] and abs(x - last[1]) / (t - last[0]) >= CLAMPED_START_SPEED_M_S

    def _along_m(self) -> float:
        p, o, a = self._tcp_xpos, self._origin, self._along
        return float((p[0] - o[0]) * a[0] + (p[1] - o[1]) * a[1] + (p[2] - o[2]) * a[2])

    def _across_m(self) -> float:
        p, c, a = self._tcp_xpos, self._centre, self._across
        return float((p[0] - c[0]) * a[0] + (p[1] - c[1]) * a[1] + (p[2] - c[2]) * a[2])

    def _update_max_damping(self, dt_s: float) -> None:
        import mujoco

        model, data = self.physics.model, self.physics.data
        mujoco.mj_jacSite(model, data, self._jacp, None, self._tcp_site)
        np.matmul(self._along, self._jacp, out=self._jac_along[0])
        mujoco.mj_solveM(model, data, self._minv_jac, self._jac_along)
        inverse_mass = float(self._minv_jac[0] @ self._jac_along[0])
        step = dt_s if dt_s > 0.0 else self.physics.dt_s
        self._max_damping = RESISTANCE_STEP_FRACTION / (max(inverse_mass, 1e-9) * step)
        self._mass_countdown = APPARENT_MASS_EVERY_CYCLES

    def _height_m(self) -> float:
        p, c, u = self._tcp_xpos, self._centre, self._up
        return float((p[0] - c[0]) * u[0] + (p[1] - c[1]) * u[1] + (p[2] - c[2]) * u[2])

    def _clear_wrench(self) -> None:
        if self._wrench_applied:
            self.physics.clear_external_wrench(WRENCH_SITE)
            self._wrench_applied = False
        self._last_pull_in = 0.0

    def _finish(self) -> None:
        self._clear_wrench()
        n = self._count
        key = self._board_key
        info = {"board": key[0], "seed": key[1], "samples": n}
        if n >= 2:
            x = self._x[:n]
            result = self._stroke.finish(self._t[:n], x, np.clip(self._y[:n], -0.5, 0.5), self._v[:n], self._n[:n])
            summary = stroke_result_summary(result)
            info.update(duration_s=float(self._t[n - 1] - self._t[0]), start_along_m=float(x[0]),
                        end_along_m=float(x[-1]), max_along_m=float(x.max()),
                        peak_normal_force_n=float(self._n[:n].max()))
        else:  # the sole never stayed on the board: nothing cut
            summary = {"chips_mass_g": 0.0, "removed_volume_mm3": 0.0, "engaged_fraction": 0.0, "stalled": False,
                       "stall_position_m": None, "rode_over": True, "slipped": False, "cut_length_m": 0.0,
                       "mean_depth_mm": 0.0, "blade_projection_mm": self._stroke.blade_projection_mm,
                       "outcome": "no_contact", "peak_resistance_n": 0.0}
        summary.update(info)
        # a stroke of a given seed gets the same reading noise whatever ran before it
        self.scale.place(summary["chips_mass_g"],
                         None if self._stroke_seed is None else [self._scale_seed, self._stroke_seed, 0x5CA1E])
        if self.pan is not None:
            self.pan.collect(summary["chips_mass_g"])
        self.strokes_finished += 1
        summary["stroke_number"] = self.strokes_finished
        self.last_result = summary
        self._stroke = None
        self.state = StrokeState.FINISHED
        if self.clamped is not None and key == self.clamped:
            self._after_clamped_stroke()


def _force_gain(dt_s: float, travel_m: float) -> float:
    """Gain dt / (tau + dt) of the normal-force lag, tau = max(NORMAL_FORCE_LAG_S, RELAXATION_M / speed).

    Multiplied through by the travel so that a plane at rest (travel 0) gives 0 without a division.
    """
    if dt_s <= 0.0 or travel_m <= 0.0:
        return 0.0
    tau_travel = max(NORMAL_FORCE_LAG_S * travel_m, NORMAL_FORCE_RELAXATION_M * dt_s)
    return dt_s * travel_m / (tau_travel + dt_s * travel_m)


def _int_arg(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise PlaningEmulationError(f"{name} must be an integer, got {value!r}")
    return int(value)


def handle_planing_request(emulation: PlaningEmulation, op: str, req: dict):
    """Serve one planing op of the emulator's control channel; returns the JSON result."""
    if op == "planing_begin":
        if not isinstance(req.get("board"), str):
            raise PlaningEmulationError('planing_begin needs a string "board" ("A".."D")')
        return emulation.begin(req["board"], seed=req.get("seed", 0), stroke_seed=req.get("stroke_seed"),
                               blade_projection_mm=req.get("blade_projection_mm"),
                               lane_across_m=float(req.get("lane_across_m", 0.0)),
                               fresh_board=bool(req.get("fresh_board", False)), state_path=req.get("state_path"))
    if op == "planing_end":
        return emulation.end()
    if op == "scale_read":
        return emulation.read_scale_g()
    if op == "board_state":
        return emulation.board_state(req.get("board"), req.get("seed"))
    if op == "board_save":
        if not isinstance(req.get("path"), str):
            raise PlaningEmulationError('board_save needs a string "path"')
        return emulation.save_board(req["path"], req.get("board"), req.get("seed"))
    raise PlaningEmulationError(f"unknown planing op {op!r}")


PLANING_OPS = ("planing_begin", "planing_end", "scale_read", "board_state", "board_save")


# BoardPlacement, PlaningControl, PlaningEmulationError and the board surface files have their own
# modules (sim/board_placement.py, planing_control.py, planing_errors.py, board_surface_file.py);
# their users import them from here as before.
__all__ = ["BoardPlacement", "PLANING_OPS", "PlaningControl", "PlaningEmulation", "PlaningEmulationError",
           "PlaningInputError", "StrokeState", "handle_planing_request", "load_board_surface",
           "save_board_surface", "stroke_result_summary"]
