"""Planing chip model: speed of the per-1 ms force call and of a whole-stroke evaluation, and the
calibration per board preset (imitated-policy chips beside the thesis' Table 3.1, scatter, and the
gain of a profile pressing 20 % harder in the middle of the stroke).

Run: .venv/bin/python bench/bench_planing.py
"""
import time

import numpy as np
from scipy import stats

from sim.planing import begin_stroke, cut_stroke, demo_spec, make_board, preset, typical_demo_stroke

THESIS_IP_MEAN_G = {"A": 0.87, "B": 0.25, "C": 0.41, "D": 0.21}
STROKES = 30


def timed_force_calls_per_s() -> float:
    s = typical_demo_stroke("A")
    samples = list(zip(s.along_m.tolist(), s.normal_force_n.tolist(), s.speed_m_s.tolist()))
    spent, calls = 0.0, 0
    while spent < 1.0:
        stroke = begin_stroke(make_board("A"), 0.12, seed=calls)
        lap = time.perf_counter()
        for x, n, v in samples:
            stroke.cutting_force_n(x, n, v)
        spent += time.perf_counter() - lap
        calls += len(samples)
    return calls / spent


def strokes_per_s() -> float:
    s = typical_demo_stroke("A")
    board = make_board("A")
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < 1.0:
        cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, s.normal_force_n, 0.12, seed=count)
        count += 1
    return count / (time.perf_counter() - start)


def session(name: str, force: np.ndarray) -> np.ndarray:
    s = typical_demo_stroke(name)
    board = make_board(name, seed=0)
    return np.array([cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, force,
                                preset(name).blade_projection_mm, seed=i).chips_mass_g for i in range(STROKES)])


def main() -> None:
    calls = timed_force_calls_per_s()
    print(f"BENCH cutting_force_calls_per_s {calls:.0f} calls/s")
    print(f"BENCH cutting_force_realtime_factor_1khz {calls / 1000.0:.0f} x")
    print(f"BENCH stroke_evaluations_per_s {strokes_per_s():.0f} strokes/s")
    for name in "ABCD":
        s = typical_demo_stroke(name)
        u = s.time_s / demo_spec(name).duration_s
        demo = session(name, s.normal_force_n)
        boosted = session(name, s.normal_force_n * (1.0 + 0.2 * np.exp(-((u - 0.5) / 0.2) ** 2)))
        p_value = stats.mannwhitneyu(boosted, demo, alternative="greater").pvalue
        print(f"BENCH chips_ip_mean_{name} {demo.mean():.3f} g")
        print(f"BENCH chips_ip_mean_ratio_to_thesis_{name} {demo.mean() / THESIS_IP_MEAN_G[name]:.3f} x")
        print(f"BENCH chips_ip_cv_{name} {demo.std(ddof=1) / demo.mean():.3f} ratio")
        print(f"BENCH chips_middle_boost_gain_{name} {boosted.mean() / demo.mean():.3f} x")
        print(f"BENCH chips_middle_boost_p_{name} {p_value:.2e} p")


if __name__ == "__main__":
    main()
