"""Model-selection study: which criterion finds the true polynomial order of a GPDMP block.

Run: .venv/bin/python bench/bench_model_selection.py [--draws N]
(100 draws: about 80 s of CPU time; wall-clock more on a shared machine)

Synthetic skill databases (appliance/learning/order_study.py): K samples of a task parameter,
four blocks of 20 weights with true orders 1, 2, 3, 4 (constant .. cubic), noise a fraction of
each block's signal RMS. For every K, noise level and criterion it prints

    BENCH model_selection_recovery_K<K>_noise<percent>pct_<criterion> <rate> fraction
    BENCH model_selection_heldout_error_K<K>_noise<percent>pct_<criterion> <median> %signal

(recovery: share of the 4 x draws blocks whose selected order is the true one; held-out
error: median over blocks of the RMS prediction error between the samples, relative to the
signal RMS), then the worst recovery of each criterion over K >= 5 and noise < 10 %, and a
table of the recovery rates (lines starting with '#').
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy is imported

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from appliance.learning.model_selection import CRITERIA, DEFAULT_CRITERION
from appliance.learning.order_study import run_cell

SAMPLE_COUNTS = (3, 5, 8, 12, 20)
NOISE_LEVELS = (0.001, 0.003, 0.01, 0.03, 0.05, 0.1, 0.3)
NAMES = CRITERIA + ("default",)


def bench(name: str, value: float, unit: str) -> None:
    print(f"BENCH {name} {value:.6g} {unit}", flush=True)


def percent(noise: float) -> str:
    return f"{100 * noise:g}".replace(".", "p")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=100, help="databases per (K, noise) cell")
    args = parser.parse_args()
    start, start_cpu = time.perf_counter(), time.process_time()
    recovery = {}
    cells = len(SAMPLE_COUNTS) * len(NOISE_LEVELS)
    for index, k in enumerate(SAMPLE_COUNTS):
        for noise in NOISE_LEVELS:
            cell = run_cell(k, noise, n_draws=args.draws, criteria=NAMES)
            for name in NAMES:
                rate = cell.recovery(name)
                recovery[k, noise, name] = rate
                bench(f"model_selection_recovery_K{k}_noise{percent(noise)}pct_{name}", rate, "fraction")
                bench(f"model_selection_heldout_error_K{k}_noise{percent(noise)}pct_{name}",
                      100 * float(np.median(cell.errors[name])), "%signal")
        print(f"# {len(NOISE_LEVELS) * (index + 1)}/{cells} cells, {time.perf_counter() - start:.0f} s",
              file=sys.stderr, flush=True)
    for name in NAMES:
        worst = min(recovery[k, noise, name] for k in SAMPLE_COUNTS if k >= 5
                    for noise in NOISE_LEVELS if noise < 0.1)
        bench(f"model_selection_recovery_min_K5plus_noise_below_10pct_{name}", worst, "fraction")
    bench("model_selection_study_wall_time", time.perf_counter() - start, "s")
    bench("model_selection_study_cpu_time", time.process_time() - start_cpu, "s")
    print(f"# default criterion: {DEFAULT_CRITERION}; recovery rate per K (rows) and noise (columns)")
    print("# K  criterion " + " ".join(f"{100 * n:>6g}%" for n in NOISE_LEVELS))
    for k in SAMPLE_COUNTS:
        for name in NAMES:
            print(f"# {k:<2} {name:<9} " + " ".join(f"{recovery[k, n, name]:7.3f}" for n in NOISE_LEVELS))


if __name__ == "__main__":
    main()
