"""The Trials tab in real headless Chromium against `appliance serve` as its own process (the
emulator by default, every port free, the data directory in tmp): a short basketball
domain-randomisation trial started from the tab runs to completion, its rollouts and report are in
the data directory, and Ctrl-C then ends the appliance cleanly with the browser told."""
import re
from pathlib import Path

import pytest

from appliance.trials.trial_store import TrialStore
from tests.support.browser import ARTIFACTS, button, click, fill_number, open_panel, open_tab, take_control
from tests.support.panel_pages import choose, wait_text
from tests.support.real_appliance import serve_process, stop_serve

pytestmark = pytest.mark.early  # minutes long: started first on the two workers (tests/conftest.py)

PAGE_LOAD_MS = 300_000
LOW_DPR = "?fixedDpr=0.5"  # Viser's development setting: a quarter of the 3D view's pixels to draw


def test_a_basketball_trial_runs_to_completion_from_the_trials_tab_of_appliance_serve(tmp_path,
                                                                                      browser_context_factory):
    proc, log, url = serve_process(tmp_path)
    page = None
    try:
        page = open_panel(browser_context_factory, url + LOW_DPR, PAGE_LOAD_MS)
        take_control(page)
        open_tab(page, "Trials")
        choose(page, "Task", "basketball")
        choose(page, "Method", "dr")
        fill_number(page, "Budget / search", 2)  # 2 PoWER rollouts per parameter, then the 5 environments
        click(button(page, "Start trial"))
        status = page.locator("code").filter(has_text=re.compile(r"^(complete|failed)$")).first
        status.wait_for(timeout=120_000)
        assert status.inner_text() == "complete", page.get_by_text("Trial ").first.inner_text()
        wait_text(page, "Report:", 30_000)
        report = Path(page.get_by_text("Report:").first.locator("code").last.inner_text())  # the status's last line
        assert report.is_file() and report.is_relative_to(tmp_path / "data"), report
        wait_text(page, "rollout at", 60_000)  # the 3D view replayed a rollout of the trial
        page.screenshot(path=str(ARTIFACTS / "serve_trials_dr.png"))
        with TrialStore(tmp_path / "data") as store:
            (trial,) = store.trials()
            assert trial.status == "complete" and Path(trial.report_path) == report, trial
            rollouts = store.rollouts(trial.id)
        assert len(rollouts) == 3 * (2 + 5), len(rollouts)  # 3 basket distances: 2 searched, 5 envs tested
        stop_serve(proc)
        wait_text(page, "The appliance stopped at", 60_000)
    finally:
        if page is not None:
            page.close()
        stop_serve(proc)
    output = log.read_text()
    assert proc.returncode == 0, output[-3000:]
    assert "stopped cleanly" in output and "Traceback" not in output, output[-5000:]
