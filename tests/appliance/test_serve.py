"""`appliance serve` on the emulator: it comes up holding the robot, and Ctrl-C (SIGINT to the
whole process group, as a terminal sends it) stops every process cleanly, without a traceback."""
import os
import signal
import subprocess
import sys
import time


def test_ctrl_c_stops_the_appliance_and_its_processes_cleanly(tmp_path, free_ports_toml):
    proc = subprocess.Popen(
        [sys.executable, "-m", "appliance", "--config", str(free_ports_toml), "--data-dir", str(tmp_path), "serve"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    lines = []
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "robot holding" in line:
                break
        assert any("robot holding" in line for line in lines), "".join(lines)
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    output = "".join(lines) + rest
    assert proc.returncode == 0, output
    assert "stopped cleanly" in output
    assert "Traceback" not in output and "KeyboardInterrupt" not in output, output
