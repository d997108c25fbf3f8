"""A wooden board for the planing emulator: species, size, moisture and a surface that evolves.

The board's top surface is a coarse 2-D height map (rows across the board,
cells along the grain), heights in millimetres relative to the original top
(0 = as delivered, negative = planed away). Every stroke lowers the cells the
blade cut (``Board.remove``); nothing ever raises them, so the next stroke
meets the surface the last one left ("every cut generates a new environment",
thesis 3.4.4).

Board coordinates: ``along_m`` from the near end (0) to the far end
(``length_m``) along the grain, ``across_m`` from the centre line (0), so the
board spans ``-width_m / 2 .. +width_m / 2`` across.

Facts used (HARDWARE.md section 3): specific cutting force along the grain
(Ettelt 1987, Fc/b = k sqrt(h)): pine k = 7.5 N/mm^1.5, spruce 9; Douglas fir
is harder than spruce, so 9.5 here (an assumption, no figure was found).
Densities at 12 % moisture: Douglas fir 510-540 kg/m^3, Scots pine about
500 kg/m^3. Moisture raises the mass of a chip (the water is weighed with it)
and softens the wood a little: both corrections below are the emulator's own
first-order models.

Preset sizes follow the thesis' Table 3.1 (58 x 26, 38 x 20, 58 x 25,
49 x 10 cm). The table's header says "width * length", but the strokes
(0.3-0.5 m along the grain) only fit the first number being the length along
the grain, and board D's "thin width" (thesis 3.4.5) fits 10 cm across; so
the first number is the length here.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import ndimage


class PlaningInputError(ValueError):
    """A planing model input is out of range or malformed; the message names it."""


@dataclasses.dataclass(frozen=True)
class Species:
    """A wood species: density at 12 % moisture (kg/m^3) and along-grain specific cutting force."""

    name: str
    density_kg_m3_at_12pct: float
    cutting_force_k_n_per_mm15: float


DOUGLAS_FIR = Species("Douglas fir", 525.0, 9.5)
PINE = Species("Scots pine", 500.0, 7.5)


@dataclasses.dataclass(frozen=True)
class BoardPreset:
    """A thesis board: size, species, moisture and the blade projection the operator set for it."""

    name: str
    species: Species
    length_m: float
    width_m: float
    moisture_pct: float
    blade_projection_mm: float
    grain_noise: float


BOARD_PRESETS: dict[str, BoardPreset] = {
    "A": BoardPreset("A", DOUGLAS_FIR, 0.58, 0.26, 12.0, 0.120, 0.08),
    "B": BoardPreset("B", PINE, 0.38, 0.20, 11.0, 0.057, 0.08),
    "C": BoardPreset("C", DOUGLAS_FIR, 0.58, 0.25, 13.0, 0.057, 0.08),
    "D": BoardPreset("D", PINE, 0.49, 0.10, 10.0, 0.029, 0.05),
}

CELL_ALONG_M = 0.002
ROW_ACROSS_M = 0.005
GRAIN_CORRELATION_ALONG_M = 0.03
GRAIN_CORRELATION_ACROSS_M = 0.02
# The hardness met by the blade changes as it goes deeper (growth rings are
# not parallel to the face); one full change per this much removed depth.
GRAIN_PERIOD_DEPTH_MM = 0.5
INITIAL_ROUGHNESS_MM = 0.004
INITIAL_ROUGHNESS_CORRELATION_M = 0.01


def preset(name: str) -> BoardPreset:
    """The preset named ``name`` ("A".."D"); PlaningInputError for any other name."""
    try:
        return BOARD_PRESETS[name.upper()]
    except (KeyError, AttributeError):
        raise PlaningInputError(
            f"unknown board preset {name!r}; choose one of {', '.join(BOARD_PRESETS)}") from None


def _check_positive(label: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise PlaningInputError(f"{label} must be a positive finite number, got {value!r}")
    return value


def _smooth_unit_field(rng: np.random.Generator, shape: tuple[int, int],
                       sigma_cells: tuple[float, float]) -> np.ndarray:
    """Gaussian random field with unit standard deviation and the given correlation (cells)."""
    field = ndimage.gaussian_filter(rng.standard_normal(shape), sigma_cells, mode="wrap")
    field -= field.mean()
    return field / max(float(field.std()), 1e-12)


class Board:
    """One board: its material, its size and the current surface height map.

    ``surface_mm`` has shape (rows across, cells along); row r covers
    ``across`` from ``row_edges_m[r]`` to ``row_edges_m[r + 1]``, cell c covers
    ``along`` from ``c * cell_along_m`` to ``(c + 1) * cell_along_m``.
    """

    def __init__(self, species: Species, length_m: float, width_m: float, *,
                 moisture_pct: float = 12.0, grain_noise: float = 0.10,
                 thickness_m: float = 0.03, seed: int = 0, name: str = "custom") -> None:
        self.name = name
        self.species = species
        self.length_m = _check_positive("board length_m", length_m)
        self.width_m = _check_positive("board width_m", width_m)
        self.thickness_m = _check_positive("board thickness_m", thickness_m)
        moisture_pct = float(moisture_pct)
        if not math.isfinite(moisture_pct) or not 0.0 <= moisture_pct <= 30.0:
            raise PlaningInputError(f"moisture_pct must be within 0-30 %, got {moisture_pct!r}")
        self.moisture_pct = moisture_pct
        grain_noise = float(grain_noise)
        if not math.isfinite(grain_noise) or not 0.0 <= grain_noise < 0.5:
            raise PlaningInputError(f"grain_noise must be within [0, 0.5), got {grain_noise!r}")
        self.grain_noise = grain_noise
        self.seed = int(seed)

        self.cell_along_m = CELL_ALONG_M
        self.cells_along = max(1, int(round(self.length_m / CELL_ALONG_M)))
        self.rows_across = max(1, int(round(self.width_m / ROW_ACROSS_M)))
        self.row_edges_m = np.linspace(-self.width_m / 2, self.width_m / 2, self.rows_across + 1)

        rng = np.random.default_rng(self.seed)
        shape = (self.rows_across, self.cells_along)
        grain_sigma = (GRAIN_CORRELATION_ACROSS_M / ROW_ACROSS_M, GRAIN_CORRELATION_ALONG_M / CELL_ALONG_M)
        self._grain_a = _smooth_unit_field(rng, shape, grain_sigma)
        self._grain_b = _smooth_unit_field(rng, shape, grain_sigma)
        rough_sigma = (1.0, INITIAL_ROUGHNESS_CORRELATION_M / CELL_ALONG_M)
        self.surface_mm = INITIAL_ROUGHNESS_MM * _smooth_unit_field(rng, shape, rough_sigma)
        self.initial_surface_mm = self.surface_mm.copy()
        self.stroke_rng = np.random.default_rng([self.seed, 1])
        self.strokes_cut = 0

    # --- material -----------------------------------------------------------------

    @property
    def density_kg_m3(self) -> float:
        """Density at the board's moisture (the water in a chip is weighed with it)."""
        return self.species.density_kg_m3_at_12pct * (1.0 + self.moisture_pct / 100.0) / 1.12

    @property
    def cutting_force_k(self) -> float:
        """Mean specific cutting force k (N/mm^1.5) at the board's moisture (1 % softer per % above 12)."""
        return self.species.cutting_force_k_n_per_mm15 * (1.0 - 0.01 * (self.moisture_pct - 12.0))

    def hardness_factor(self) -> np.ndarray:
        """Per-cell multiplier of k (rows x cells), mean 1: the grain met at the current depth."""
        removed = self.initial_surface_mm - self.surface_mm
        phase = 2.0 * math.pi * removed / GRAIN_PERIOD_DEPTH_MM
        field = self._grain_a * np.cos(phase) + self._grain_b * np.sin(phase)
        return np.clip(1.0 + self.grain_noise * field, 0.5, 1.5)

    # --- geometry -------------------------------------------------------------------

    def cell_centres_m(self) -> np.ndarray:
        """Along-grain centre of every cell (m)."""
        return (np.arange(self.cells_along) + 0.5) * self.cell_along_m

    def row_overlap(self, across_m: np.ndarray, width_m: float) -> np.ndarray:
        """Fraction of each row covered by a blade of ``width_m`` centred at each ``across_m``.

        Returns shape (rows, len(across_m)), values in [0, 1].
        """
        centre = np.asarray(across_m, dtype=float)[None, :]
        lo = np.maximum(self.row_edges_m[:-1, None], centre - width_m / 2)
        hi = np.minimum(self.row_edges_m[1:, None], centre + width_m / 2)
        return np.clip(hi - lo, 0.0, None) / np.diff(self.row_edges_m)[:, None]

    def removed_depth_mm(self) -> np.ndarray:
        """Material removed so far (mm, rows x cells), never negative."""
        return self.initial_surface_mm - self.surface_mm

    # --- evolution ------------------------------------------------------------------

    def remove(self, removal_mm: np.ndarray) -> float:
        """Lower the surface by ``removal_mm`` (rows x cells, >= 0); returns the volume removed (mm^3).

        Cuts are clipped at the board's bottom face; material is never added.
        """
        removal_mm = np.asarray(removal_mm, dtype=float)
        if removal_mm.shape != self.surface_mm.shape:
            raise PlaningInputError(
                f"removal map has shape {removal_mm.shape}, the board's is {self.surface_mm.shape}")
        if not np.all(np.isfinite(removal_mm)) or np.any(removal_mm < 0.0):
            raise PlaningInputError("removal map must be finite and non-negative (material is never added)")
        floor_mm = -self.thickness_m * 1000.0
        removal_mm = np.minimum(removal_mm, self.surface_mm - floor_mm)
        self.surface_mm -= removal_mm
        cell_area_mm2 = (self.cell_along_m * 1000.0) * (np.diff(self.row_edges_m)[:, None] * 1000.0)
        return float(np.sum(removal_mm * cell_area_mm2))

    def copy(self) -> "Board":
        """An independent board in the same state (surface, grain and stroke generator)."""
        twin = object.__new__(Board)
        twin.__dict__.update(self.__dict__)
        twin.surface_mm = self.surface_mm.copy()
        twin.initial_surface_mm = self.initial_surface_mm.copy()
        twin.stroke_rng = np.random.default_rng()
        twin.stroke_rng.bit_generator.state = self.stroke_rng.bit_generator.state
        return twin


def make_board(preset_name: str, seed: int = 0) -> Board:
    """A fresh board of a thesis preset ("A".."D") with its own grain (``seed``)."""
    spec = preset(preset_name)
    return Board(spec.species, spec.length_m, spec.width_m, moisture_pct=spec.moisture_pct,
                 grain_noise=spec.grain_noise, seed=seed, name=spec.name)
