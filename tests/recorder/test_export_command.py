"""The `appliance export` subcommand module (add_parser / run) against a data directory."""
import json

import pytest

from appliance.cli import build_parser
from appliance.commands import export as export_command
from appliance.store import SessionStore
from recorder.mcap_writer import EpisodeWriter
from recorder.synthetic import synthetic_cycles


def _parse(argv):
    return build_parser().parse_args(argv)


@pytest.fixture
def data_dir(tmp_path):
    store = SessionStore(tmp_path)
    (tmp_path / "recordings").mkdir()
    for i in range(3):
        path = tmp_path / "recordings" / f"e{i}.mcap"
        ep = store.create_episode("demonstration", str(path), task=f"task{i}")
        w = EpisodeWriter(path, {"task": f"task{i}"}, clock_offset_s=1.7e9)
        w.write_cycles(synthetic_cycles(0, 300))
        w.close()
        store.finish_episode(ep, "complete", 300)
    store.delete_episode(2)
    store.close()
    return tmp_path


def test_export_all_non_deleted_episodes(data_dir, tmp_path, capsys):
    out = tmp_path / "ds"
    code = export_command.run(_parse(["export", "--format", "lerobot", "--out", str(out), "--data-dir", str(data_dir)]))
    captured = capsys.readouterr()
    assert code == 0 and captured.out.strip() == str(out)
    assert "100.0 %" in captured.err and "[" in captured.err  # progress bar on stderr
    assert json.loads((out / "meta/info.json").read_text())["total_episodes"] == 2


def test_export_selected_ids(data_dir, tmp_path):
    args = _parse(["export", "--format", "csv", "--out", str(tmp_path / "c"), "--data-dir", str(data_dir), "--episodes", "3", "--fps", "100"])
    assert export_command.run(args) == 0
    assert sorted(p.name for p in (tmp_path / "c").glob("*.csv")) == ["episode-0000.csv"]


def test_clear_errors(data_dir, tmp_path, capsys):
    args = _parse(["export", "--format", "hdf5", "--out", str(tmp_path / "h"), "--data-dir", str(data_dir), "--episodes", "2"])
    assert export_command.run(args) == 2
    assert "episode 2 was deleted" in capsys.readouterr().err
    args = _parse(["export", "--format", "hdf5", "--out", str(tmp_path / "h"), "--episodes", str(tmp_path / "nope.mcap")])
    assert export_command.run(args) == 2
    assert "does not exist" in capsys.readouterr().err
    unfinished = data_dir / "recordings" / "cut.mcap"
    unfinished.write_bytes((data_dir / "recordings" / "e0.mcap").read_bytes()[:5000])
    args = _parse(["export", "--format", "csv", "--out", str(tmp_path / "u"), "--episodes", str(unfinished)])
    assert export_command.run(args) == 2
    assert "unfinished" in capsys.readouterr().err
