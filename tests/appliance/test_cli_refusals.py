"""User mistakes the probes found: each refused up front, in one line with the
usual prefix, exit status 2, before anything is started or recorded."""
import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "argv,words",
    [
        (["ft", "--interface", "bogus", "--samples", "1"], ["appliance ft: error:", "unknown CAN interface 'bogus'"]),
        (["emulator", "--cycle-ms", "0", "--duration", "1"], ["appliance emulator: error:", "--cycle-ms", "1..100"]),
        (["record", "--duration", "nan"], ["appliance record: error:", "--duration", "nan"]),
        (["record", "--duration", "-1"], ["appliance record: error:", "--duration"]),
        (["record", "--demonstrator", "scripted", "--board", "Z"], ["appliance record: error:", "--board", "'Z'"]),
        (["link", "--listen", "127.0.0.1:0", "--duration", "5", "--stats-json", "/nonexistent/dir/stats.json"],
         ["appliance link: error:", "--stats-json", "/nonexistent/dir/stats.json"]),
    ],
)
def test_refused_up_front_in_one_line(tmp_path, free_ports_toml, argv, words):
    data = tmp_path / "data"
    proc = subprocess.run([sys.executable, "-m", "appliance", "--config", str(free_ports_toml), "--data-dir", str(data),
                           *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not (data / "recordings").exists()  # nothing was recorded
    assert "listening" not in proc.stdout and "KRC at" not in proc.stdout  # no link, no emulator ran
