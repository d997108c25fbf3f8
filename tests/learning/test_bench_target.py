"""`make bench` (issue 11): every benchmark runs to the end, failures are listed, and the
exit status says whether any failed. Runs the real Makefile recipe on three stand-in
scripts (the venv stamp is taken as up to date so nothing is installed)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def make_bench(scripts):
    return subprocess.run(["make", "-s", "-C", str(ROOT), "-o", ".venv/.installed", "bench",
                           f"BENCHES={' '.join(map(str, scripts))}", f"PY={sys.executable}"],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_a_failing_benchmark_is_reported_and_the_others_still_run(tmp_path):
    first, broken, last = tmp_path / "bench_a.py", tmp_path / "bench_b.py", tmp_path / "bench_c.py"
    first.write_text('print("BENCH first 1 x")\n')
    broken.write_text('import sys\nprint("BENCH partial 2 x")\nraise SystemExit(3)\n')
    last.write_text('import os\nprint("BENCH last", os.environ["OPENBLAS_NUM_THREADS"], "threads")\n')
    result = make_bench([first, broken, last])
    assert result.returncode != 0
    lines = result.stdout.splitlines()
    assert "BENCH first 1 x" in lines and "BENCH partial 2 x" in lines
    assert "BENCH last 1 threads" in lines                      # ran after the failure
    assert f"!! {broken} failed (exit status 3)" in lines
    assert lines[-1] == f"== benchmarks that failed: {broken}"

    passing = make_bench([first, last])
    assert passing.returncode == 0, passing.stdout + passing.stderr
    assert passing.stdout.splitlines()[-1] == "== all benchmarks ran to the end"
