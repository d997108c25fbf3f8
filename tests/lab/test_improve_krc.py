"""`appliance improve` on hardware = "krc" against `appliance emulator --black-box` in another process.

Everything the appliance knows of the emulator is what a lab knows. The default run (the
smallest whole session, 1 IP, 2 x 2 EXP, 1 + 1 UP: 7 strokes, in two processes):

1. a new session, the board's plane registered by guarded contacts (--extent nominal: four
   touches), the first strokes' chips weighed on the emulator's MT-SICS balance, then Ctrl-C
   between strokes 2 and 3 (exit 130, the session kept);
2. a second, separate run without a balance configured: it resumes the session on its stored
   board registration and the operator types the weights of strokes 3 to 7 (one refused entry
   first); the session ends and its report is written (exit 0).

The full runs (`slow`, make soak):

1. the smallest whole session (1 IP, 2 x 2 EXP, 1 + 1 UP: 7 strokes, the fewest the session
   allows), the board registered from two corners the lab operator guides the plane to in teach
   mode (the black box's operator port: a person's hand, which the appliance never sees) and
   guarded contacts for its plane, every stroke's chips weighed on the balance (an exploration
   stroke the force stop ended may leave no chips on the tray: its weight is then typed), the
   report written;
2. a new session (--new) without a balance, the board registered by guarded contact alone (its
   plane, then its four edges by touches within the default limits), the weights typed; stdin
   ends after two strokes (exit 2, the session waiting at stroke 3).
"""
import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from appliance.store import SessionStore
from appliance.trials.planing_session import PlaningSession
from tests.support.blackbox import (BOARD_CENTRE_XY_M, BOARD_LENGTH_M, BOARD_TOP_Z_M, BOARD_WIDTH_M, ROOT,
                                    OperatorHand, krc_config)

pytestmark = pytest.mark.early  # minutes long: started first on the two workers (tests/conftest.py)

COUNTS = ["--strokes-ip", "1", "--strokes-exp", "2", "--strokes-up", "1"]  # the smallest session: 7 strokes
TOTAL = 7
CORNERS_XY = {"near-left": (BOARD_CENTRE_XY_M[0] + BOARD_WIDTH_M / 2, BOARD_CENTRE_XY_M[1] - BOARD_LENGTH_M / 2),
              "far-right": (BOARD_CENTRE_XY_M[0] - BOARD_WIDTH_M / 2, BOARD_CENTRE_XY_M[1] + BOARD_LENGTH_M / 2)}


def improve(config: Path, data_dir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "appliance.cli", "improve", "--board", "A", *COUNTS, "--yes",
                             "--config", str(config), "--data-dir", str(data_dir), *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)


def stored(data_dir: Path, index: int = -1):
    with SessionStore(data_dir) as store:
        sessions = store.list_sessions()
        session = PlaningSession.resume(store, sessions[index]["id"])
        entries = [e for e in store.current_operator_entries(kind="chip_weight") if e.session_id == session.session_id]
        rollouts = [json.loads(r["outcome_json"]) for r in store.list_rollouts() if r["session_id"] == session.session_id]
        return sessions, session, session.board_frame(), entries, rollouts


