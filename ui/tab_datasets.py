"""Datasets tab: choose episodes, export (LeRobot / HDF5 / CSV) with progress, download.

The checklist follows the store (it is rebuilt when episodes come or go);
flagged episodes (a demonstration whose arm left teach mode, a failed one)
are listed unticked: they are exported only when chosen."""
from __future__ import annotations

import io
import time
import zipfile
from pathlib import Path

from appliance.errors import UserError
from ui.client_context import ClientContext

FORMATS = ("lerobot", "hdf5", "csv")


def archive_bytes(path: Path) -> tuple[str, bytes]:
    """The export as a downloadable file: the file itself, or a directory zipped in memory."""
    if path.is_file():
        return path.name, path.read_bytes()
    if not path.is_dir():
        raise UserError(f"the export {path} does not exist")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for item in sorted(path.rglob("*")):
            if item.is_file():
                z.write(item, item.relative_to(path.parent))
    return f"{path.name}.zip", buffer.getvalue()


def check_label(e) -> str:
    kind = "" if e.kind == "demonstration" else f" · {e.kind}"
    return f"{e.episode_id}: {e.name}{kind}" + (" (flagged)" if e.flags else "")


def build_datasets_tab(ctx: ClientContext, tab) -> None:
    gui, api = ctx.client.gui, ctx.api
    state: dict = {"path": None, "checks": {}, "listed": None, "folder": None}
    with tab:
        holder = gui.add_folder("Episodes to export", order=0.0)  # the checklist is rebuilt inside it
        refresh = gui.add_button("Refresh episodes")
        fmt = gui.add_dropdown("Format", FORMATS, initial_value="lerobot")
        chosen = gui.add_markdown("")  # what Export takes, as the appliance has it
        export = gui.add_button("Export")
        progress = gui.add_progress_bar(0.0, visible=False)
        result = gui.add_markdown("")
        download = gui.add_button("Download export", disabled=True)

    def show_chosen(_event=None) -> None:
        checks = state["checks"]
        text = f"{sum(check.value for check in checks.values())} of {len(checks)} episode(s) chosen"
        if chosen.content != text:
            chosen.content = text

    def refresh_choices() -> None:
        episodes = api.episodes()
        listed = tuple((e.episode_id, check_label(e)) for e in episodes)
        if listed == state["listed"]:
            return
        ticked = {eid: check.value for eid, check in state["checks"].items()}
        # A new inner folder each time: checkboxes added to an open folder appear
        # only after it is closed and opened again (Viser 1.1).
        if state["folder"] is not None:
            state["folder"].remove()
        with holder:
            state["folder"] = folder = gui.add_folder(f"{len(episodes)} episode(s)")
        checks = {}
        with folder:
            for e in episodes:
                checks[e.episode_id] = gui.add_checkbox(check_label(e), ticked.get(e.episode_id, not e.flags),
                                                         hint="; ".join(e.flags) or None)
                checks[e.episode_id].on_update(show_chosen)
            if not episodes:
                gui.add_markdown("_nothing recorded yet_")
        state["checks"], state["listed"] = checks, listed
        show_chosen()

    def run_export() -> None:
        ids = [eid for eid, check in state["checks"].items() if check.value]
        if not ids:
            raise UserError("choose at least one episode")
        out_dir = Path(ctx.data_dir) / "exports" / f"{fmt.value}-{time.strftime('%Y%m%d-%H%M%S')}"
        progress.visible, progress.value = True, 0.0
        download.disabled = True

        def report(fraction: float, message: str) -> None:
            progress.value = 100.0 * max(0.0, min(1.0, fraction))
            result.content = f"exporting: {message}"

        path = Path(api.export(fmt.value, str(out_dir), ids, report))
        progress.value = 100.0
        state["path"] = path
        result.content = f"exported {len(ids)} episode(s) to `{path}`"
        download.disabled = False

    def send() -> None:
        if state["path"] is None:
            raise UserError("export first")
        name, content = archive_bytes(state["path"])
        ctx.client.send_file_download(name, content, save_immediately=True)

    refresh.on_click(ctx.guard(refresh_choices))
    ctx.needs_control(export).on_click(ctx.controlled(run_export, "Export failed"))
    download.on_click(ctx.guard(send))
    ctx.episode_listeners.append(ctx.guard(refresh_choices))
    ctx.guard(refresh_choices)()
