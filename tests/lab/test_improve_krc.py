"""`appliance improve` on hardware = "krc" against `appliance emulator --black-box` in another process.

One session of the smallest size (1 IP, 2 x 2 EXP, 1 + 1 UP: 7 strokes) in two runs: the first
registers the board by guarded contact and weighs the chips on the emulator's MT-SICS balance,
and is interrupted (Ctrl-C) after three strokes; the second, without a balance configured,
resumes the session on its stored board registration with the weights typed on stdin, and
writes the report. Everything the appliance knows of the emulator is what a lab knows.
"""
import json
import signal
import subprocess
import sys
from pathlib import Path

from appliance.store import SessionStore
from appliance.trials.planing_session import PlaningSession
from blackbox import BOARD_TOP_Z_M, ROOT, krc_config

COUNTS = ["--strokes-ip", "1", "--strokes-exp", "2", "--strokes-up", "1"]  # the smallest session: 7 strokes
TOTAL = 7
FIRST_RUN = 3  # strokes weighed on the balance before Ctrl-C


def improve(config: Path, data_dir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "appliance.cli", "improve", "--board", "A", *COUNTS, "--yes",
                             "--config", str(config), "--data-dir", str(data_dir), *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)


def stored(data_dir: Path):
    with SessionStore(data_dir) as store:
        sessions = store.list_sessions()
        session = PlaningSession.resume(store, sessions[-1]["id"])
        entries = [e for e in store.current_operator_entries(kind="chip_weight") if e.session_id == session.session_id]
        rollouts = [json.loads(r["outcome_json"]) for r in store.list_rollouts() if r["session_id"] == session.session_id]
        return sessions, session, session.board_frame(), entries, rollouts


def test_a_session_weighed_on_the_balance_then_resumed_with_typed_weights(black_box, tmp_path):
    emu, port = black_box
    data = tmp_path / "data"
    first = improve(krc_config(tmp_path / "with-balance.toml", port, emu, scale=True), data)
    first.stdin.close()
    log = []
    for line in first.stderr:
        log.append(line)
        if f"stroke {FIRST_RUN}/{TOTAL}" in line:
            first.send_signal(signal.SIGINT)  # Ctrl-C between strokes
            break
    log += first.stderr.readlines()
    first.wait(60)
    text = "".join(log)
    assert first.returncode == 130 and "interrupted" in text, text[-3000:]
    assert "board registered: surface at z = " in text and "weighing: tip the chips into the tray" in text
    sessions, session, frame, entries, rollouts = stored(data)
    # the board found by guarded contact within 2 mm of the scene's board top, level, from >= 3 contacts
    assert abs(frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002 and frame.tilt_deg < 0.5 and len(frame.points_m) >= 3
    assert frame.method == "probe" and len(sessions) == 1 and sessions[0]["ended_at"] is None
    weighed = entries[:FIRST_RUN]
    assert [e.operator for e in weighed] == ["scale"] * FIRST_RUN
    assert all(0.05 < e.value < 2.0 for e in weighed), [e.value for e in weighed]  # chips, off the serial line

    typed = [f"0.{40 + i}" for i in range(TOTAL - len(entries))]
    second = improve(krc_config(tmp_path / "typed.toml", port, emu, scale=False), data)
    out, err = second.communicate("1,5\n" + "\n".join(typed) + "\n", timeout=600)  # one refused entry first
    assert second.returncode == 0, err[-3000:]
    assert f"resuming session {session.session_id} (board A); using its board registration" in err
    assert "decimal comma" in err and "register:" not in err
    sessions, session, frame_after, entries, rollouts = stored(data)
    assert session.finished and len(entries) == len(rollouts) == TOTAL and sessions[0]["ended_at"] is not None
    assert [e.value for e in entries[-len(typed):]] == [float(w) for w in typed]
    assert frame_after.to_dict() == frame.to_dict()
    for outcome in rollouts:
        details = outcome["details"]
        assert details["runner"] == "lab" and details["trajectory"] in ("done", "aborted_mode"), details
        if details["failed"]:  # a force stop in an exploration stroke: reported, reset, weighed all the same
            assert "force stop" in details["failed"] and f"stroke {details['stroke_number']} failed" in text + err
    report = json.loads(Path(out.strip().splitlines()[-1]).read_text())
    assert report["finished"] and set(report["samples_g"]) == {"IP", "EXP1", "UP1", "EXP2", "UP2"}
