"""The thesis' claims (LEARNING.md 11) checked on the MuJoCo tasks: runs the transfer trials
with their default settings and prints each claim's number beside the thesis'.

Per task, one trial of each kind (all through appliance.trials.trial_session.run_trial,
exactly what `appliance trial ...` runs):
- incremental (Algorithm 3, env 1): rollouts to learn start+3 (40 cm / 210 cm) incrementally
  vs from the start policy alone (thesis 18 vs 97); first success of EB vs UN / CMA / PN with
  one-sided Mann-Whitney p-values (thesis 0.015, 0.002, 0.00016);
- active (Algorithm 4 vs random order): updates until the whole range succeeds, and the
  random order's share of the range after the same number of updates (thesis 20 (23) vs
  75 % (80 %));
- transfer (Algorithm 5, source env 2 -> target env 1): generalisation gain of one and two
  target samples over direct use of the source model (thesis +25 % / +32 %), and target-only
  learning with the same samples;
- dr (domain randomisation over the density): environments of five where the policy
  succeeds (thesis: one).

The trials are resumable: run again with the same --data-dir and the stored rollouts are
replayed, so an interrupted run loses nothing. Prints `BENCH claims_<task>_<name> <value>
<unit>` lines (with each trial's exploration draws: drawn, redrawn because the LWR's limits
refused them, spent as rollouts, spent although refused) and a Markdown table (the README's). Hours on a shared 2-core machine with the
defaults; --active-runs and --kinds make it shorter (say so beside the numbers).

    .venv/bin/python bench/bench_thesis_claims.py [--tasks ball-in-a-cup basketball]
        [--kinds incremental transfer dr active] [--seed 0] [--active-runs 5] [--data-dir DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from appliance.trials.skill_tasks import TASK_NAMES  # noqa: E402
from appliance.trials.trial_session import make_settings, run_trial  # noqa: E402
from appliance.trials.trial_store import TrialStore  # noqa: E402

KINDS = ("incremental", "transfer", "dr", "active")
THESIS = {
    "incremental": "18 vs 97",
    "exploration": "p 0.015 / 0.002 / 0.00016",
    "active": "20 (23) updates; random 75 % (80 %)",
    "transfer": "+25 % (+32 %)",
    "dr": "1 of 5",
}


def _bench(task: str, name: str, value, unit: str) -> None:
    if value is None:
        value = "nan"
    print(f"BENCH claims_{task.replace('-', '_')}_{name} {value} {unit}", flush=True)


def _incremental(task: str, report: dict) -> list[tuple[str, str]]:
    rows = []
    versus = report.get("incremental_versus_isolated")
    if versus:
        _bench(task, "incremental_rollouts", versus["incremental_rollouts"], "rollouts")
        _bench(task, "isolated_rollouts", versus["isolated_rollouts"], "rollouts")
        isolated = f"{versus['isolated_rollouts']}" + ("" if versus["isolated_success"] else " (no success)")
        incremental = f"{versus['incremental_rollouts']}" + ("" if versus["incremental_success"] else " (no success)")
        rows.append((f"rollouts to learn {versus['parameter']:g}: incremental vs from the start policy",
                     f"{incremental} vs {isolated}"))
    comparison = report["exploration_comparison"]
    if comparison:
        medians = {m: float(np.median(v)) for m, v in comparison["first_success"].items()}
        p = comparison["p_values"]
        for m, v in medians.items():
            _bench(task, f"first_success_median_{m}", f"{v:g}", "rollouts")
        for key, v in p.items():
            _bench(task, f"p_{key.replace('<', '_lt_')}", f"{v:.3g}", "p")
        rows.append((f"first success EB < UN / CMA / PN at {comparison['parameter']:g} "
                     f"({len(comparison['first_success']['EB'])} runs each)",
                     f"p {p['EB<UN']:.2g} / {p['EB<CMA']:.2g} / {p['EB<PN']:.2g} (medians EB {medians['EB']:g}, "
                     f"UN {medians['UN']:g}, CMA {medians['CMA']:g}, PN {medians['PN']:g})"))
    else:
        rows.append(("exploration comparison", "not run (the model never failed with 3+ samples)"))
    final = report["final"]
    _bench(task, "incremental_final_success_fraction", f"{final['success_fraction']:.3f}", "fraction")
    return rows


def _active(task: str, report: dict) -> list[tuple[str, str]]:
    summary = report["summary"]
    active, random = summary["active_updates_to_whole_range"], summary["random_updates_to_whole_range"]
    reached = [k for k in active if k is not None]
    _bench(task, "active_runs_reaching_whole_range", len(reached), f"of {len(active)}")
    _bench(task, "random_runs_reaching_whole_range", len([k for k in random if k is not None]), f"of {len(random)}")
    text = (f"active reaches the whole range in {len(reached)} of {len(active)} runs "
            f"({', '.join(str(k) for k in reached) or '-'} updates), random in "
            f"{len([k for k in random if k is not None])} of {len(random)}")
    budget = summary["compared_after_updates"]
    if budget is not None:
        a = float(np.mean(summary["active_success_fraction"]))
        r = float(np.mean(summary["random_success_fraction"]))
        _bench(task, "active_success_after_budget", f"{a:.3f}", "fraction")
        _bench(task, "random_success_after_budget", f"{r:.3f}", "fraction")
        text += f"; after {budget} updates {100 * a:.0f} % vs {100 * r:.0f} % of the range"
    else:
        finals_a = [run["success_fraction"][-1] for run in report["runs"]["active"]]
        finals_r = [run["success_fraction"][-1] for run in report["runs"]["random"]]
        text += (f"; final {100 * float(np.mean(finals_a)):.0f} % vs {100 * float(np.mean(finals_r)):.0f} % "
                 "of the range")
    return [("active vs random order (updates until the whole range succeeds)", text)]


def _transfer(task: str, report: dict) -> list[tuple[str, str]]:
    settings = report["settings"]
    g = {int(k): v["capability"] for k, v in report["transferred"].items()}
    gains = report["relative_gain_over_direct"]
    for k, v in g.items():
        _bench(task, f"transfer_g_t_{k}_samples", f"{v:g}", "cm")
    for k, v in gains.items():
        _bench(task, f"transfer_gain_{k}_samples", "nan" if v is None else f"{100 * v:.0f}", "%")
    text = f"g_t {' -> '.join(f'{g[k]:g}' for k in sorted(g))} cm for {', '.join(str(k) for k in sorted(g))} samples"
    text += "; gain " + ", ".join("n/a (direct use g_t = 0)" if v is None else f"{100 * v:+.0f} %"
                                  for _, v in sorted(gains.items()))
    if report["target_only"]:
        only = report["target_only"]
        _bench(task, "target_only_g_t", f"{only['capability']:g}", "cm")
        text += f"; target-only from the same {only['samples']}: g_t = {only['capability']:g} cm"
    return [(f"transfer env {settings['source_environment']} -> {settings['target_environment']}", text)]


def _dr(task: str, report: dict) -> list[tuple[str, str]]:
    parts = []
    for result in report["results"]:
        _bench(task, f"dr_environments_solved_at_{result['parameter']:g}", result["solved_count"], "of 5")
        parts.append(f"{result['solved_count']} at {result['parameter']:g}")
    return [("domain randomisation: environments (of 5) solved", ", ".join(parts))]


def _draws(task: str, kind: str, report: dict) -> None:
    """Exploration samples drawn, redrawn (the LWR's limits refused them before they ran),
    spent as rollouts and, of those, refused (redraws exhausted): the trial's total and,
    for the exploration comparison, per method."""
    draws = report.get("exploration_draws")
    if not draws:
        return
    for name, counts in [("total", draws["total"])] + [
            (phase.split()[1], c) for phase, c in draws["phases"].items()
            if phase.startswith("compare ") and phase != "compare prediction"]:
        for key in ("drawn", "redrawn", "spent", "spent_refused"):
            _bench(task, f"{kind}_draws_{name}_{key}", counts[key], "samples")


def _finished_report(data_dir: str, kind: str, settings) -> dict | None:
    """The report of a finished trial with exactly these settings in data_dir, if any."""
    with TrialStore(data_dir) as store:
        done = [t for t in store.trials() if t.kind == kind and t.status == "complete"
                and t.settings == json.loads(json.dumps(settings.to_dict()))]
    return json.loads(open(done[-1].report_path).read()) if done else None


SUMMARIES = {"incremental": _incremental, "active": _active, "transfer": _transfer, "dr": _dr}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", choices=TASK_NAMES, default=list(TASK_NAMES))
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--active-runs", type=int, default=5, help="seeds per selection method (thesis: 5)")
    parser.add_argument("--data-dir", default=None, help="keep the trials here (a second run resumes them)")
    args = parser.parse_args()
    data_dir = args.data_dir or tempfile.mkdtemp(prefix="bench-claims-")
    print(f"# trials stored in {data_dir}", flush=True)
    rows: list[tuple[str, str, str, str]] = []
    for task in args.tasks:
        for kind in args.kinds:
            options = {"task": task, "seed": args.seed}
            if kind == "active":
                options["runs"] = args.active_runs
            settings = make_settings(kind, **options)
            started = time.monotonic()
            cpu = time.process_time()
            result = _finished_report(data_dir, kind, settings)
            if result is None:
                outcome = run_trial(data_dir, kind, settings,
                                    progress=lambda message: print(message, file=sys.stderr, flush=True))
                result = json.loads(outcome.report_path.read_text())
                _bench(task, f"{kind}_wall_s", f"{time.monotonic() - started:.0f}", "s")
                _bench(task, f"{kind}_cpu_s", f"{time.process_time() - cpu:.0f}", "s")
                _bench(task, f"{kind}_rollouts_per_cpu_s",
                       f"{outcome.executed / max(time.process_time() - cpu, 1e-9):.1f}", "rollouts/s")
            else:
                print(f"# {task} {kind}: the finished trial {result['trial_id']} is read, not run again", flush=True)
            _bench(task, f"{kind}_trial_rollouts", result.get("rollouts", "nan"), "rollouts")
            _draws(task, kind, result)
            for claim, value in SUMMARIES[kind](task, result):
                rows.append((task, kind, claim, value))
    print("\n| task | trial | claim | here | thesis |\n|---|---|---|---|---|")
    for task, kind, claim, value in rows:
        key = "exploration" if claim.startswith("first success") else kind
        print(f"| {task} | {kind} | {claim} | {value} | {THESIS.get(key, '')} |")


if __name__ == "__main__":
    main()
