"""The cutting (chip) model of the planing emulator, on top of MuJoCo's sole-board contact.

MuJoCo has no material removal: the simulation gives the plane's motion and
the normal contact force between sole and board; this module decides what
the blade does with them. Two entry points share one set of formulas:

* ``PlaningStroke.cutting_force_n(along_m, normal_force_n, speed_m_s)``, called
  by the emulator every 1 ms, returns the blade's along-grain resistance (to
  apply opposing the motion) and its pull toward the board. The sole's
  friction is NOT included: MuJoCo's contact already has it (0.3 in
  sim/models/scene_planing.xml).
* ``PlaningStroke.finish(...)`` (or ``cut_stroke``) takes the whole stroke as
  arrays and returns a ``StrokeResult``: depth of cut, resistance profile,
  engagement / ride-over / stall, removed volume and chips mass; it also
  lowers the board's surface where the blade cut.

Facts (HARDWARE.md section 3): cutting resistance Fc = k b sqrt(h) (Ettelt
1987; k in N/mm^1.5, b the cut width and h the chip thickness in mm); the
blade pulls the plane toward the board by 4.5-13 N per 25 mm of shaving
width; the sole references the surface, so the depth is set by the blade's
projection, and the normal force decides whether the blade stays engaged.

THE FORCE -> CHIP RELATION IS THIS EMULATOR'S OWN MODEL. No public data relate
chip mass to the downward force on a hand plane (HARDWARE.md says so). The
model below is built to have the qualitative behaviour the thesis describes
(ride-over when pressed too little, stall when pushed too hard, a stochastic
outcome of one and the same policy) and is calibrated only against the chip
masses of the thesis' Table 3.1; its constants are not measurements.

The model, per sample (depth h in mm, forces in N):

* seat force ``N_seat = seat_force_ratio * k_local * b * sqrt(h_set)``: the
  normal force that keeps the sole seated against the blade's thrust, taken
  proportional to the nominal cutting force (harder grain needs more);
* engagement ``e = 1 - exp(-(max(N - ride_over_ratio * N_seat, 0) / N_seat) ** p)``:
  0 below the ride-over force (the plane skates), 1 when firmly seated;
* digging: beyond ``N_dig = dig_onset_ratio * N_seat * support * speed_factor``
  the blade digs in, ``h_dig = h_set * dig_gain * (N - N_dig) / N_dig``; the
  onset is lower where the sole hangs off the board (``support``, the fraction
  of its length on the board) and when the plane moves slowly (start and end
  of a stroke);
* intended depth (the blade's projection below the sole actually reached)
  ``h_i = h_set * e * depth_scale + h_dig``, where ``depth_scale`` carries the
  per-stroke randomness (blade setting settling, chatter along the stroke,
  occasional slips); depth of cut ``h = clip(h_i - gap, 0, max_removal_ratio * h_i)``
  with ``gap`` the surface left by earlier strokes (below); resistance
  ``Fc = k_local * b * sqrt(h)``; pull-in ``pull_in_n_per_25mm * b / 25 * sqrt(h / 0.1)``;
* stall: the mouth clogs when ``h_i`` exceeds ``jam_depth_ratio * h_set`` (a
  per-stroke random threshold, log-normal spread ``jam_depth_spread``) or the
  resistance exceeds ``max_cutting_resistance_n``; the blade cuts nothing more
  in that stroke and holds the plane with ``jam_hold_ratio`` times the
  resistance at the jam until the normal force falls below the ride-over
  force (lifted).

Surface reference: the sole is taken to bear on a local quadratic fit
(Savitzky-Golay over ``bearing_length_m``) of the across-median of the surface
under the blade. Features shorter than that (chatter marks, the ledge a stall
leaves) stand proud of the reference and are shaved deeper, or lie below it
and are skipped; smooth shapes such as the trough that repeated strokes dig
are followed. A rigid sole would bear on the highest points over its whole
length; with a robot replaying one stroke inside the board that makes the
ends of the trough stop all cutting after a few dozen strokes (correct for a
real plane, useless for a stationary learning benchmark), hence this choice;
a running mean instead of the quadratic fit has the same fault, more slowly.

Which force to pass: ``normal_force_n`` is the sole-board contact normal
force WITHOUT the blade's own pull-in. An emulator that applies the pull-in
this module returns should subtract it from the contact force it measures
before passing the force back (the calibration assumes so).

Stochasticity per stroke (seeded): the board's grain (hardness field that
changes with depth), a blade-depth factor, chatter (correlated along the
grain), rare slips (the plane skates over a stretch), and a small loss of
chips when they break (not all reach the scale).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import signal

from sim.planing.board import Board, PlaningInputError


@dataclasses.dataclass(frozen=True)
class PlaneGeometry:
    """The hand plane: blade width and the sole's extent ahead of (toe) and behind (heel) the blade, metres.

    Defaults follow the plane in sim/models/lwr4plus.xml (50 mm iron, 60 x 240 mm sole).
    """

    blade_width_m: float = 0.050
    toe_ahead_m: float = 0.135
    heel_behind_m: float = 0.105


@dataclasses.dataclass(frozen=True)
class CuttingParameters:
    """Constants of the emulator's cutting model (dimensionless unless the name says a unit).

    Ratios are relative to the seat force (``*_ratio`` of forces) or to the
    blade projection (``jam_depth_ratio``, ``max_removal_ratio``); spreads are
    log-normal or relative standard deviations. The jam threshold is relative
    because a woodworker sets the mouth for the shaving: about 1.5 times the
    projection. Calibrated against Table 3.1 (see tests/planing/test_calibration.py).
    """

    seat_force_ratio: float = 0.16
    engagement_exponent: float = 2.0
    ride_over_ratio: float = 0.10
    dig_onset_ratio: float = 1.8
    dig_gain: float = 1.0
    dig_low_speed_fraction: float = 0.5
    dig_speed_reference_m_s: float = 0.15
    dig_min_support: float = 0.3
    jam_depth_ratio: float = 1.45
    jam_depth_spread: float = 0.10
    max_cutting_resistance_n: float = 240.0
    jam_hold_ratio: float = 1.5
    stroke_depth_spread: float = 0.03
    chatter_spread: float = 0.06
    chatter_correlation_m: float = 0.015
    slip_probability: float = 0.06
    slip_length_range_m: tuple[float, float] = (0.03, 0.12)
    slip_engagement: float = 0.3
    chip_loss_max_fraction: float = 0.04
    bearing_length_m: float = 0.04
    max_removal_ratio: float = 2.0
    speed_regularisation_m_s: float = 0.005
    pull_in_n_per_25mm: float = 6.0


DEFAULT_PARAMETERS = CuttingParameters()
DEFAULT_PLANE = PlaneGeometry()


@dataclasses.dataclass
class StrokeResult:
    """What one stroke did. Per-sample arrays have the length of the stroke's input arrays.

    ``chips_mass_g``: removed volume x density at the board's moisture, less the
    few per cent of broken chips that miss the scale. ``engaged_fraction``: of
    the cells the blade travelled over on the board, the share where it removed
    more than a tenth of the blade projection. ``cut_length_m``: along-grain
    length where anything was removed. ``mean_depth_mm``: mean removed depth
    over the engaged cells. ``stall_position_m``: where the mouth clogged (None
    if it did not). ``rode_over``: the blade engaged on less than 5 % of the
    way without stalling (too little normal force). ``slipped``: the stroke had
    a stretch where the plane skated. ``resistance_profile_n``: the blade's
    along-grain resistance per sample, signed like the speed, sole friction
    excluded. ``depth_profile_mm``: depth of cut per sample.
    """

    chips_mass_g: float
    removed_volume_mm3: float
    engaged_fraction: float
    stalled: bool
    stall_position_m: float | None
    rode_over: bool
    slipped: bool
    cut_length_m: float
    mean_depth_mm: float
    blade_projection_mm: float
    resistance_profile_n: np.ndarray
    depth_profile_mm: np.ndarray

    @property
    def outcome(self) -> str:
        """"stalled", "rode_over" or "cut"."""
        if self.stalled:
            return "stalled"
        return "rode_over" if self.rode_over else "cut"


def _as_rng(seed: int | np.random.Generator | None, board: Board) -> np.random.Generator:
    if seed is None:
        return board.stroke_rng
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


class PlaningStroke:
    """One stroke in progress: the per-stroke random draws and the surface it meets.

    Create it (``begin_stroke``) before the stroke starts; call
    ``cutting_force_n`` every time step if an emulator applies the forces; call
    ``finish`` once with the recorded arrays to get the chips and cut the board.
    """

    def __init__(self, board: Board, blade_projection_mm: float, *,
                 seed: int | np.random.Generator | None = None, lane_across_m: float = 0.0,
                 params: CuttingParameters = DEFAULT_PARAMETERS,
                 plane: PlaneGeometry = DEFAULT_PLANE) -> None:
        blade = float(blade_projection_mm)
        if not math.isfinite(blade) or not 0.0 < blade <= 1.0:
            raise PlaningInputError(
                f"blade projection must be within (0, 1] mm, got {blade_projection_mm!r}")
        lane = float(lane_across_m)
        if not math.isfinite(lane) or abs(lane) > board.width_m / 2:
            raise PlaningInputError(
                f"lane across position {lane_across_m!r} m is off the board (half width {board.width_m / 2} m)")
        self.board = board
        self.blade_projection_mm = blade
        self.params = params
        self.plane = plane
        self.lane_across_m = lane
        rng = _as_rng(seed, board)

        overlap = board.row_overlap(np.array([lane]), plane.blade_width_m)[:, 0]
        row_width_mm = np.diff(board.row_edges_m) * 1000.0
        self.cut_width_mm = float(np.sum(overlap * row_width_mm))
        lane_rows = overlap > 0.5
        if not np.any(lane_rows):
            lane_rows = overlap > 0.0
        surface = board.surface_mm
        median = np.median(surface[lane_rows], axis=0)
        window = 2 * int(round(params.bearing_length_m / board.cell_along_m / 2)) + 1
        if window >= 5 and window <= median.size:
            self.reference_mm = signal.savgol_filter(median, window, 2, mode="nearest")
        else:
            self.reference_mm = median.copy()
        self.gap_mm = self.reference_mm - median

        weights = overlap / max(float(overlap.sum()), 1e-12)
        hardness = weights @ board.hardness_factor()
        self.k_cells = board.cutting_force_k * hardness
        self.seat_force_cells_n = (params.seat_force_ratio * self.k_cells * self.cut_width_mm
                                   * math.sqrt(blade))

        n = board.cells_along
        self.stroke_depth_factor = float(np.exp(params.stroke_depth_spread * rng.standard_normal()))
        corr_cells = params.chatter_correlation_m / board.cell_along_m
        rho = math.exp(-1.0 / corr_cells)
        innovations = rng.standard_normal(n) * math.sqrt(1.0 - rho * rho)
        start_value = rng.standard_normal()
        chatter = signal.lfilter([1.0], [1.0, -rho], innovations, zi=[rho * start_value])[0]
        scale = self.stroke_depth_factor * (1.0 + params.chatter_spread * chatter)
        self.slip_span_m: tuple[float, float] | None = None
        if rng.random() < params.slip_probability:
            length = rng.uniform(*params.slip_length_range_m)
            start = rng.uniform(0.0, max(board.length_m - length, 0.0))
            self.slip_span_m = (start, start + length)
            centres = board.cell_centres_m()
            scale = np.where((centres >= start) & (centres < start + length),
                             scale * params.slip_engagement, scale)
        self.depth_scale_cells = np.clip(scale, 0.0, None)
        self.jam_depth_mm = blade * params.jam_depth_ratio * float(
            np.exp(params.jam_depth_spread * rng.standard_normal()))
        self.chip_loss_fraction = float(rng.uniform(0.0, params.chip_loss_max_fraction))

        # Plain lists: indexing them is several times faster than numpy scalars.
        self._gap = self.gap_mm.tolist()
        self._k = self.k_cells.tolist()
        self._seat = self.seat_force_cells_n.tolist()
        self._scale = self.depth_scale_cells.tolist()
        self._inv_cell = 1.0 / board.cell_along_m
        self._last_cell = n - 1
        self._sole_length = plane.toe_ahead_m + plane.heel_behind_m
        self._pull_per_width = params.pull_in_n_per_25mm * self.cut_width_mm / 25.0
        self.online_jammed = False
        self.online_cut_disabled = False
        self.online_stall_position_m: float | None = None
        self._online_hold_n = 0.0
        self._online_max_along = -math.inf
        self._finished = False

    # --- shared formulas -----------------------------------------------------------

    def _support(self, along_m: np.ndarray) -> np.ndarray:
        lo = np.maximum(along_m - self.plane.heel_behind_m, 0.0)
        hi = np.minimum(along_m + self.plane.toe_ahead_m, self.board.length_m)
        return np.clip(hi - lo, 0.0, None) / self._sole_length

    def sample_terms(self, along_m: np.ndarray, normal_force_n: np.ndarray,
                     speed_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised model terms per sample: (intended depth mm, depth of cut mm, cutting resistance N).

        "Intended depth" is before the surface gap; all three are 0 off the board.
        Motion direction and the stall latch are applied by the callers.
        """
        p = self.params
        x = np.asarray(along_m, dtype=float)
        force = np.asarray(normal_force_n, dtype=float)
        speed = np.asarray(speed_m_s, dtype=float)
        on_board = (x >= 0.0) & (x < self.board.length_m)
        ix = np.clip((x * self._inv_cell).astype(np.int64), 0, self._last_cell)
        seat = self.seat_force_cells_n[ix]
        ratio = np.maximum(force - p.ride_over_ratio * seat, 0.0) / seat
        engagement = 1.0 - np.exp(-ratio ** p.engagement_exponent)
        speed_factor = p.dig_low_speed_fraction + (1.0 - p.dig_low_speed_fraction) * np.minimum(
            np.maximum(speed, 0.0) / p.dig_speed_reference_m_s, 1.0)
        onset = p.dig_onset_ratio * seat * np.maximum(self._support(x), p.dig_min_support) * speed_factor
        dig = p.dig_gain * np.maximum(force - onset, 0.0) / onset
        intended = self.blade_projection_mm * (engagement * self.depth_scale_cells[ix] + dig)
        intended = np.where(on_board, intended, 0.0)
        depth = np.clip(intended - self.gap_mm[ix], 0.0, p.max_removal_ratio * intended)
        resistance = self.k_cells[ix] * self.cut_width_mm * np.sqrt(depth)
        return intended, depth, resistance

    def _jams(self, intended_mm: np.ndarray, resistance_n: np.ndarray) -> np.ndarray:
        # The blade's projection below the sole sets the chip thickness the mouth
        # must pass; a ledge left by an earlier stall is shaved, not jammed on.
        return (intended_mm > self.jam_depth_mm) | (resistance_n > self.params.max_cutting_resistance_n)

    # --- per time step -------------------------------------------------------------

    def cutting_force_n(self, along_m: float, normal_force_n: float, speed_m_s: float) -> tuple[float, float]:
        """Blade forces at one time step: (along-grain resistance N, normal pull-in N).

        ``along_m`` is the blade's position along the grain (board frame),
        ``normal_force_n`` the sole-board contact normal force, ``speed_m_s`` the
        plane's along-grain speed. The resistance carries the sign of the speed
        (apply ``-resistance`` along the grain); it is regularised near zero speed
        (tanh over ``speed_regularisation_m_s``) so it never drives the plane
        backwards. The pull-in presses the plane toward the board (>= 0).
        Cheap scalar code (a few microseconds): call it every 1 ms.
        """
        p = self.params
        blade = self.blade_projection_mm
        if self.online_jammed:
            ix = min(max(int(along_m * self._inv_cell), 0), self._last_cell)
            if normal_force_n < p.ride_over_ratio * self._seat[ix]:
                self.online_jammed = False
                self.online_cut_disabled = True
                return 0.0, 0.0
            return self._online_hold_n * math.tanh(speed_m_s / p.speed_regularisation_m_s), 0.0
        if (self.online_cut_disabled or speed_m_s <= 0.0 or along_m < 0.0
                or along_m >= self.board.length_m or along_m < self._online_max_along - self.board.cell_along_m):
            return 0.0, 0.0
        self._online_max_along = max(self._online_max_along, along_m)
        ix = min(int(along_m * self._inv_cell), self._last_cell)
        seat = self._seat[ix]
        ratio = normal_force_n - p.ride_over_ratio * seat
        if ratio <= 0.0:
            return 0.0, 0.0
        engagement = 1.0 - math.exp(-(ratio / seat) ** p.engagement_exponent)
        speed_factor = p.dig_low_speed_fraction + (1.0 - p.dig_low_speed_fraction) * min(
            speed_m_s / p.dig_speed_reference_m_s, 1.0)
        lo = max(along_m - self.plane.heel_behind_m, 0.0)
        hi = min(along_m + self.plane.toe_ahead_m, self.board.length_m)
        support = max((hi - lo) / self._sole_length, p.dig_min_support)
        onset = p.dig_onset_ratio * seat * support * speed_factor
        dig = p.dig_gain * (normal_force_n - onset) / onset if normal_force_n > onset else 0.0
        intended = blade * (engagement * self._scale[ix] + dig)
        depth = min(intended - self._gap[ix], p.max_removal_ratio * intended)
        if depth <= 0.0:
            return 0.0, 0.0
        resistance = self._k[ix] * self.cut_width_mm * math.sqrt(depth)
        if intended > self.jam_depth_mm or resistance > p.max_cutting_resistance_n:
            self.online_jammed = True
            self.online_stall_position_m = along_m
            self._online_hold_n = p.jam_hold_ratio * resistance
            return self._online_hold_n * math.tanh(speed_m_s / p.speed_regularisation_m_s), 0.0
        pull_in = self._pull_per_width * math.sqrt(depth / 0.1)
        return resistance * math.tanh(speed_m_s / p.speed_regularisation_m_s), pull_in

    # --- whole stroke --------------------------------------------------------------

    def finish(self, time_s: np.ndarray, along_m: np.ndarray, across_m: np.ndarray,
               speed_m_s: np.ndarray, normal_force_n: np.ndarray) -> StrokeResult:
        """Evaluate the whole stroke (arrays of equal length, e.g. 1 kHz) and cut the board.

        If ``cutting_force_n`` jammed during the stroke, the stall happens where
        it did; otherwise the arrays decide. Call once per stroke.
        """
        if self._finished:
            raise PlaningInputError("this stroke was already finished; begin a new stroke")
        t, x, y, v, force = _validated_arrays(time_s, along_m, across_m, speed_m_s, normal_force_n)
        p = self.params
        board = self.board
        count = x.size
        intended, depth, resistance = self.sample_terms(x, force, v)

        running_max = np.maximum.accumulate(x)
        new_ground = np.empty(count, dtype=bool)
        new_ground[0] = True
        new_ground[1:] = x[1:] >= running_max[:-1]
        cutting = new_ground & (v > 0.0) & (depth > 0.0)
        jam_samples = np.flatnonzero(cutting & self._jams(intended, resistance))
        stall_index = int(jam_samples[0]) if jam_samples.size else count
        if self.online_stall_position_m is not None:
            online_index = int(np.searchsorted(running_max, self.online_stall_position_m, side="left"))
            stall_index = min(stall_index, online_index)
        stalled = stall_index < count
        stall_position = float(x[stall_index]) if stalled else None

        before_stall = np.arange(count) < stall_index
        cutting &= before_stall
        regularised = np.tanh(v / p.speed_regularisation_m_s)
        resistance_profile = np.where(cutting, resistance * regularised, 0.0)
        depth_profile = np.where(cutting, depth, 0.0)
        if stalled:
            hold = p.jam_hold_ratio * resistance[stall_index]
            ix = np.clip((x * self._inv_cell).astype(np.int64), 0, self._last_cell)
            lifted = np.flatnonzero((force < p.ride_over_ratio * self.seat_force_cells_n[ix])
                                    & (np.arange(count) > stall_index))
            freed_index = int(lifted[0]) if lifted.size else count
            held = (np.arange(count) >= stall_index) & (np.arange(count) < freed_index)
            resistance_profile = np.where(held, hold * regularised, resistance_profile)

        centres = board.cell_centres_m()
        crossing = np.searchsorted(running_max, centres, side="left")
        cut_cells = np.flatnonzero((crossing < stall_index) & (centres >= x[0]))
        traversed = int(np.count_nonzero((centres >= max(x[0], 0.0)) & (centres <= running_max[-1])))
        removal = np.zeros_like(board.surface_mm)
        if cut_cells.size:
            at = crossing[cut_cells]
            intended_at = np.where(v[at] > 0.0, intended[at], 0.0)
            overlap = board.row_overlap(y[at], self.plane.blade_width_m)
            proud = board.surface_mm[:, cut_cells] - self.reference_mm[cut_cells][None, :]
            cut = np.clip(intended_at[None, :] + proud, 0.0, p.max_removal_ratio * intended_at[None, :])
            removal[:, cut_cells] = overlap * cut
        row_width_mm = np.diff(board.row_edges_m)[:, None] * 1000.0
        lane_mean_mm = np.sum(removal * row_width_mm, axis=0) / max(self.cut_width_mm, 1e-9)
        volume_mm3 = board.remove(removal)
        board.strokes_cut += 1
        self._finished = True

        cut_mask = lane_mean_mm > 0.1 * self.blade_projection_mm
        cut_length = float(np.count_nonzero(lane_mean_mm > 1e-4)) * board.cell_along_m
        chips_g = volume_mm3 * board.density_kg_m3 * 1e-6 * (1.0 - self.chip_loss_fraction)
        engaged_fraction = float(np.count_nonzero(cut_mask)) / traversed if traversed else 0.0
        return StrokeResult(
            chips_mass_g=chips_g,
            removed_volume_mm3=volume_mm3,
            engaged_fraction=min(engaged_fraction, 1.0),
            stalled=stalled,
            stall_position_m=stall_position,
            rode_over=(not stalled) and engaged_fraction < 0.05,
            slipped=self.slip_span_m is not None,
            cut_length_m=cut_length,
            mean_depth_mm=float(lane_mean_mm[cut_mask].mean()) if np.any(cut_mask) else 0.0,
            blade_projection_mm=self.blade_projection_mm,
            resistance_profile_n=resistance_profile,
            depth_profile_mm=depth_profile,
        )


