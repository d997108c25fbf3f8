"""The planing improvement session: end to end, crash/resume, corrections, refusals, report."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from appliance.learning.exploration import Exploration
from appliance.learning.pi2 import PI2
from appliance.store import SessionStore
from appliance.trials.planing_session import (PHASES, PlaningSession, SessionError, SessionSettings, chips_cost,
                                              find_unfinished_session)
from appliance.trials.session_driver import run_session, scale_weight_source
from appliance.trials.stroke_runner import SimulatedStrokeRunner
from appliance.trials.weights import WeightEntryError

from .conftest import SMALL


def full_run(store, demo, tmp_path, settings=SMALL, board="B"):
    session = PlaningSession.create(store, demo, board, settings)
    runner = SimulatedStrokeRunner(board, seed=settings.seed, state_path=tmp_path / "board.npz")
    seen = []
    report = run_session(session, runner, scale_weight_source, progress=lambda f, m: seen.append((f, m)))
    return session, report, seen


def test_end_to_end_auto_scale_session(store, demo_b, tmp_path):
    session, report, seen = full_run(store, demo_b, tmp_path)
    assert session.finished and session.pending() is None
    assert [len(session.samples()[p]) for p in PHASES] == [4, 3, 3, 3, 3]
    assert len(seen) == 16 and seen[-1][0] == 1.0 and "UP2 3/3" in seen[-1][1]
    # every stroke is a stored rollout with its weight; the weights are the scale's readings
    rollouts = [r for r in store.list_rollouts() if r["session_id"] == session.session_id]
    assert [r["iteration"] for r in rollouts] == list(range(16))
    entries = store.current_operator_entries(kind="chip_weight")
    assert len(entries) == 16 and all(e.unit == "g" and e.operator == "scale" for e in entries)
    readings = [json.loads(r["outcome_json"])["scale_reading_g"] for r in rollouts]
    assert [e.value for e in entries] == readings
    # the session row is closed; the imitation is 5 DMPs with 14 kernels and a small force error
    assert store.list_sessions()[0]["ended_at"] is not None
    assert session.policy.force_weights.shape == (1, 14) and session.policy.fit_rmse["normal_force_n"] < 1.0
    # exploration strokes are the round's start weights plus its stored noise, force DMP only
    exp1 = [s for s in session.strokes if s.phase == "EXP1"]
    start = session.rounds[1].start_state
    for s in exp1:
        assert np.allclose(s.force_weights, np.asarray(start["weights"]) + np.asarray(start["noise"])[s.phase_index])
    assert all(np.array_equal(s.force_weights, session.policy.force_weights) for s in session.strokes if s.phase == "IP")
    # report files and the Table 3.1 columns
    row = report.rows[0]
    for column in ("board", "IP", "UP1", "UP2", "p(IP<UP1)", "p(IP<UP2)", "p(UP1<UP2)"):
        assert column in row
    assert row["IP"] == pytest.approx(np.mean(session.samples()["IP"]))
    for path in report.figure_paths + [report.json_path]:
        assert Path(path).is_file() and Path(path).stat().st_size > 500
    assert {Path(p).suffix for p in report.figure_paths} == {".png", ".svg"}
    document = json.loads(Path(report.json_path).read_text())
    assert document["table_3_1"]["p(IP<UP2)"] == pytest.approx(row["p(IP<UP2)"])
    assert document["thesis_table_3_1"]["IP"] == 0.25
    assert len(document["strokes"]) == 16 and document["finished"] is True


@pytest.fixture(scope="module")
def reference(tmp_path_factory, demo_b):
    """One uninterrupted small session on board B (with its store open)."""
    root = tmp_path_factory.mktemp("reference")
    with SessionStore(root / "data") as store:
        yield full_run(store, demo_b, root)[0]


def test_pi2_update_equals_a_direct_pi2_run_on_the_entered_costs(reference):
    session = reference
    seed = int(np.random.SeedSequence([SMALL.seed, 1]).generate_state(1)[0])
    exploration = Exploration.diagonal(session.policy.force_weights, [0], 0.40, seed=seed)
    pi2 = PI2(session.policy.force, session.policy.dt_s, exploration, n_rollouts=3, evaluate_noiseless=False,
              n_steps=session.policy.n_steps)
    # the session's baseline: the imitated policy's mean measured cost
    pi2.set_baseline_cost(float(np.mean([math.exp(-2 * g) for g in session.samples()["IP"]])))
    for grams in session.samples()["EXP1"]:
        pi2.tell(pi2.ask(), math.exp(-2 * grams))
    assert np.array_equal(pi2.weights, session.rounds[1].update_weights)
    assert all(np.array_equal(s.force_weights, pi2.weights) for s in session.strokes if s.phase == "UP1")
    # round 2 explores with 0.30 of the imitated weights' variance around UP1
    cov = np.asarray(session.rounds[2].start_state["exploration"]["covariances"]["0"])
    assert np.allclose(np.diag(cov), 0.30 * np.var(session.policy.force_weights))
    assert np.array_equal(np.asarray(session.rounds[2].start_state["weights"]), session.rounds[1].update_weights)


@pytest.mark.parametrize("crash_after", [0, 5, 9, 15])
def test_discarding_the_session_and_resuming_gives_the_uninterrupted_result(tmp_path, demo_b, reference, crash_after):
    expected = reference.samples()
    expected_up2 = reference.rounds[2].update_weights
    with SessionStore(tmp_path / "crashed") as store:
        session = PlaningSession.create(store, demo_b, "B", SMALL)
        runner = SimulatedStrokeRunner("B", seed=SMALL.seed, state_path=tmp_path / "crash" / "board.npz")
        for _ in range(crash_after):
            outcome = runner.run_stroke(session.next_stroke_policy())
            session.record_stroke(outcome)
            session.enter_weight(outcome.scale_reading_g, operator="scale")
        # one more stroke runs, then the appliance dies before its weight is entered
        session.record_stroke(runner.run_stroke(session.next_stroke_policy()))
        session_id = session.session_id
        del session, runner
    with SessionStore(tmp_path / "crashed") as store:
        resumed = PlaningSession.resume(store, session_id)
        pending = resumed.pending()
        assert (pending.stroke_index, pending.awaiting) == (crash_after, "weight")
        assert find_unfinished_session(store, "B", None, SMALL) == session_id
        runner = SimulatedStrokeRunner("B", seed=SMALL.seed, state_path=tmp_path / "crash" / "board.npz")
        run_session(resumed, runner, scale_weight_source)
        assert resumed.samples() == expected
        assert np.array_equal(resumed.rounds[2].update_weights, expected_up2)
        assert len(store.current_operator_entries(kind="chip_weight")) == resumed.total_strokes
        assert find_unfinished_session(store, "B", None, SMALL) is None


def test_resume_writes_the_derived_state_a_crash_left_out(store, demo_b, tmp_path):
    session = PlaningSession.create(store, demo_b, "B", SMALL)
    runner = SimulatedStrokeRunner("B", seed=SMALL.seed)
    for _ in range(4):  # the IP phase, weights typed by hand, straight into the store
        session.record_stroke(runner.run_stroke(session.next_stroke_policy()))
        stroke = session.strokes[-1]
        store.add_operator_entry("chip_weight", 0.2, "g", session_id=session.session_id, rollout_id=stroke.rollout_id)
        stroke.entry = store.current_operator_entries(kind="chip_weight", rollout_id=stroke.rollout_id)[0]
    # the process died before round 1's PI2 state was written
    assert not [p for p in store.list_policies() if p["kind"] == "pi2_state"]
    resumed = PlaningSession.resume(store, session.session_id)
    assert resumed.pending().phase == "EXP1"
    states = [p for p in store.list_policies() if p["kind"] == "pi2_state"]
    assert len(states) == 1
    fresh = PlaningSession.create(SessionStore(tmp_path / "other"), demo_b, "B", SMALL)
    for _ in range(4):
        fresh.record_stroke(runner.run_stroke(fresh.next_stroke_policy()))
        fresh.enter_weight("0.2")
    assert fresh.rounds[1].start_state == resumed.rounds[1].start_state


def test_every_entry_persists_the_pi2_state(store, demo_b):
    session = PlaningSession.create(store, demo_b, "B", SMALL)
    runner = SimulatedStrokeRunner("B", seed=SMALL.seed)
    counts = []
    for _ in range(7):
        session.record_stroke(runner.run_stroke(session.next_stroke_policy()))
        session.enter_weight("0.25 g")
        counts.append(len([p for p in store.list_policies() if p["kind"] == "pi2_state"]))
    # IP strokes: none; round 1 start after the 4th; one per exploration entry after
    assert counts == [0, 0, 0, 1, 2, 3, 4]
    latest = store.get_policy(max(p["id"] for p in store.list_policies() if p["kind"] == "pi2_state"))
    assert latest["parameters"]["state"]["update_index"] == 1
    assert latest["parameters"]["state"]["history"][0]["rollout_costs"] == [chips_cost(0.25)] * 3


def run_phase(session, runner, grams):
    for g in grams:
        session.record_stroke(runner.run_stroke(session.next_stroke_policy()))
        session.enter_weight(str(g))


def test_correction_keeps_the_audit_trail_and_the_update_uses_the_current_values(store, demo_b):
    session = PlaningSession.create(store, demo_b, "B", SMALL)
    runner = SimulatedStrokeRunner("B", seed=SMALL.seed)
    run_phase(session, runner, [0.2, 0.21, 0.22, 0.23, 0.1, 0.3, 0.2])
    first_update = session.rounds[1].update_weights.copy()
    # correct EXP1 stroke 2 (index 5) before any UP1 stroke ran: the update is recomputed
    new_id = session.correct_weight(5, "0.05 g", "scale was not tared")
    trail = session.weight_history(5)
    assert [e.value for e in trail] == [0.3, 0.05] and trail[-1].id == new_id
    assert trail[-1].reason == "scale was not tared" and trail[-1].supersedes_id == trail[0].id
    assert session.samples()["EXP1"] == [0.1, 0.05, 0.2]
    assert not np.array_equal(first_update, session.rounds[1].update_weights)
    # ... to exactly what PI2 gives with the corrected costs
    pi2 = PI2.from_dict(session.rounds[1].start_state)
    for g in (0.1, 0.05, 0.2):
        pi2.tell(pi2.ask(), chips_cost(g))
    assert np.array_equal(pi2.weights, session.rounds[1].update_weights)
    # UP1 runs with the recomputed update; a correction after that is recorded as late
    run_phase(session, runner, [0.3])
    assert np.array_equal(session.strokes[-1].force_weights, pi2.weights)
    session.correct_weight(4, "0.4", "misread")
    assert np.array_equal(session.rounds[1].update_weights, pi2.weights)
    report = json.loads(Path(session.report().json_path).read_text())
    assert report["late_corrections"] == [{"stroke_index": 4, "round": 1, "grams": 0.4, "reason": "misread"}]
    # and a resumed session sees the same current values and the same fixed update
    resumed = PlaningSession.resume(store, session.session_id)
    assert resumed.samples() == session.samples()
    assert np.array_equal(resumed.rounds[1].update_weights, pi2.weights)
    assert [w["corrected"] for w in resumed.weights()][4:6] == [True, True]


def test_refusals_of_bad_weights_and_wrong_steps(store, demo_b):
    session = PlaningSession.create(store, demo_b, "B", SMALL)
    runner = SimulatedStrokeRunner("B", seed=SMALL.seed)
    with pytest.raises(SessionError, match="no stroke waits for a weight"):
        session.enter_weight("0.2")
    session.record_stroke(runner.run_stroke(session.next_stroke_policy()))
    with pytest.raises(SessionError, match="waits for its chips weight"):
        session.next_stroke_policy()
    for bad in ("", "-1", "nan", "0.2 kg", "70"):
        with pytest.raises(WeightEntryError):
            session.enter_weight(bad)
    assert store.current_operator_entries() == []  # nothing refused was stored
    assert session.enter_weight("210 mg") == pytest.approx(0.21)
    with pytest.raises(SessionError, match="reason"):
        session.correct_weight(0, "0.2", "  ")
    with pytest.raises(SessionError, match="stroke 2 has no chips weight"):
        session.correct_weight(1, "0.2", "typo")
    with pytest.raises(WeightEntryError):
        session.correct_weight(0, "-3", "typo")
    assert [e.value for e in session.weight_history(0)] == [pytest.approx(0.21)]


def test_one_round_stops_after_up1_and_its_update_is_the_two_round_sessions_first(store, demo_b, tmp_path):
    import dataclasses

    one, report, seen = full_run(store, demo_b, tmp_path / "one", settings=dataclasses.replace(SMALL, rounds=1))
    assert one.finished and [len(one.samples()[p]) for p in PHASES] == [4, 3, 3, 0, 0]
    assert len(seen) == 10 and "UP1 3/3" in seen[-1][1]
    row = report.rows[0]
    assert row["UP2"] is None and row["p(IP<UP2)"] is None and row["p(IP<UP1)"] is not None
    two, _, _ = full_run(store, demo_b, tmp_path / "two")
    up1 = [p for p in store.list_policies() if p["name"] == "UP1" and p["kind"] == "force_weights"]
    by_session = {p["session_id"]: store.get_policy(p["id"])["parameters"]["force_weights"] for p in up1}
    assert by_session[one.session_id] == by_session[two.session_id]  # the same first round, bit for bit


def test_a_session_stored_before_a_setting_existed_is_found_to_resume(store, demo_b):
    session = PlaningSession.create(store, demo_b, "B", SMALL)
    import sqlite3

    with sqlite3.connect(store.path) as db:  # as an older version stored it: without "rounds"
        (text,) = db.execute("SELECT config_json FROM sessions WHERE id = ?", (session.session_id,)).fetchone()
        config = json.loads(text)
        del config["settings"]["rounds"]
        db.execute("UPDATE sessions SET config_json = ? WHERE id = ?", (json.dumps(config), session.session_id))
    assert find_unfinished_session(store, "B", None, SMALL) == session.session_id


def test_bad_session_settings_and_boards_are_refused(store, demo_b):
    with pytest.raises(SessionError, match="at least 2 exploration"):
        PlaningSession.create(store, demo_b, "B", SessionSettings(strokes_exp=1))
    with pytest.raises(SessionError, match="1 or 2 PI2 rounds"):
        PlaningSession.create(store, demo_b, "B", SessionSettings(rounds=3))
    with pytest.raises(SessionError, match="unknown board"):
        PlaningSession.create(store, demo_b, "Z", SMALL)
    with pytest.raises(SessionError, match="no session 99"):
        PlaningSession.resume(store, 99)
    flat = {**demo_b, "normal_force_n": np.zeros_like(demo_b["normal_force_n"])}
    with pytest.raises(Exception, match="never presses"):
        PlaningSession.create(store, flat, "B", SMALL)


def test_the_report_records_what_a_rerun_needs(store, demo_b, tmp_path):
    """reproduce: versions, seed, settings, board preset, the demonstration's episode id and its file's
    SHA-256, and what the runner adds."""
    import hashlib
    import importlib.metadata

    demo_file = tmp_path / "demo.mcap"
    demo_file.write_bytes(b"recorded demonstration bytes")
    episode_id = store.create_episode("demonstration", str(demo_file), task="planing", board="B")
    session = PlaningSession.create(store, demo_b, "B", SMALL, demo_episode_id=episode_id)
    report = json.loads(Path(session.report(provenance={"runner": "emulator", "clock_held": True}).json_path)
                        .read_text())
    record = report["reproduce"]
    assert record["seed"] == SMALL.seed and record["settings"] == SMALL.to_dict() and record["board"] == "B"
    assert record["demonstration"]["episode_id"] == episode_id
    assert record["demonstration"]["sha256"] == hashlib.sha256(b"recorded demonstration bytes").hexdigest()
    assert record["versions"]["numpy"] == np.__version__
    assert record["versions"]["mujoco"] == importlib.metadata.version("mujoco")
    assert record["runner"] == "emulator" and record["clock_held"] is True
    demo_file.unlink()  # a lost file is reported, not a crash
    again = json.loads(Path(session.report().json_path).read_text())["reproduce"]["demonstration"]
    assert again["episode_id"] == episode_id and "error" in again
