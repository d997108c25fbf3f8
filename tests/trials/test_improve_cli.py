"""`appliance improve --simulated`: killed with SIGKILL between strokes, the same command resumes."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from appliance.store import SessionStore

COUNTS = ["--strokes-ip", "4", "--strokes-exp", "3", "--strokes-up", "3"]
TOTAL = 16


def improve(data_dir, *extra):
    return subprocess.Popen([sys.executable, "-m", "appliance.cli", "improve", "--board", "C", "--simulated",
                             "--seed", "2", "--data-dir", str(data_dir), *COUNTS, *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])


def answer_prompts(process, weights, stop_at_prompt=None):
    """Answer each chips-weight prompt with the next weight; at prompt number stop_at_prompt
    (1-based, counted in this process) kill the process instead. Returns the prompts seen."""
    prompts = 0
    for line in process.stderr:
        if "chips weight in g?" in line:
            prompts += 1
            if prompts == stop_at_prompt:
                os.kill(process.pid, signal.SIGKILL)
                process.wait()
                return prompts
            process.stdin.write(weights.pop(0) + "\n")
            process.stdin.flush()
    process.wait()
    return prompts


def stored_weights(data_dir):
    with SessionStore(data_dir) as store:
        rollouts = {r["id"]: r["iteration"] for r in store.list_rollouts()}
        entries = store.current_operator_entries(kind="chip_weight")
        sessions = store.list_sessions()
        return [e.value for e in sorted(entries, key=lambda e: rollouts[e.rollout_id])], sessions, len(rollouts)


def test_kill_while_waiting_for_a_weight_then_resume_with_the_same_command(tmp_path):
    typed = [f"{0.10 + 0.01 * i:.2f}" for i in range(TOTAL)]
    queue = list(typed)
    first = improve(tmp_path)
    answer_prompts(first, queue, stop_at_prompt=8)  # 7 weights entered, stroke 8 planed, then SIGKILL
    assert first.returncode == -signal.SIGKILL
    weights, sessions, rollouts = stored_weights(tmp_path)
    assert weights == [float(w) for w in typed[:7]] and rollouts == 8 and sessions[0]["ended_at"] is None
    second = improve(tmp_path)
    answer_prompts(second, queue)
    out = second.stdout.read()
    assert second.returncode == 0, out
    weights, sessions, rollouts = stored_weights(tmp_path)
    assert weights == [float(w) for w in typed] and rollouts == TOTAL
    assert len(sessions) == 1 and sessions[0]["ended_at"] is not None
    report = json.loads(Path(out.strip().splitlines()[-1]).read_text())
    assert report["samples_g"]["IP"] == [float(w) for w in typed[:4]] and report["finished"]


def test_kill_during_an_auto_scale_run_then_resume(tmp_path):
    first = improve(tmp_path, "--auto-scale")
    for line in first.stderr:
        if f"stroke 6/{TOTAL}" in line:
            os.kill(first.pid, signal.SIGKILL)
            break
    first.wait()
    weights_before, sessions, _ = stored_weights(tmp_path)
    assert 6 <= len(weights_before) < TOTAL and sessions[0]["ended_at"] is None
    second = improve(tmp_path, "--auto-scale")
    out, err = second.communicate(timeout=120)
    assert second.returncode == 0, err
    assert f"resuming session {sessions[0]['id']}" in err
    weights, sessions, rollouts = stored_weights(tmp_path)
    assert len(weights) == rollouts == TOTAL and weights[:len(weights_before)] == weights_before
    assert len(sessions) == 1 and sessions[0]["ended_at"] is not None
    assert Path(out.strip().splitlines()[-1]).is_file()
