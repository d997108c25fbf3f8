"""The report of a planing improvement session: Table 3.1's columns, Figure 3.8's box plots,
the force profiles before and after, and a machine-readable JSON.

Table 3.1 (thesis 3.4.5): mean chips weight (g) of the imitated policy IP and the updated
policies UP1, UP2, and one-sided Mann-Whitney U p-values that the first tends to be
smaller than the second: IP<UP1, IP<UP2, UP1<UP2 (1 % level).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from appliance.learning.stats import SIGNIFICANCE_LEVEL, mann_whitney_less  # noqa: E402

PHASE_ORDER = ("IP", "EXP1", "UP1", "EXP2", "UP2")
COMPARISONS = (("IP", "UP1"), ("IP", "UP2"), ("UP1", "UP2"))
# Thesis Table 3.1 (LEARNING.md 11), for comparison beside the measured row.
THESIS_TABLE_3_1 = {
    "A": {"IP": 0.87, "UP1": 0.91, "UP2": 0.96, "p(IP<UP1)": 8.3e-5, "p(IP<UP2)": 2.1e-6, "p(UP1<UP2)": 8.1e-5},
    "B": {"IP": 0.25, "UP1": 0.31, "UP2": 0.30, "p(IP<UP1)": 1.9e-6, "p(IP<UP2)": 1.9e-6, "p(UP1<UP2)": 0.14},
    "C": {"IP": 0.41, "UP1": 0.43, "UP2": 0.47, "p(IP<UP1)": 0.054, "p(IP<UP2)": 1.7e-4, "p(UP1<UP2)": 2.6e-3},
    "D": {"IP": 0.21, "UP1": 0.21, "UP2": 0.22, "p(IP<UP1)": 0.87, "p(IP<UP2)": 3.4e-4, "p(UP1<UP2)": 4.4e-4},
}
_BOX_COLOURS = {"IP": "tab:blue", "EXP1": "black", "UP1": "tab:green", "EXP2": "black", "UP2": "tab:green"}


def table_row(board: str, samples: Mapping[str, Sequence[float]]) -> dict:
    """One Table 3.1 row: board, mean per phase (g, None if no strokes), counts, and the three
    one-sided p-values (None until both phases have weights)."""
    row: dict = {"board": board}
    for phase in PHASE_ORDER:
        values = list(samples.get(phase, ()))
        row[phase] = float(np.mean(values)) if values else None
        row[f"n_{phase}"] = len(values)
    for first, second in COMPARISONS:
        a, b = list(samples.get(first, ())), list(samples.get(second, ()))
        row[f"p({first}<{second})"] = mann_whitney_less(a, b) if a and b else None
    row["UP2>IP at 1%"] = row["p(IP<UP2)"] is not None and row["p(IP<UP2)"] < SIGNIFICANCE_LEVEL
    return row


def format_row(row: dict) -> str:
    """A one-line text form of a row, with the thesis' numbers beside it when the board is a preset."""
    def number(value, fmt):
        return "-" if value is None else format(value, fmt)
    means = " ".join(f"{p}={number(row[p], '.3f')}" for p in ("IP", "UP1", "UP2"))
    tests = " ".join(f"p({a}<{b})={number(row[f'p({a}<{b})'], '.2g')}" for a, b in COMPARISONS)
    text = f"board {row['board']}: {means} {tests}"
    thesis = THESIS_TABLE_3_1.get(row["board"])
    if thesis:
        text += " | thesis: " + " ".join(f"{k}={v:g}" for k, v in thesis.items())
    return text


def box_plot(samples: Mapping[str, Sequence[float]], board: str, stem: Path) -> list[Path]:
    """Figure 3.8-style box plots of chips weight per phase, written as stem.png and stem.svg."""
    phases = [p for p in PHASE_ORDER if samples.get(p)]
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    if phases:
        parts = ax.boxplot([list(samples[p]) for p in phases], tick_labels=phases, patch_artist=True,
                           flierprops={"marker": "+", "markeredgecolor": "red"})
        for patch, phase in zip(parts["boxes"], phases):
            patch.set_facecolor(_BOX_COLOURS[phase])
            patch.set_alpha(0.45)
    ax.set_ylabel("chips weight (g)")
    ax.set_title(f"Chips weight per policy, board {board}")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, stem)


def force_profile_plot(profiles: Mapping[str, tuple[np.ndarray, np.ndarray]], board: str, stem: Path) -> list[Path]:
    """The commanded normal-force profiles (label -> (t_s, force_n)) in one figure, stem.png/.svg."""
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for label, (t, force) in profiles.items():
        ax.plot(t, force, label=label, linestyle="--" if label.startswith("demonstration") else "-")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("normal force (N)")
    ax.set_title(f"Normal force before and after improvement, board {board}")
    ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, stem)


def _save(fig, stem: Path) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    for path in paths:
        fig.savefig(path)
    plt.close(fig)
    return paths


def write_report(out_dir: Path, board: str, samples: Mapping[str, Sequence[float]],
                 profiles: Mapping[str, tuple[np.ndarray, np.ndarray]], extra: dict) -> tuple[dict, Path, list[Path]]:
    """Write report.json, box_plot.png/.svg and force_profiles.png/.svg into out_dir.

    Returns (the Table 3.1 row, the JSON path, the figure paths). ``extra`` (JSON-serialisable)
    is merged into the JSON beside the row, the per-phase samples and the thesis' row.
    """
    out_dir = Path(out_dir)
    row = table_row(board, samples)
    figures = box_plot(samples, board, out_dir / "box_plot") + \
        force_profile_plot(profiles, board, out_dir / "force_profiles")
    document = {"table_3_1": row, "thesis_table_3_1": THESIS_TABLE_3_1.get(board),
                "samples_g": {p: list(map(float, samples.get(p, ()))) for p in PHASE_ORDER},
                "significance_level": SIGNIFICANCE_LEVEL,
                "figures": [str(p) for p in figures], **extra}
    json_path = out_dir / "report.json"
    temporary = json_path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(document, indent=2, default=_json_default), encoding="utf-8")
    temporary.replace(json_path)
    return row, json_path, figures


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")
