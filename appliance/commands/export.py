"""``appliance export``: recorded episodes to a LeRobot v3.0, HDF5 or CSV dataset.

    appliance export --format lerobot|hdf5|csv --out DIR [--episodes ID|PATH ...] [--data-dir DIR] [--fps N]

Without ``--episodes`` every episode of the data directory is exported (the
store's non-deleted, finished, unflagged episodes: a flagged one, e.g. a
demonstration whose arm left teach mode, only when named; without a store,
every finished ``recordings/*.mcap``). Progress goes to stderr, the output path to stdout.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from appliance.config import resolve_data_dir
from recorder.export import FORMATS, ExportError, export_episodes
from recorder.reader import EpisodeReadError
from recorder.recorder import RECORDINGS_DIR
from recorder.recovery import is_unfinished

NAME = "export"


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="export recorded episodes to a dataset", description=__doc__.split("\n\n")[0])
    parser.add_argument("--format", required=True, choices=FORMATS, help="dataset format")
    parser.add_argument("--out", required=True, type=Path, help="output directory (must be new or empty)")
    parser.add_argument("--episodes", nargs="+", default=None, metavar="ID|PATH", help="episode ids from the store or .mcap paths")
    parser.add_argument("--fps", type=int, default=None,
                        help="frames per second, resampled from the robot controller's clock "
                             "(default: one frame per controller cycle)")
    return parser


def _data_dir(args: argparse.Namespace) -> Path:
    return resolve_data_dir(getattr(args, "data_dir", None))


def _open_store(data_dir: Path):
    from appliance.store import DATABASE_NAME, SessionStore

    return SessionStore(data_dir) if (data_dir / DATABASE_NAME).exists() else None


def select_episodes(data_dir: Path, selection: list[str] | None) -> list[Path]:
    """Resolve ``--episodes`` (ids or paths) or the default selection to existing, finished files."""
    store = _open_store(data_dir)
    try:
        if selection is None:
            if store is not None:
                paths = [Path(e.path) for e in store.list_episodes()
                         if e.status in ("complete", "recovered") and not e.flags]  # flagged ones only when named
            else:
                paths = sorted((data_dir / RECORDINGS_DIR).glob("*.mcap"))
                paths = [p for p in paths if not is_unfinished(p)]
        else:
            paths = []
            for item in selection:
                if item.isdigit():
                    if store is None:
                        raise ExportError(f"episode id {item} given but {data_dir} has no session store")
                    row = store.get_episode(int(item))
                    if row.deleted_at is not None:
                        raise ExportError(f"episode {item} was deleted")
                    paths.append(Path(row.path))
                else:
                    paths.append(Path(item))
    finally:
        if store is not None:
            store.close()
    for path in paths:
        if not path.is_file():
            raise ExportError(f"episode file {path} does not exist")
        if is_unfinished(path):
            raise ExportError(f"episode file {path} is unfinished (no footer); start the appliance once to recover it")
    if not paths:
        raise ExportError(f"no finished episodes in {data_dir}")
    return paths


class ProgressBar:
    """A one-line text progress bar on a stream (stderr)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream
        self.width = width

    def __call__(self, fraction: float, message: str) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        fraction = min(max(fraction, 0.0), 1.0)
        filled = int(self.width * fraction)
        stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f} % {message[:50]:<50}")
        if fraction >= 1.0:
            stream.write("\n")
        stream.flush()


def run(args: argparse.Namespace) -> int:
    from appliance.store import StoreError

    try:
        paths = select_episodes(_data_dir(args), args.episodes)
        out = export_episodes(paths, args.out, args.format, fps=args.fps, progress=ProgressBar())
    except (ExportError, EpisodeReadError, StoreError, OSError) as error:
        print(f"appliance export: error: {error}", file=sys.stderr)
        return 2
    print(out)
    return 0
