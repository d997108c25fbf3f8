"""Configuration validation and the CLI's handling of user mistakes."""
import subprocess
import sys

import pytest

from appliance.cli import main
from appliance.config import ConfigError, load_config


def test_defaults_need_no_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = load_config()
    assert config.robot.hardware == "emulator"
    assert config.panel.host == "127.0.0.1"
    assert config.robot.listen_host == "127.0.0.1"


def test_a_file_overrides_a_subset(tmp_path):
    path = tmp_path / "appliance.toml"
    path.write_text('[robot]\ncycle_ms = 2.0\n[sensor]\nbase_id = 0x21\n')
    config = load_config(path)
    assert config.robot.cycle_ms == 2.0 and config.sensor.base_id == 0x21
    assert config.robot.listen_port == 49938


def test_the_calibration_section_sets_the_procedure_the_panel_runs(tmp_path):
    path = tmp_path / "appliance.toml"
    path.write_text("[calibration]\nposes = 3\nlift_m = 0.05\n")
    settings = load_config(path).calibration_settings()
    assert (settings.poses, settings.lift_m, settings.tilt_deg, settings.samples) == (3, 0.05, 40.0, 300)


@pytest.mark.parametrize(
    "text,message",
    [
        ("[robot]\nhardwre = 'krc'\n", "unknown setting \\[robot\\] hardwre"),
        ("[robots]\n", "unknown section \\[robots\\]"),
        ("[robot]\ncycle_ms = 'fast'\n", "cycle_ms must be float"),
        ("[robot]\ncycle_ms = 0.5\n", "cycle_ms must be 1..100"),
        ("[robot]\nlisten_port = 70000\n", "listen_port must be a port"),
        ("[robot]\nhardware = 'ur5'\n", "robot.hardware must be one of"),
        ("[limits]\nmax_force_n = -1.0\n", "max_force_n must be a positive number"),
        ("[limits]\nworkspace_min_m = [0, 0, 2]\n", "workspace box is empty"),
        ("[limits]\nmax_forse_n = 1.0\n", "unknown setting \\[limits\\] max_forse_n"),
        ("[panel]\nrequire_token = 1\n", "require_token must be bool"),
        # [limits]: numbers only, upper bounds, cross-checks
        ("[limits]\nmax_speed_m_s = true\n", "max_speed_m_s must be a positive number"),
        ("[limits]\nmax_step_m = 'small'\n", "max_step_m must be a positive number"),
        ("[limits]\nworkspace_max_m = [1, 'a', 1]\n", "workspace_max_m must be 3 numbers"),
        ("[limits]\nworkspace_max_m = [0.9, 0.9, 3.0]\n", "workspace_max_m .* reaches beyond"),
        ("[limits]\nmax_speed_m_s = 3.0\n", "max_speed_m_s = 3 exceeds 2 \\(the LWR's Cartesian speed limit\\)"),
        ("[limits]\nmax_translational_stiffness_n_m = 8000.0\n", "max_translational_stiffness_n_m = 8000 exceeds"),
        ("[limits]\nstop_force_n = 80.0\n", "stop_force_n \\(80 N\\) must exceed max_force_n \\(100 N\\)"),
        ("[limits]\nmax_step_m = 0.001\n", "max_step_m = 0.001 m per cycle exceeds max_speed_m_s x cycle"),
        ("[limits]\nmax_speed_m_s = 0.3\n", "max_step_m = 0.0005 m per cycle exceeds max_speed_m_s x cycle"),
        ("[limits]\nmax_step_rad = 0.004\n", "max_step_rad = 0.004 rad per cycle exceeds max_angular_speed_rad_s"),
        # the joint stream's limits: 7 numbers each, at most the LWR 4+'s own, a non-empty range
        ("[limits]\nmax_joint_speed_deg_s = [110, 110, 128, 130, 204, 184, 184]\n",
         "max_joint_speed_deg_s of A3 = 130 exceeds 128 \\(the LWR's axis speed\\)"),
        ("[limits]\nmax_joint_speed_deg_s = [100, 100]\n", "max_joint_speed_deg_s must be 7 numbers"),
        ("[limits]\njoint_min_deg = [-170, -120, -170, -120, -170, 130, -170]\n", "joint range of A5 is empty"),
        ("[limits]\nmax_joint_acceleration_deg_s2 = [2200, 0, 5400, 5400, 53000, 20000, 36000]\n",
         "max_joint_acceleration_deg_s2 of A2 must be positive"),
        ("[limits]\nmax_start_offset_rad = 0.5\n", "max_start_offset_rad = 0.5 exceeds 0.1"),
        ("[robot]\nkrc_port = 70000\n", "krc_port must be a port"),
        ("[robot]\nkrc_host = 'no-such-host.invalid'\n", "robot.krc_host: cannot resolve"),
        ("robot = [", "not valid TOML"),
        ("[calibration]\nposes = 2\n", "\\[calibration\\] poses must be at least 3"),
        ("[calibration]\nlift_m = 0.8\n", "\\[calibration\\] lift must be 0..0.5 m"),
        ("[calibration]\nsamples = 20.5\n", "\\[calibration\\] samples must be a whole number"),
    ],
)
def test_bad_files_are_refused_naming_the_key(tmp_path, text, message):
    path = tmp_path / "appliance.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_a_longer_cycle_allows_a_larger_step_and_the_krc_address_is_kept(tmp_path):
    path = tmp_path / "appliance.toml"
    path.write_text("[robot]\ncycle_ms = 2.0\nkrc_host = '127.0.0.1'\nkrc_port = 49001\n[limits]\nmax_step_m = 0.001\n")
    config = load_config(path)
    assert config.limits.max_step_m == 0.001 and config.robot.krc_host == "127.0.0.1" and config.robot.krc_port == 49001


def test_missing_config_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_cli_reports_user_errors_in_one_line_without_traceback(tmp_path):
    bad = tmp_path / "appliance.toml"
    bad.write_text("[robot]\nhardwre = 1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "appliance", "--config", str(bad), "link", "--duration", "0.1"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "unknown setting [robot] hardwre" in proc.stderr


def test_cli_lists_its_subcommands(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "COMMAND" in out
