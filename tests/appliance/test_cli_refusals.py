"""User mistakes the probes found: each refused up front, in one line with the
usual prefix, exit status 2, before anything is started or recorded.

All cases run through the real command line (``appliance.cli.main``, what
``python -m appliance`` and the ``appliance`` script call) in ONE fresh
interpreter, so the imports are paid once, not once per case. After each
case the interpreter is checked for anything a refusal must not have
started: no child process, no thread, no recordings. One case also runs
as its own ``python -m appliance`` process, for the entry point and the
process exit status.
"""
import json
import subprocess
import sys

import pytest

CASES = {
    "ft_interface": (["ft", "--interface", "bogus", "--samples", "1"],
                     ["appliance ft: error:", "unknown CAN interface 'bogus'"]),
    "emulator_cycle": (["emulator", "--cycle-ms", "0", "--duration", "1"],
                       ["appliance emulator: error:", "--cycle-ms", "1..100"]),
    "record_nan": (["record", "--duration", "nan"], ["appliance record: error:", "--duration", "nan"]),
    "record_negative": (["record", "--duration", "-1"], ["appliance record: error:", "--duration"]),
    "record_board": (["record", "--demonstrator", "scripted", "--board", "Z"],
                     ["appliance record: error:", "--board", "'Z'"]),
    "link_stats_json": (["link", "--listen", "127.0.0.1:0", "--duration", "5", "--stats-json",
                         "/nonexistent/dir/stats.json"],
                        ["appliance link: error:", "--stats-json", "/nonexistent/dir/stats.json"]),
}

# Runs in the fresh interpreter: argv per case on stdin, one JSON result per case on stdout.
_DRIVER = r"""
import contextlib, io, json, multiprocessing, sys, threading, time
from appliance.cli import main

results = {}
for name, argv in json.load(sys.stdin).items():
    out, err = io.StringIO(), io.StringIO()
    cpu = time.process_time()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own refusals
            rc = exc.code
    results[name] = {"rc": rc, "stdout": out.getvalue(), "stderr": err.getvalue(),
                     "cpu_s": time.process_time() - cpu,
                     "children": len(multiprocessing.active_children()),
                     "threads": threading.active_count()}
print(json.dumps(results))
"""


def _argv(tmp_path, config, name, argv):
    return ["--config", str(config), "--data-dir", str(tmp_path / name), *argv]


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """Every case through appliance.cli.main in one interpreter: name -> result."""
    tmp = tmp_path_factory.mktemp("refusals")
    config = tmp / "appliance.toml"
    config.write_text("[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n")
    cases = {name: _argv(tmp, config, name, argv) for name, (argv, _words) in CASES.items()}
    proc = subprocess.run([sys.executable, "-c", _DRIVER], input=json.dumps(cases), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return tmp, json.loads(proc.stdout)


@pytest.mark.parametrize("name", list(CASES))
def test_refused_up_front_in_one_line(refusals, name):
    tmp, results = refusals
    result, words = results[name], CASES[name][1]
    assert result["rc"] == 2, result
    lines = result["stderr"].strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result["stderr"], result["stderr"]
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not (tmp / name / "recordings").exists()  # nothing was recorded
    assert "listening" not in result["stdout"] and "KRC at" not in result["stdout"]  # no link, no emulator ran
    assert result["children"] == 0 and result["threads"] == 1, result  # nothing was started


def test_the_entry_point_exits_2_with_the_one_line(tmp_path, free_ports_toml):
    argv, words = CASES["record_nan"]
    proc = subprocess.run([sys.executable, "-m", "appliance", *_argv(tmp_path, free_ports_toml, "data", argv)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and all(word in lines[0] for word in words), proc.stderr
