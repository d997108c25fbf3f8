"""The Trials tab in real headless Chromium against the REAL appliance (lockstep emulator, held clock):
a mistaken range refused in one line, a domain-randomisation trial started, paused, resumed and
finished from the panel, and a transfer trial whose robot target rollouts are judged in the
outcome dialog."""
from pathlib import Path

import pytest

from appliance.store import SessionStore
from appliance.trials.trial_store import TrialStore
from tests.support.browser import ARTIFACTS, button, fill_number, open_panel, open_tab, take_control, wait_until
from tests.support.browser_extra import choose, only_client
from tests.support.real_appliance import start_appliance

pytestmark = pytest.mark.early  # minutes long: started first on the two workers (tests/conftest.py)


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    # The tab's trials run in MuJoCo beside the robot, which stands: a held lockstep clock idles it.
    app = start_appliance(tmp_path_factory.mktemp("appliance"), hold_clock=True)
    yield app
    app.stop()


def hold_until_paused(monkeypatch, service, after_rollouts: int, timeout_s: float = 60.0) -> None:
    """Make the trial thread wait, after its first rollouts, until the trial is paused (a basketball
    trial of 21 rollouts can finish in a second, before a click on Pause arrives)."""
    done = service._rollout_done

    def listener(seq, phase, request, result):
        done(seq, phase, request, result)
        if seq + 1 == after_rollouts:
            wait_until(lambda: service.status().state == "paused", timeout_s)
    monkeypatch.setattr(service, "_rollout_done", listener)


def test_a_trial_starts_pauses_resumes_and_finishes_from_the_trials_tab(robot, panel_factory, browser_context_factory,
                                                                        monkeypatch):
    panel = panel_factory(robot)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Trials")
        fill_number(page, "Range from (cm)", 50)      # a mistake: no grid point of ball-in-a-cup there
        fill_number(page, "Range to (cm)", 60)
        button(page, "Start trial").click()
        page.get_by_text("fewer than two grid points").first.wait_for(timeout=30_000)
        assert robot.trials.status().state == "idle"
        fill_number(page, "Range from (cm)", 0)
        fill_number(page, "Range to (cm)", 0)
        choose(page, "Task", "basketball")
        choose(page, "Method", "dr")
        fill_number(page, "Budget / search", 2)
        hold_until_paused(monkeypatch, robot.trials, after_rollouts=2)
        button(page, "Start trial").click()
        assert wait_until(lambda: robot.trials.status().rollouts >= 2, 120.0)
        button(page, "Pause").click()
        page.locator("code").filter(has_text="paused").first.wait_for(timeout=20_000)
        held = robot.trials.status().rollouts
        page.wait_for_timeout(1500)
        assert robot.trials.status().rollouts <= held + 1      # at most the rollout already under way
        button(page, "Resume").click()
        assert wait_until(lambda: robot.trials.status().state == "complete", 300.0), robot.trials.status()
        page.locator("code").filter(has_text="complete").first.wait_for(timeout=20_000)
        status = robot.trials.status()
        with TrialStore(robot.data_dir) as store:
            rollouts = store.rollouts(status.trial_id)
        assert len(rollouts) == 3 * (2 + 5) == status.rollouts    # 3 parameters: 2 searched, 5 envs tested
        assert Path(status.report_path).is_file()
        page.get_by_text("rollout at").first.wait_for(timeout=30_000)  # the 3D view replayed a rollout
        _, session = only_client(panel)
        assert session.trials_tab._scenes["basketball"] is not None
        page.screenshot(path=str(ARTIFACTS / "appliance_trials_dr.png"))
    finally:
        page.close()


@pytest.mark.slow  # a source model is learned first: minutes on a loaded 2-core machine
def test_robot_target_rollouts_are_judged_in_the_outcome_dialog(robot, panel_factory, browser_context_factory,
                                                                monkeypatch):
    # The service without the appliance: the operator runs each target rollout and judges it. (With
    # the appliance the service executes them itself, through the checked joint stream:
    # tests/trials_emulator/test_transfer_on_emulator.py.)
    from appliance.trials.trial_service import TrialService

    monkeypatch.setattr(robot, "_trials", TrialService(robot.data_dir), raising=False)
    panel = panel_factory(robot)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Trials")
        choose(page, "Task", "ball-in-a-cup")
        choose(page, "Method", "transfer")
        choose(page, "Source env", "1")
        choose(page, "Target env", "1")
        choose(page, "Target", "operator")
        fill_number(page, "Budget / search", 10)
        fill_number(page, "Range from (cm)", 36)
        fill_number(page, "Range to (cm)", 38)
        button(page, "Start trial").click()
        answered = 0
        while robot.trials.status().state != "complete":
            assert wait_until(lambda: robot.trials.pending_outcome() is not None
                              or robot.trials.status().state in ("complete", "failed"), 300.0)
            if robot.trials.status().state == "failed":
                pytest.fail(robot.trials.status().message)
            if robot.trials.pending_outcome() is None:
                continue
            seq = robot.trials.pending_outcome().seq
            page.get_by_text(f"Outcome of target rollout {seq + 1}").wait_for(timeout=20_000)
            if answered == 0:
                fill_number(page, "Miss distance (cm)", 8)
                button(page, "Missed").click()
            else:
                button(page, "Ball in").click()
            answered += 1
            assert wait_until(lambda: (robot.trials.pending_outcome() or None) is None
                              or robot.trials.pending_outcome().seq != seq, 20.0)
        status = robot.trials.status()
        with TrialStore(robot.data_dir) as store:
            by_operator = [r for r in store.rollouts(status.trial_id) if r.source == "operator"]
            trial = store.trial(status.trial_id)
        assert len(by_operator) == answered >= 6       # 3 direct-use evaluations, then the target walk
        assert not by_operator[0].success and by_operator[0].info["miss_distance_cm"] == 8.0
        with SessionStore(robot.data_dir) as store:
            entries = [e for e in store.current_operator_entries(kind="trial_outcome") if e.session_id == trial.session_id]
        assert len(entries) == answered and all(e.operator == "panel" for e in entries)
        page.screenshot(path=str(ARTIFACTS / "appliance_trials_operator.png"))
    finally:
        page.close()
