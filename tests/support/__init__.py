"""Helpers the tests (and some benchmarks) share: test doubles, rigs around the real
appliance and emulator, browser drivers. Imported as ``tests.support.<module>``; pytest puts
the repository root on sys.path (pyproject: pythonpath)."""
