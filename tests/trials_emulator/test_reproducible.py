"""The same lockstep session twice over the real FRI/CAN path, once with the host loaded by a CPU burner:
`appliance improve --rounds 1` (scripted demonstration + 3 IP / 3 EXP / 3 UP strokes, board B: the
shortest demonstration and strokes) gives identical chips weights and identical policy weights after
the update, because the appliance holds the lockstep clock. The slow variant (make soak) runs the
README's full board-A session twice and compares the Table 3.1 rows."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from appliance.store import SessionStore

ROOT = Path(__file__).resolve().parents[2]
COUNTS = ["--strokes-ip", "3", "--strokes-exp", "3", "--strokes-up", "3", "--rounds", "1"]


def improve(data_dir: Path, config: Path, board: str = "B", counts=COUNTS, timeout_s: float = 1500.0):
    return subprocess.run([sys.executable, "-m", "appliance.cli", "improve", "--board", board, "--auto-scale", "--seed", "0",
                           "--data-dir", str(data_dir), "--config", str(config), *counts],
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout_s)


def outcome(data_dir: Path) -> dict:
    """Chips weights per stroke, the force weights of every policy row, the PI2 states and the report's row."""
    with SessionStore(data_dir) as store:
        iteration = {r["id"]: r["iteration"] for r in store.list_rollouts()}
        entries = sorted(store.current_operator_entries(kind="chip_weight"), key=lambda e: iteration[e.rollout_id])
        policies = [store.get_policy(p["id"]) for p in store.list_policies()]
        stroke_weights = [np.frombuffer(r["parameters"], dtype=float) for r in
                          sorted(store.list_rollouts(), key=lambda r: r["iteration"])]
    report = json.loads(next((data_dir / "reports").glob("session-*/report.json")).read_text())
    return {"chips_g": [e.value for e in entries],
            "updates": {p["name"]: p["parameters"]["force_weights"] for p in policies if p["kind"] == "force_weights"},
            "ip": next(np.frombuffer(p["weights"], dtype=float) for p in policies if p["name"] == "IP"),
            "pi2_states": [p["parameters"]["state"] for p in policies if p["kind"] == "pi2_state"],
            "stroke_weights": stroke_weights, "row": report["table_3_1"], "reproduce": report["reproduce"]}


@pytest.fixture
def free_ports_toml(tmp_path):
    path = tmp_path / "appliance.toml"
    path.write_text("[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n")
    return path


@pytest.mark.early  # minutes (two 9-stroke sessions): started first on the two workers (tests/conftest.py)
def test_the_same_lockstep_session_twice_one_under_a_cpu_burner_gives_identical_weights(tmp_path, free_ports_toml):
    quiet = improve(tmp_path / "quiet", free_ports_toml)
    assert quiet.returncode == 0, quiet.stderr[-3000:]
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])  # competes for a core the whole run
    try:
        loaded = improve(tmp_path / "loaded", free_ports_toml)
    finally:
        burner.kill()
        burner.wait()
    assert loaded.returncode == 0, loaded.stderr[-3000:]
    a, b = outcome(tmp_path / "quiet"), outcome(tmp_path / "loaded")
    assert len(a["chips_g"]) == 9 and a["chips_g"] == b["chips_g"]
    assert sum(g > 0 for g in a["chips_g"]) >= 6  # the strokes cut: the weights compared are not all zero
    np.testing.assert_array_equal(a["ip"], b["ip"])  # the demonstration was imitated identically
    assert set(a["updates"]) == {"UP1"} and a["updates"] == b["updates"]  # bit-identical float lists
    assert not np.array_equal(a["updates"]["UP1"], a["ip"])  # the update moved the policy
    assert a["pi2_states"] == b["pi2_states"]
    for x, y in zip(a["stroke_weights"], b["stroke_weights"]):
        np.testing.assert_array_equal(x, y)
    assert a["row"] == b["row"]
    record = a["reproduce"]
    assert record["seed"] == 0 and record["board"] == "B" and record["clock_held"] is True
    assert len(record["demonstration"]["sha256"]) == 64 and record["versions"]["mujoco"]
    assert record["settings"]["strokes_ip"] == 3 and record["settings"]["rounds"] == 1


@pytest.mark.slow
def test_two_full_board_a_sessions_of_the_same_seed_give_identical_table_rows(tmp_path, free_ports_toml):
    """The README's `appliance improve --board A --auto-scale` (70 strokes), twice: identical rows."""
    runs = {}
    for name in ("first", "second"):
        done = improve(tmp_path / name, free_ports_toml, board="A", counts=[], timeout_s=4 * 3600.0)
        assert done.returncode == 0, done.stderr[-3000:]
        runs[name] = outcome(tmp_path / name)
    a, b = runs["first"], runs["second"]
    assert len(a["chips_g"]) == 70 and a["chips_g"] == b["chips_g"]
    assert a["updates"] == b["updates"] and a["row"] == b["row"]
