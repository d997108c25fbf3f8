"""Emulated wood planing: boards with an evolving surface, the chip model, a lab scale.

The force -> chip relation here is the emulator's own model (no public data
relate chip mass to the force on a hand plane); see sim/planing/cutting.py.
"""
from sim.planing.board import (BOARD_PRESETS, Board, BoardPreset, PlaningInputError, Species,
                               make_board, preset)
from sim.planing.cutting import (CuttingParameters, PlaneGeometry, PlaningStroke, StrokeResult,
                                 begin_stroke, cut_stroke)
from sim.planing.demo_profile import (DEMO_STROKES, DemoStrokeSpec, StrokeSamples, demo_spec,
                                      typical_demo_force_profile, typical_demo_stroke)
from sim.planing.scale import EmulatedScale

__all__ = [
    "BOARD_PRESETS", "Board", "BoardPreset", "CuttingParameters", "DEMO_STROKES", "DemoStrokeSpec",
    "EmulatedScale", "PlaneGeometry", "PlaningInputError", "PlaningStroke", "Species", "StrokeResult",
    "StrokeSamples", "begin_stroke", "cut_stroke", "demo_spec", "make_board", "preset",
    "typical_demo_force_profile", "typical_demo_stroke",
]
