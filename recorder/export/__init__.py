"""Dataset export of recorded episodes: LeRobot v3.0, robomimic-style HDF5, CSV."""
from __future__ import annotations

from pathlib import Path

from recorder.export.common import ExportError, Progress, no_progress

FORMATS = ("lerobot", "hdf5", "csv")


def export_episodes(
    paths: list[Path], out_dir: Path, fmt: str, fps: int | None = None, progress: Progress = no_progress
) -> Path:
    """Export episode files to ``out_dir`` in format ``fmt``, on the robot controller's clock:
    one frame per controller cycle, or ``fps`` frames per second resampled from it.
    ``progress(fraction 0..1, message)`` is called as the export goes."""
    if fmt == "lerobot":
        from recorder.export.lerobot import export_lerobot as export
    elif fmt == "hdf5":
        from recorder.export.hdf5 import export_hdf5 as export
    elif fmt == "csv":
        from recorder.export.csv import export_csv as export
    else:
        raise ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return export([Path(p) for p in paths], Path(out_dir), fps, progress)


__all__ = ["FORMATS", "ExportError", "Progress", "export_episodes", "no_progress"]