def assert_the_scenes_board(frame, tolerance_m: float = 0.003) -> None:
    """The registered board within ``tolerance_m`` of the scene's (sim/models/scene_planing.xml)."""
    x, y = BOARD_CENTRE_XY_M
    assert abs(frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002 and frame.tilt_deg < 0.5, frame.to_dict()
    assert abs(frame.length_m - BOARD_LENGTH_M) < tolerance_m and abs(frame.width_m - BOARD_WIDTH_M) < tolerance_m
    assert np.allclose(frame.origin_m[:2], (x, y - BOARD_LENGTH_M / 2), atol=tolerance_m), frame.origin_m
    assert abs(frame.along_axis[1]) > 0.999  # the grain along the scene's +y


def drive(process: subprocess.Popen, hand: OperatorHand | None, typed: list[str],
          interrupt_after: int | None = None) -> str:
    """The operator at the command line: guides the plane to the corners asked for (Enter at
    each), types ``typed`` at the weight prompts, then walks away (stdin closed), or presses
    Ctrl-C once stroke ``interrupt_after`` is done; the stderr text."""
    log = []
    for line in process.stderr:
        log.append(line)
        if interrupt_after is not None and f"stroke {interrupt_after}/{TOTAL}" in line:
            process.send_signal(signal.SIGINT)  # Ctrl-C between strokes
            interrupt_after = None
        for corner, (cx, cy) in CORNERS_XY.items():
            if f"over the board's {corner} corner" in line:
                hand.guide_to((cx, cy, BOARD_TOP_Z_M + 0.005))
                process.stdin.write("\n")
                process.stdin.flush()
        if "press Enter to go back to teach mode" in line:  # the link held the arm: teach again
            process.stdin.write("\n")
            process.stdin.flush()
        if "let go of the plane" in line:
            hand.release()
        if "chips weight in g?" in line:
            if typed:
                process.stdin.write(typed.pop(0) + "\n")
                process.stdin.flush()
            else:
                process.stdin.close()
    process.wait(60)
    return "".join(log)


def assert_link_or_force_stop(details: dict, text: str) -> None:
    """A stroke's outcome from the lab runner: ran to its end, or failed in a way the operator was told
    of (the force stop in a noisy exploration stroke; the link, when the shared machine starves the
    1 kHz cycle)."""
    assert details["runner"] == "lab", details
    assert details["trajectory"] in ("done", "aborted_mode", "aborted_link_loss"), details
    if details["failed"]:
        assert ("force stop" in details["failed"] or "link" in details["failed"]), details
        assert f"stroke {details['stroke_number']} failed" in text


def test_a_session_weighed_on_the_balance_then_typed_in_a_second_run_to_its_report(black_box, tmp_path):
    emu, port = black_box
    data = tmp_path / "data"
    first = improve(krc_config(tmp_path / "with-balance.toml", port, emu, scale=True), data, "--extent", "nominal")
    text = drive(first, None, ["0.3", "0.3"], interrupt_after=2)
    assert first.returncode == 130 and "interrupted" in text, text[-3000:]
    assert "board registered: surface at z = " in text and "weighing: tip the chips into the tray" in text
    sessions, session, frame, entries, rollouts = stored(data)
    # the board's plane found by guarded contact within 2 mm of the scene's board top, level
    assert abs(frame.origin_m[2] - BOARD_TOP_Z_M) < 0.002 and frame.tilt_deg < 0.5 and len(frame.points_m) >= 4
    assert frame.method == "nominal" and len(sessions) == 1 and sessions[0]["ended_at"] is None
    assert [r["details"]["stroke_number"] for r in rollouts] == [1, 2]
    for outcome in rollouts:
        assert_link_or_force_stop(outcome["details"], text)
    entries.sort(key=lambda e: e.rollout_id)
    weighed = [e for e in entries if e.operator == "scale"]  # off the serial line
    assert len(entries) == 2 and weighed, entries
    # chips, unless the stroke failed (the link starved by a loaded host, the force stop): then maybe none
    for entry, outcome in zip(entries, rollouts):
        if entry.operator == "scale":
            assert (0.0 if outcome["details"]["failed"] else 0.05) <= entry.value < 2.0, (entry, outcome)

    second = improve(krc_config(tmp_path / "typed.toml", port, emu, scale=False), data)
    typed = ["1,5", "0.41", "0.42", "0.43", "0.44", "0.45"]  # a decimal comma is refused and asked again
    text = drive(second, None, list(typed))
    out = second.stdout.read()
    assert second.returncode == 0, text[-3000:]
    assert f"resuming session {session.session_id} (board A); using its board registration" in text
    assert "decimal comma" in text and "register:" not in text and "weighing:" not in text
    assert "session done: the plane is parked over the board's middle" in text
    sessions, session, frame_after, entries, rollouts = stored(data)
    assert len(sessions) == 1 and session.finished and sessions[0]["ended_at"] is not None
    assert frame_after.to_dict() == frame.to_dict()
    assert [r["details"]["stroke_number"] for r in rollouts] == list(range(1, TOTAL + 1))
    for outcome in rollouts[2:]:
        assert_link_or_force_stop(outcome["details"], text)
    entries.sort(key=lambda e: e.rollout_id)
    assert [e.value for e in entries[2:]] == [float(v) for v in typed[1:]]
    assert all(e.operator != "scale" for e in entries[2:])
    report = json.loads(Path(out.strip().splitlines()[-1]).read_text())
    assert report["finished"] and set(report["samples_g"]) == {"IP", "EXP1", "UP1", "EXP2", "UP2"}
    assert sum(len(v) for v in report["samples_g"].values()) == TOTAL


@pytest.mark.slow
def test_a_session_on_the_balance_then_a_second_run_with_typed_weights(black_box, tmp_path):
    emu, port = black_box
    data = tmp_path / "data"
    hand = OperatorHand(emu)
    try:
        first = improve(krc_config(tmp_path / "with-balance.toml", port, emu, scale=True), data, "--extent", "corners")
        err = drive(first, hand, ["0.3"] * TOTAL)  # typed only where the balance gave no reading
        out = first.stdout.read()
        assert first.returncode == 0, err[-3000:]
        assert "board registered: surface at z = " in err and "weighing: tip the chips into the tray" in err
        sessions, session, frame, entries, rollouts = stored(data)
        assert frame.method == "corners"
        assert_the_scenes_board(frame)
        assert session.finished and len(entries) == len(rollouts) == TOTAL and sessions[0]["ended_at"] is not None
        failed = [o["details"]["stroke_number"] for o in rollouts if o["details"]["failed"]]
        for outcome in rollouts:
            assert_link_or_force_stop(outcome["details"], err)
        # Every stroke that ran to its end weighed on the balance; one the force stop ended may have
        # left chips on the tray, or none (then its weight was typed).
        entries.sort(key=lambda e: e.rollout_id)  # stroke order, as the rollouts
        assert all(e.operator == "scale" for e, o in zip(entries, rollouts) if not o["details"]["failed"]), \
            (failed, [e.operator for e in entries])
        weighed = [e for e in entries if e.operator == "scale"]
        assert len(weighed) >= 3, (failed, [e.operator for e in entries])
        assert all(0.05 < e.value < 2.0 for e in weighed), [e.value for e in weighed]  # chips, off the serial line
        report = json.loads(Path(out.strip().splitlines()[-1]).read_text())
        assert report["finished"] and set(report["samples_g"]) == {"IP", "EXP1", "UP1", "EXP2", "UP2"}

        second = improve(krc_config(tmp_path / "typed.toml", port, emu, scale=False), data, "--new")
        text = drive(second, hand, ["1,5", "0.41", "0.42"])  # a decimal comma is refused and asked again
    finally:
        hand.close()
    assert second.returncode == 2 and "no more input: session" in text and "waits at stroke 3" in text, text[-3000:]
    assert "decimal comma" in text and "resuming" not in text and "far end: " in text and "(probe)" in text
    sessions, session, frame2, entries, rollouts = stored(data)
    assert len(sessions) == 2 and session.session_id == sessions[1]["id"] and not session.finished
    assert frame2.method == "probe" and len(frame2.points_m) > 4
    assert_the_scenes_board(frame2)
    assert [e.value for e in entries] == [0.41, 0.42] and all(e.operator != "scale" for e in entries)
