"""End to end across processes: `python -m sim.ati_device_cli` in a subprocess, read
over python-can's socketcand interface (TCP loopback) and over RDT (UDP loopback)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.ati.bus import open_can_bus
from drivers.ati.netcanoem import NetCanOemSensor
from drivers.ati.rdt import RdtSensor
from sim.ft_transducer import MINI45_NOISE_STD

REPO = Path(__file__).resolve().parents[2]
TRUTH = np.array([4.5, -3.25, 18.0, 0.12, -0.07, 0.02])
# per-sample bound: 6 sigma of the noise plus the int16 gauge quantisation
SAMPLE_TOLERANCE = 6 * MINI45_NOISE_STD + np.array([0.02, 0.02, 0.02, 5e-4, 5e-4, 5e-4])


def _mean_tolerance(n):
    return 5 * MINI45_NOISE_STD / np.sqrt(n) + np.array([0.005, 0.005, 0.005, 1e-4, 1e-4, 1e-4])


@pytest.fixture(scope="module")
def emulator():
    command = [sys.executable, "-m", "sim.ati_device_cli", "--port", "0", "--rdt-port", "0", "--no-offset",
               "--wrench", *map(str, TRUTH)]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ports = {}
    deadline = time.monotonic() + 15
    while len(ports) < 2 and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("READY"):
            kind, address = line.split()[1:3]
            ports[kind] = int(address.rsplit(":", 1)[1])
    if len(ports) < 2:
        proc.kill()
        pytest.fail(f"emulator did not start: {proc.stderr.read()}")
    yield ports
    proc.terminate()
    assert proc.wait(timeout=5) == 0


def test_netcanoem_over_socketcand_reads_the_truth(emulator):
    bus = open_can_bus("socketcand", "can0", port=emulator["socketcand"])
    with NetCanOemSensor(bus) as sensor:
        assert sensor.connect().serial == "FT24145"
        samples = np.array([sensor.read(0.2).wrench for _ in range(300)])
    assert np.all(np.abs(samples - TRUTH) < SAMPLE_TOLERANCE)
    assert np.all(np.abs(samples.mean(axis=0) - TRUTH) < _mean_tolerance(len(samples)))
    stats = sensor.stats
    assert stats.samples - stats.unsolicited + stats.lost == stats.requests == 300
    assert stats.malformed == 0 and stats.incomplete == 0


def test_poll_pair_at_1khz_across_processes(emulator):
    bus = open_can_bus("socketcand", "can0", port=emulator["socketcand"])
    with NetCanOemSensor(bus) as sensor:
        sensor.connect()
        received = 0
        next_t = time.monotonic()
        for _ in range(500):  # 0.5 s of the link-process pattern: collect, request, idle
            if sensor.collect() is not None:
                received += 1
            sensor.request()
            next_t += 0.001
            sensor.wait(max(next_t - time.monotonic(), 0))
            time.sleep(max(next_t - time.monotonic(), 0))
        time.sleep(0.02)
        received += sensor.collect() is not None
        stats = sensor.stats
        # every poll is accounted for: answered, or lost (no reply within 50 ms);
        # the machine is shared, so a few may be lost here (bench_ft measures 60 s)
        assert stats.samples - stats.unsolicited + stats.lost == 500, stats
        assert received + stats.superseded == stats.samples, stats
        assert stats.lost <= 50 and stats.malformed == 0 and stats.incomplete == 0, stats


def _appliance_ft(*args):
    return subprocess.run([sys.executable, "-m", "appliance.commands.ft", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60, env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_appliance_ft_json_reports_the_true_wrench(emulator):
    result = _appliance_ft("--interface", "socketcand", "--channel", "can0", "--host", "127.0.0.1",
                           "--port", str(emulator["socketcand"]), "--samples", "40", "--rate-hz", "400", "--json")
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(lines) == 40
    wrenches = np.array([[d[k] for k in ("fx", "fy", "fz", "tx", "ty", "tz")] for d in lines])
    assert all(d["status"] == 0 and isinstance(d["time"], float) for d in lines)
    assert np.all(np.abs(wrenches - TRUTH) < SAMPLE_TOLERANCE)
    assert np.all(np.abs(wrenches.mean(axis=0) - TRUTH) < _mean_tolerance(len(wrenches)))
    assert json.loads(result.stderr.splitlines()[0])["device"]["serial"] == "FT24145"


def test_appliance_ft_plain_text_prints_device_info(emulator):
    result = _appliance_ft("--port", str(emulator["socketcand"]), "--samples", "3")
    assert result.returncode == 0, result.stderr
    assert "serial FT24145" in result.stdout and "firmware 2.1.307" in result.stdout
    assert len([line for line in result.stdout.splitlines() if line.strip().endswith("0x0000")]) == 3


def test_appliance_ft_wrong_base_id_exits_2_without_traceback(emulator):
    result = _appliance_ft("--port", str(emulator["socketcand"]), "--base-id", "0x33", "--timeout-s", "0.2")
    assert result.returncode == 2
    assert "base id 0x33" in result.stderr and "Traceback" not in result.stderr


def test_appliance_ft_no_server_exits_2_without_traceback(emulator):
    result = _appliance_ft("--port", "1", "--timeout-s", "0.2")
    assert result.returncode == 2
    assert "no socketcand server at 127.0.0.1:1" in result.stderr and "Traceback" not in result.stderr


def test_appliance_ft_rdt_across_processes(emulator):
    result = _appliance_ft("--protocol", "rdt", "--port", str(emulator["rdt"]), "--samples", "20", "--json")
    assert result.returncode == 0, result.stderr
    wrenches = np.array([[json.loads(line)[k] for k in ("fx", "fy", "fz", "tx", "ty", "tz")]
                         for line in result.stdout.splitlines()])
    assert len(wrenches) == 20 and np.all(np.abs(wrenches - TRUTH) < 6 * MINI45_NOISE_STD + 1e-5)


def test_rdt_sensor_across_processes(emulator):
    with RdtSensor(port=emulator["rdt"]) as sensor:
        sensor.connect()
        samples = np.array([sensor.read(0.2).wrench for _ in range(100)])
    assert np.all(np.abs(samples.mean(axis=0) - TRUTH) < _mean_tolerance(len(samples)))
