"""`appliance ft` in-process: option handling and exit codes (no device needed)."""

import argparse

from appliance.commands import ft


def test_registers_the_ft_subcommand_with_its_options():
    parser = argparse.ArgumentParser()
    ft.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["ft", "--interface", "virtual", "--channel", "x", "--protocol", "netft-can",
                              "--base-id", "0x21", "--samples", "3", "--json", "--host", "127.0.0.1", "--port", "5"])
    assert (args.interface, args.channel, args.protocol, args.base_id, args.samples, args.json, args.port) == (
        "virtual", "x", "netft-can", 0x21, 3, True, 5)


def test_nothing_on_the_bus_exits_2(capsys):
    code = ft.main(["--interface", "virtual", "--channel", "ft-cmd-empty", "--timeout-s", "0.05"])
    err = capsys.readouterr().err
    assert code == 2 and "nothing answers" in err and "Traceback" not in err


def test_refused_interface_and_bad_values_exit_2(capsys):
    assert ft.main(["--interface", "udp_multicast"]) == 2
    assert "not allowed" in capsys.readouterr().err
    assert ft.main(["--interface", "virtual", "--base-id", "0x80"]) == 2
    assert "0x7F" in capsys.readouterr().err
    assert ft.main(["--samples", "-1"]) == 2
