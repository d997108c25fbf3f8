"""The report of a transfer trial: JSON plus SVG and PNG figures under
<data dir>/reports/trial-<id>/.

Figures: every rollout's reward in order, coloured by phase (the reward curve); the
generalisation range (successful grid points) against the rollouts spent; the selected
orders; per-kernel exploration variances; and the kind's own comparison (first-success
box plot, success fraction per update, capability per number of target samples, success
per environment).
"""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from appliance.trials.trial_store import TrialRun, TrialStore, _json_default  # noqa: E402

REPORTS_DIR = "reports"


def report_dir(data_dir: str | Path, trial_id: int) -> Path:
    return Path(data_dir) / REPORTS_DIR / f"trial-{trial_id}"


def _phase_group(phase: str) -> str:
    words = phase.split()
    return " ".join(w for w in words if not _is_number(w))


def _is_number(word: str) -> bool:
    try:
        float(word)
        return True
    except ValueError:
        return False


def _save(figure, directory: Path, name: str, paths: list[str]) -> None:
    for suffix in ("svg", "png"):
        path = directory / f"{name}.{suffix}"
        figure.savefig(path, dpi=110, bbox_inches="tight")
        paths.append(str(path))
    plt.close(figure)


def write_report(store: TrialStore, trial: TrialRun, data_dir: str | Path, result: dict) -> Path:
    directory = report_dir(data_dir, trial.id)
    directory.mkdir(parents=True, exist_ok=True)
    rollouts = store.rollouts(trial.id)
    figures: list[str] = []
    figure, axis = plt.subplots(figsize=(9, 3.5))
    groups = sorted({_phase_group(r.phase) for r in rollouts})
    for group in groups:
        points = [(r.seq, r.reward) for r in rollouts if _phase_group(r.phase) == group]
        axis.plot(*zip(*points), ".", markersize=3, label=group)
    axis.set_xlabel("rollout")
    axis.set_ylabel("reward")
    axis.set_title(f"trial {trial.id}: {trial.kind} {trial.task} - every rollout")
    if groups:
        axis.legend(fontsize=6, ncol=3)
    _save(figure, directory, "rewards", figures)
    _kind_figures(result, directory, figures)
    summary = {"trial_id": trial.id, "session_id": trial.session_id, "kind": trial.kind, "task": trial.task,
               "rollouts": len(rollouts), "successes": int(sum(r.success for r in rollouts)),
               "operator_rollouts": int(sum(r.source == "operator" for r in rollouts)),
               "figures": figures, **result}
    path = directory / "report.json"
    path.write_text(json.dumps(summary, indent=1, default=_json_default))
    return path


def _kind_figures(result: dict, directory: Path, figures: list[str]) -> None:
    kind = result["kind"]
    if kind == "incremental":
        curve = result["generalisation"]
        figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.5))
        left.step([c["rollouts"] for c in curve], [c["capability"] for c in curve], where="post")
        left.set_xlabel("rollouts")
        left.set_ylabel("generalisation g (task units)")
        left.set_title("generalisation range over rollouts")
        _success_map(right, curve, "database samples")
        _save(figure, directory, "generalisation", figures)
        steps = [s for s in result["steps"] if "orders" in s]
        if steps:
            figure, axis = plt.subplots(figsize=(5, 3))
            axis.plot([s["database_size"] for s in steps], [s["orders"] for s in steps], "o-")
            axis.set_xlabel("database samples")
            axis.set_ylabel("selected order J per dimension")
            _save(figure, directory, "orders", figures)
        comparison = result.get("exploration_comparison")
        if comparison:
            figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.5))
            methods = list(comparison["first_success"])
            left.boxplot([comparison["first_success"][m] for m in methods])
            left.set_xticks(range(1, len(methods) + 1), methods)
            left.set_ylabel("first successful rollout")
            left.set_title(f"exploration at {comparison['parameter']:g}")
            for method, summary in comparison["covariances"].items():
                right.plot(np.ravel(summary["per_kernel_variance"]), label=method)
            right.set_yscale("log")
            right.set_xlabel("kernel (dimensions stacked)")
            right.set_ylabel("exploration variance")
            right.legend(fontsize=7)
            _save(figure, directory, "exploration", figures)
    elif kind == "active":
        figure, axis = plt.subplots(figsize=(6, 3.5))
        for selection, colour in (("active", "tab:blue"), ("random", "tab:gray")):
            for run in result["runs"][selection]:
                axis.plot(run["success_fraction"], color=colour, alpha=0.6)
            axis.plot([], [], color=colour, label=selection)
        axis.set_xlabel("policy-search iterations (Delta updates each)")
        axis.set_ylabel("fraction of the range succeeding")
        axis.legend()
        _save(figure, directory, "skill_performance", figures)
    elif kind == "transfer":
        figure, axis = plt.subplots(figsize=(6, 3.5))
        labels = ["source (g_s)"] + [f"{k}-sample" for k in result["transferred"]]
        values = [result["source"]["g_s"]["capability"]] + [v["capability"] for v in result["transferred"].values()]
        if result["target_only"]:
            labels.append("target only")
            values.append(result["target_only"]["capability"])
        axis.bar(labels, values, color=["tab:red"] + ["tab:blue"] * (len(values) - 1))
        axis.set_ylabel("generalisation (task units)")
        axis.set_title("direct use (0-sample) and transfer in the target")
        _save(figure, directory, "transfer", figures)
    elif kind == "dr":
        figure, axis = plt.subplots(figsize=(6, 3.5))
        for entry in result["results"]:
            axis.plot(range(1, len(entry["environment_rewards"]) + 1), entry["environment_rewards"], "o-",
                      label=f"{entry['parameter']:g}: solved {entry['environments_solved']}")
        axis.set_xlabel("environment")
        axis.set_ylabel("mean reward of the randomised policy")
        axis.legend(fontsize=7)
        _save(figure, directory, "domain_randomisation", figures)


def _success_map(axis, curve: list[dict], label: str) -> None:
    grid = np.array(curve[-1]["grid"])
    rows = np.array([c["successes"] for c in curve], dtype=float)
    axis.imshow(rows, aspect="auto", cmap="Greens", vmin=0, vmax=1, interpolation="nearest",
                extent=(grid[0] - 0.5, grid[-1] + 0.5, len(rows) + 0.5, 0.5))
    axis.set_xlabel("task parameter")
    axis.set_ylabel(label)
    axis.set_title("where the model's prediction succeeds")
