"""sim at run time loads only the drivers' codecs that the import contract allows.

lint-imports (``make test``) reads the import statements; this test runs the
imports, so it also sees what packages' ``__init__`` modules and lazy
imports pull in (``drivers.scale`` once loaded its serial driver for the
emulated balance's MT-SICS formatter).
"""
import json
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import sim

REPO = Path(__file__).resolve().parents[2]


def _allowed_driver_modules() -> set[str]:
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c.get("source_modules") == ["sim"]]
    return {rule.split("->")[1].strip() for rule in contract["ignore_imports"]}


def test_every_sim_module_loads_only_allowed_driver_modules():
    names = [m.name for m in pkgutil.walk_packages(sim.__path__, "sim.")]
    assert "sim.emulator" in names and "sim.planing.balance" in names
    script = ("import importlib, json, sys\n"
              f"for name in {names!r}:\n    importlib.import_module(name)\n"
              "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
              "('drivers', 'calibration', 'recorder', 'appliance', 'ui'))))")
    out = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = set(json.loads(out.stdout.splitlines()[-1]))
    allowed = _allowed_driver_modules()
    packages = {".".join(name.split(".")[:i]) for name in allowed for i in range(1, name.count(".") + 1)}
    assert loaded - allowed - packages == set()
    assert "drivers.fri.codec" in loaded  # the check sees what sim does load
