"""The ``appliance`` command line.

Every module in ``appliance/commands/`` that defines ``add_parser(subparsers)``
and ``run(args) -> int`` is a subcommand. Options common to all of them
(``--data-dir``, ``--config``) are added here. A user mistake ends with a
one-line message and exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from appliance import commands
from appliance.config import ConfigError, default_data_dir, load_config
from appliance.errors import UserError


def _add_common_options(parser: argparse.ArgumentParser, default) -> None:
    taken = {a.dest for a in parser._actions}
    if "data_dir" not in taken:
        parser.add_argument(
            "--data-dir",
            default=default,
            help=f"where everything the appliance writes goes (default: {default_data_dir()})",
        )
    if "config" not in taken:
        parser.add_argument(
            "--config",
            default=default,
            help="appliance.toml to load (default: ./appliance.toml if present, else built-in defaults)",
        )


def command_names() -> list[str]:
    """The subcommand modules' names (no import)."""
    return sorted(info.name for info in pkgutil.iter_modules(commands.__path__))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, just that subcommand's module is imported
    (each pulls in MuJoCo, Viser or SciPy: seconds that a single command need not pay)."""
    parser = argparse.ArgumentParser(
        prog="appliance",
        description="Lab appliance for robot skill learning (KUKA LWR 4+ FRI, ATI F/T, MuJoCo emulator).",
    )
    _add_common_options(parser, default=None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in [only] if only else command_names():
        module = importlib.import_module(f"{commands.__name__}.{name}")
        if not (hasattr(module, "add_parser") and hasattr(module, "run")):
            continue
        before = set(sub.choices)
        module.add_parser(sub)
        for name in set(sub.choices) - before:
            sub.choices[name].set_defaults(_run=module.run)
            # The common options may also follow the subcommand; SUPPRESS
            # keeps a value given before it.
            _add_common_options(sub.choices[name], default=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    names = set(command_names())
    chosen = next((a for a in argv if a in names), None)
    args = build_parser(only=chosen).parse_args(argv)
    try:
        # Loaded before any command runs, so a bad file is refused up front.
        args.app_config = load_config(args.config)
        return int(args._run(args) or 0)
    except (UserError, ConfigError) as exc:
        print(f"appliance {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"appliance {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
