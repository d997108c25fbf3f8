"""A planing session's report: its strokes, weights, PI2 rounds and force profiles (JSON and figures
via appliance/trials/report.py), and the record a rerun needs. ``session``: an
appliance.trials.planing_session.PlaningSession (not imported here: it calls these)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from appliance.api import SessionReport
from appliance.store import StoreError
from appliance.trials import report as report_module
from appliance.trials.software_versions import file_sha256, software_versions

REPORTS_DIR = "reports"


def write_session_report(session, out_dir: str | Path | None = None, provenance: dict | None = None) -> SessionReport:
    """Write the report (JSON + figures) under the data directory (reports/session-ID) or
    ``out_dir``; works mid-session too (missing phases are empty). ``provenance``: what the
    runner adds to the rerun record (``reproduce`` in the JSON, see ``reproduce_record``)."""
    out = Path(out_dir) if out_dir is not None else session.store.data_dir / REPORTS_DIR / f"session-{session.session_id}"
    ip_rollout = session.policy.rollout()
    profiles = {"demonstration": (np.asarray(session.demonstration["t_s"]),
                                  np.asarray(session.demonstration["normal_force_n"])),
                "IP (imitated)": (ip_rollout["t_s"], ip_rollout["normal_force_n"])}
    for r in (1, 2):
        if r in session.rounds and session.rounds[r].update_weights is not None:
            rollout = session.policy.rollout(session.rounds[r].update_weights)
            profiles[f"UP{r}"] = (rollout["t_s"], rollout["normal_force_n"])
    extra = {"session_id": session.session_id, "board": session.board, "finished": session.finished,
             "demo_episode_id": session.demo_episode_id, "settings": session.settings.to_dict(),
             "fit_rmse": session.policy.fit_rmse, "n_dmps": session.policy.n_dmps,
             "strokes": [{**w, "episode_id": session.strokes[w["stroke_index"]].episode_id,
                          "rollout_id": session.strokes[w["stroke_index"]].rollout_id} for w in session.weights()],
             "late_corrections": session.late_corrections(),
             "pi2_rounds": {str(r): {"alpha_eps": session.settings.alpha_eps[r - 1],
                                     "history": rnd.latest_state.get("history", []),
                                     "force_weights_before": rnd.start_state["weights"],
                                     "force_weights_after": None if rnd.update_weights is None
                                     else rnd.update_weights.tolist()}
                            for r, rnd in session.rounds.items()},
             "reproduce": reproduce_record(session, provenance)}
    row, json_path, figures = report_module.write_report(out, session.board, session.samples(), profiles, extra)
    return SessionReport(rows=[row], figure_paths=[str(p) for p in figures], json_path=str(json_path))


def reproduce_record(session, provenance: dict | None = None) -> dict:
    """Everything needed to rerun the session exactly: the software's versions, the seed and
    settings, the board preset, the demonstration (episode id, file and its SHA-256) and
    what the runner adds (``provenance``: e.g. the emulator's lockstep clock)."""
    demo = None
    if session.demo_episode_id is not None:
        try:
            row = session.store.get_episode(session.demo_episode_id)
            demo = {"episode_id": session.demo_episode_id, "path": str(row.path), "sha256": file_sha256(row.path)}
        except (StoreError, OSError) as error:
            demo = {"episode_id": session.demo_episode_id, "error": str(error)}
    return {"versions": software_versions(), "seed": session.settings.seed, "settings": session.settings.to_dict(),
            "board": session.board, "demonstration": demo, "session_id": session.session_id, **(provenance or {})}
