"""[executor] in appliance.toml and `appliance study`: the same report on 1 and 2 workers,
progress with rollouts/s on stderr, user mistakes in one line."""
import json
from pathlib import Path

import pytest

from appliance.cli import main
from appliance.config import ConfigError, load_config

STUDY = ["study", "--board", "b", "--seeds", "0", "--rounds", "1", "--rollouts", "4", "--evaluations", "3"]


def test_executor_settings_load_and_bad_ones_are_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_config().executor.backend == "auto"
    path = tmp_path / "appliance.toml"
    path.write_text('[executor]\nbackend = "processes"\nworkers = 2\nrollout_timeout_s = 60\n')
    config = load_config(path)
    assert (config.executor.backend, config.executor.workers, config.executor.rollout_timeout_s) == ("processes", 2, 60)
    for text, message in [('[executor]\nbackend = "gpu"\n', "executor.backend must be one of"),
                          ("[executor]\nworkers = -1\n", "executor.workers must be >= 0"),
                          ("[executor]\nthreads = 2\n", r"unknown setting \[executor\] threads")]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_config(path)


def test_a_study_gives_the_same_report_on_one_and_two_workers(tmp_path, capsys):
    reports = []
    for workers in ("1", "2"):
        assert main([*STUDY, "--workers", workers, "--data-dir", str(tmp_path / workers)]) == 0
        out, err = capsys.readouterr()
        report = json.loads(Path(out.strip().splitlines()[-1]).read_text())
        reports.append(report)
        assert "EXP1: rollouts 4/4" in err and "rollouts/s" in err and "seed 0: IP" in err
    assert reports[0]["executor"] == "in-process, 1 worker" and reports[1]["executor"] == "processes, 2 workers"
    assert reports[0]["seeds"] == reports[1]["seeds"]
    rounds = reports[0]["seeds"]["0"]["rounds"]
    assert rounds[0]["force_weights_before"] != rounds[0]["force_weights_after"]
    assert reports[0]["rollouts"] == 3 * 2 + 4


@pytest.mark.parametrize("extra,message", [(["--workers", "0"], "--workers must be at least 1"),
                                           (["--board", "Z"], "unknown board 'Z'")])
def test_study_mistakes_end_in_one_line(tmp_path, capsys, extra, message):
    assert main([*STUDY, *extra, "--data-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
