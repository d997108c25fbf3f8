"""python -m sim.emulator: the emulator's command line (sim/emulator/cli.py)."""
import sys

from sim.emulator.cli import main

if __name__ == "__main__":
    sys.exit(main())
