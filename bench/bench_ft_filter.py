"""Benchmark: the recorder's F/T Kalman filter on the emulated Mini45 signal (lag, noise reduction, cost).

The signal is what the link reads from the emulated ATI NETCANOEM board at 1 kHz: a known true wrench
(a planing stroke's normal-force bump, a step, a constant press) plus the Mini45's noise, turned into
int16 gauge counts through the board's calibration matrix and back into newtons with the driver's
scaler (so gauge quantisation is in it too). The filter is the recorder's
(calibration.filters.SteadyStateWrenchKalman, 20 Hz bandwidth, Mini45 noise model); filterpy's generic
KalmanFilter on the same model is the same-run cost baseline.

    .venv/bin/python bench/bench_ft_filter.py

BENCH ft_filter_noise_std_ratio_fz      raw / filtered standard deviation on a constant 40 N press (Fz)
BENCH ft_filter_noise_std_ratio_fx      the same for Fx
BENCH ft_filter_bump_lag_ms             delay of the filtered stroke force behind the truth (cross-correlation)
BENCH ft_filter_bump_rms_error_n        filtered vs true force over the stroke (raw: ft_raw_bump_rms_error_n)
BENCH ft_filter_step_t50_ms / t90_ms    time to 50 % / 90 % of a 40 N step; overshoot in per cent
BENCH ft_filter_us_per_cycle            filter_cycles cost per 1 kHz cycle; vs filterpy's generic filter (ratio)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from calibration.filters import GenericWrenchKalman, SteadyStateWrenchKalman  # noqa: E402
from drivers.ati.sensor import WrenchScaler  # noqa: E402
from sim.ati_device import EmulatedNetCanOem  # noqa: E402

RATE_HZ = 1000.0


def emulated_mini45(truth: np.ndarray, seed: int = 0) -> np.ndarray:
    """Readings (N, 6) of the true wrenches through the emulated board's gauges and the driver's scaler."""
    k = {"i": 0}
    device = EmulatedNetCanOem(None, lambda: truth[k["i"]], offset=np.zeros(6), drift_per_kelvin=np.zeros(6), seed=seed)
    scaler = WrenchScaler(device.calibration_matrix, device.counts_per_force, device.counts_per_torque)
    out = np.empty_like(truth)
    for i in range(len(truth)):
        k["i"] = i
        out[i] = scaler.absolute(np.asarray(device.gauges(), dtype=float))
    return out


def delay_s(reference: np.ndarray, delayed: np.ndarray, max_lag: int = 50) -> float:
    """Delay of ``delayed`` behind ``reference`` by the peak of their cross-correlation (parabola-refined)."""
    a = reference - reference.mean()
    scores = []
    for lag in range(-max_lag, max_lag + 1):
        b = np.roll(delayed, -lag) - delayed.mean()
        scores.append(float(np.dot(a[max_lag:-max_lag], b[max_lag:-max_lag])))
    scores = np.array(scores)
    i = int(np.argmax(scores))
    left, mid, right = scores[i - 1], scores[i], scores[i + 1]
    fraction = 0.5 * (left - right) / (left - 2 * mid + right)
    return (i - max_lag + fraction) / RATE_HZ


def main() -> None:
    t = np.arange(int(3.0 * RATE_HZ)) / RATE_HZ
    # A stroke's normal force: a sin^2 bump of 40 N peak over 0.8 s, starting at 1 s; a little shear along x.
    bump = np.where((t > 1.0) & (t < 1.8), 40.0 * np.sin(np.pi * (t - 1.0) / 0.8) ** 2, 0.0)
    truth = np.zeros((len(t), 6))
    truth[:, 2], truth[:, 0] = bump, 0.3 * bump
    measured = emulated_mini45(truth, seed=1)
    valid = np.ones(len(t), dtype=bool)
    filtered = SteadyStateWrenchKalman(dt_s=1.0 / RATE_HZ).filter_cycles(measured, valid)
    stroke = (t > 0.9) & (t < 1.9)
    lag = delay_s(truth[:, 2], filtered[:, 2])
    rms_filtered = float(np.sqrt(np.mean((filtered[stroke, 2] - truth[stroke, 2]) ** 2)))
    rms_raw = float(np.sqrt(np.mean((measured[stroke, 2] - truth[stroke, 2]) ** 2)))

    press = np.tile([5.0, 0.0, 40.0, 0.05, 0.0, 0.0], (len(t), 1))
    measured_press = emulated_mini45(press, seed=2)
    filtered_press = SteadyStateWrenchKalman(dt_s=1.0 / RATE_HZ).filter_cycles(measured_press, valid)
    settled = slice(200, None)
    ratio_fz = measured_press[settled, 2].std() / filtered_press[settled, 2].std()
    ratio_fx = measured_press[settled, 0].std() / filtered_press[settled, 0].std()

    step = np.zeros((400, 6))
    step[100:, 2] = 40.0
    measured_step = emulated_mini45(step, seed=3)
    response = SteadyStateWrenchKalman(dt_s=1.0 / RATE_HZ).filter_cycles(measured_step, np.ones(400, dtype=bool))[:, 2]
    t50 = (int(np.argmax(response[100:] >= 20.0)) + 1) / RATE_HZ
    t90 = (int(np.argmax(response[100:] >= 36.0)) + 1) / RATE_HZ
    overshoot = (response[100:].max() - 40.0) / 40.0

    samples = measured[:2000]
    steady = SteadyStateWrenchKalman(dt_s=1.0 / RATE_HZ)
    start = time.perf_counter()
    for k in range(0, 2000, 100):  # the recorder's batches
        steady.filter_cycles(samples[k : k + 100], valid[k : k + 100])
    steady_us = (time.perf_counter() - start) / 2000 * 1e6
    generic = GenericWrenchKalman(dt_s=1.0 / RATE_HZ)
    start = time.perf_counter()
    for z in samples:
        generic.step(z)
    generic_us = (time.perf_counter() - start) / 2000 * 1e6

    print(f"BENCH ft_filter_noise_std_ratio_fz {ratio_fz:.2f} x")
    print(f"BENCH ft_filter_noise_std_ratio_fx {ratio_fx:.2f} x")
    print(f"BENCH ft_raw_noise_std_fz {measured_press[settled, 2].std() * 1000:.1f} mN")
    print(f"BENCH ft_filter_noise_std_fz {filtered_press[settled, 2].std() * 1000:.1f} mN")
    print(f"BENCH ft_filter_bump_lag_ms {lag * 1000:.2f} ms")
    print(f"BENCH ft_filter_bump_rms_error_n {rms_filtered:.4f} N")
    print(f"BENCH ft_raw_bump_rms_error_n {rms_raw:.4f} N")
    print(f"BENCH ft_filter_step_t50_ms {t50 * 1000:.0f} ms")
    print(f"BENCH ft_filter_step_t90_ms {t90 * 1000:.0f} ms")
    print(f"BENCH ft_filter_step_overshoot {overshoot * 100:.1f} %")
    print(f"BENCH ft_filter_us_per_cycle {steady_us:.2f} us")
    print(f"BENCH filterpy_generic_us_per_cycle {generic_us:.2f} us")
    print(f"BENCH ft_filter_vs_filterpy {generic_us / steady_us:.1f} x")


if __name__ == "__main__":
    main()
