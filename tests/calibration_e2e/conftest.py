"""The calibration procedure's tests: fake_wrist_app.py (in-process arm) is
imported by name, so this folder goes on sys.path (pytest runs with
--import-mode=importlib)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
