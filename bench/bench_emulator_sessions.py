"""Full supervised planing sessions over the real FRI/CAN path, one per board preset (issue 6).

For each preset: ``appliance improve --board X --auto-scale`` in its own data
directory (the lockstep emulator, the scripted demonstrator's recorded
demonstration, 70 strokes with the emulated scale's readings), then its
Table 3.1 row beside the thesis' from the report JSON. Prints BENCH lines:
wall time per session, means and p-values, and the count of presets where
UP2 > IP at p < 0.01.

    .venv/bin/python bench/bench_emulator_sessions.py [--boards A B C D] [--parallel 2]

``--parallel 2`` runs two sessions at once (the wall times then are those of a shared machine).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from appliance.trials.report import format_row

BOARDS = ("A", "B", "C", "D")
FREE_PORTS_TOML = "[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n"


def one_session(root: Path, board: str, seed: int) -> tuple[dict, float]:
    data_dir = root / board
    config = root / "free-ports.toml"
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "appliance", "improve", "--board", board, "--auto-scale", "--seed", str(seed),
         "--data-dir", str(data_dir), "--config", str(config)],
        capture_output=True, text=True)
    wall = time.monotonic() - start
    if proc.returncode != 0:
        raise SystemExit(f"board {board}: appliance improve failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    report_path = Path(proc.stdout.strip().splitlines()[-1])
    report = json.loads(report_path.read_text())
    return report["table_3_1"], wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--boards", nargs="+", default=list(BOARDS), choices=BOARDS)
    parser.add_argument("--parallel", type=int, default=1, choices=(1, 2))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sessions-") as tmp:
        root = Path(tmp)
        (root / "free-ports.toml").write_text(FREE_PORTS_TOML)
        with ThreadPoolExecutor(max_workers=args.parallel) as pool:
            results = list(pool.map(lambda b: (b, *one_session(root, b, args.seed)), args.boards))
    passed = 0
    for board, row, wall in results:
        passed += bool(row["UP2>IP at 1%"])
        print(f"emulator {format_row(row)}")  # the thesis' row beside it
        print(f"BENCH emulator_session_{board}_wall {wall:.0f} s (70 strokes, parallel {args.parallel})")
        for key in ("IP", "UP1", "UP2"):
            print(f"BENCH emulator_session_{board}_{key}_mean {row[key]:.4f} g")
        print(f"BENCH emulator_session_{board}_p_IP_lt_UP2 {row['p(IP<UP2)']:.3g} p")
    print(f"BENCH emulator_sessions_presets_UP2_gt_IP_p01 {passed}/{len(results)} presets")


if __name__ == "__main__":
    main()