def _validated_arrays(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    names = ("time_s", "along_m", "across_m", "speed_m_s", "normal_force_n")
    out = []
    for name, values in zip(names, arrays):
        arr = np.asarray(values, dtype=float)
        if arr.ndim != 1:
            raise PlaningInputError(f"{name} must be a 1-D array, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise PlaningInputError(f"{name} contains NaN or infinite values")
        out.append(arr)
    lengths = {arr.size for arr in out}
    if len(lengths) != 1:
        raise PlaningInputError(
            "stroke arrays differ in length: " + ", ".join(f"{n}={a.size}" for n, a in zip(names, out)))
    if out[0].size < 2:
        raise PlaningInputError("a stroke needs at least 2 samples")
    if np.any(np.diff(out[0]) <= 0.0):
        raise PlaningInputError("time_s must increase strictly")
    if np.any(out[4] < 0.0):
        raise PlaningInputError("normal_force_n must be >= 0 (the contact can only push)")
    return tuple(out)


def begin_stroke(board: Board, blade_projection_mm: float, *, seed: int | np.random.Generator | None = None,
                 lane_across_m: float = 0.0, params: CuttingParameters = DEFAULT_PARAMETERS,
                 plane: PlaneGeometry = DEFAULT_PLANE) -> PlaningStroke:
    """Start a stroke on ``board``: draws the stroke's randomness (from ``seed``, or the board's generator)."""
    return PlaningStroke(board, blade_projection_mm, seed=seed, lane_across_m=lane_across_m,
                         params=params, plane=plane)


def cut_stroke(board: Board, time_s: np.ndarray, along_m: np.ndarray, across_m: np.ndarray,
               speed_m_s: np.ndarray, normal_force_n: np.ndarray, blade_projection_mm: float, *,
               seed: int | np.random.Generator | None = None, params: CuttingParameters = DEFAULT_PARAMETERS,
               plane: PlaneGeometry = DEFAULT_PLANE) -> StrokeResult:
    """A whole stroke without an emulator in the loop: begin, then finish with the arrays."""
    across = np.asarray(across_m, dtype=float)
    lane = float(np.median(across)) if across.size and np.all(np.isfinite(across)) else 0.0
    lane = float(np.clip(lane, -board.width_m / 2, board.width_m / 2))
    stroke = begin_stroke(board, blade_projection_mm, seed=seed, lane_across_m=lane, params=params, plane=plane)
    return stroke.finish(time_s, along_m, across_m, speed_m_s, normal_force_n)
