"""Full-count simulated planing improvement sessions per board preset (issue 6, Table 3.1).

For each seed and each preset A-D: a simulated demonstration, imitation, IP 30, EXP1 K,
UP1 10, EXP2 K, UP2 10 strokes with the in-process cutting model and the emulated scale
(appliance.trials.SimulatedStrokeRunner), then the Table 3.1 row. Prints every row beside
the thesis' and BENCH lines: per-seed count of presets where UP2 > IP at p < 0.01, and the
seed-0 means and p-values.

    .venv/bin/python bench/bench_planing_session.py [--seeds 5] [--strokes-exp 10]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from appliance.store import SessionStore
from appliance.trials.planing_session import PlaningSession, SessionSettings
from appliance.trials.session_driver import run_session, scale_weight_source
from appliance.trials.report import format_row
from appliance.trials.stroke_runner import SimulatedStrokeRunner, simulated_demonstration

BOARDS = ("A", "B", "C", "D")


def one_session(root: Path, board: str, seed: int, strokes_exp: int) -> tuple[dict, float]:
    settings = SessionSettings(strokes_exp=strokes_exp, seed=seed)
    start = time.perf_counter()
    with SessionStore(root / f"{board}-{seed}") as store:
        session = PlaningSession.create(store, simulated_demonstration(board, seed=seed), board, settings)
        report = run_session(session, SimulatedStrokeRunner(board, seed=seed), scale_weight_source)
    return report.rows[0], time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--strokes-exp", type=int, default=10)
    args = parser.parse_args()
    wall = []
    successes = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            count = 0
            for board in BOARDS:
                row, seconds = one_session(Path(tmp), board, seed, args.strokes_exp)
                wall.append(seconds)
                count += row["UP2>IP at 1%"]
                print(f"seed {seed} {format_row(row)}", flush=True)
                if seed == 0:
                    for key in ("IP", "UP1", "UP2"):
                        print(f"BENCH planing_{board}_{key}_mean {row[key]:.4f} g")
                    for key in ("p(IP<UP1)", "p(IP<UP2)", "p(UP1<UP2)"):
                        name = key.replace("(", "_").replace("<", "_lt_").replace(")", "")
                        print(f"BENCH planing_{board}_{name} {row[key]:.3g} p")
            successes.append(count)
            print(f"BENCH planing_seed{seed}_presets_UP2_gt_IP_p01 {count} presets")
    strokes = 30 + 2 * args.strokes_exp + 20
    print(f"BENCH planing_seeds_with_3plus_presets {sum(c >= 3 for c in successes)}/{args.seeds} seeds")
    print(f"BENCH planing_session_wall_mean {sum(wall) / len(wall):.2f} s ({strokes} strokes, incl. report)")


if __name__ == "__main__":
    main()
