"""The reproduction's tables: per-seed evaluation rows ([`mjrisk.experiments.evaluation`][]) combined over seeds,
in JSON and Markdown.

Distances compare planners only on plans that keep their bound. A plan *keeps* its bound under a risk measure
when it reaches the goal and its risk under that measure is at most Delta:

- ``"state"``: the exact paper-way risk ``1 - prod(1 - r_b)`` over the path's states (``risk_exact``);
- ``"closed_loop"``: the fraction of noisy closed-loop executions whose swept disc touches a wall
  (``risk_closed_loop``, the point estimate; its standard error is in the table beside it).

Every planner's distance is `mjrisk.plan.paths.distance_to_goal`, to where the path crosses the goal circle.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

RISK_KEYS = {"state": "risk_exact", "closed_loop": "risk_closed_loop"}

PAPER_TABLE1 = {"IRA (paper)": {0.1: (8.20, 0.16, 0.024), 0.2: (8.04, 0.15, 0.051), 0.3: (7.93, 0.16, 0.071)},
                "risk SAC (paper)": {0.1: (8.04, 0.0128, 0.055), 0.2: (7.75, 0.0085, 0.125),
                                     0.3: (7.52, 0.0075, 0.242)}}
PAPER_TABLE2 = {"risk SAC (paper)": {0.1: (9.00, 0.0094, 0.076), 0.2: (8.00, 0.0071, 0.142),
                                     0.3: (8.00, 0.0072, 0.214)}}


def keeps_bound(row: dict[str, Any], measure: str) -> bool:
    """Whether one evaluated plan reached the goal with its risk under ``measure`` at most its Delta."""
    key = RISK_KEYS[measure]
    return row.get("success") == 1.0 and key in row and row[key] <= row["delta"]


def mean_rows(per_seed: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Row by row over seeds: the mean of each figure; the distance's mean and sample std over the seeds whose
    path reached the goal (a failed path's length is no distance to the goal); the mean distance over the seeds
    whose plan keeps its bound under each measure, and how many did (``distance_within_state``,
    ``within_state``, ``..._closed_loop``); the closed-loop risk's standard error of that mean; how many seeds'
    exact risk exceeds the bound; how many plans were certified; IRA's solver status."""
    rows = []
    for group in zip(*per_seed):
        delta = group[0]["delta"]
        row: dict[str, Any] = {"method": group[0]["method"], "delta": delta}
        for key in ("plan_time_s", "risk", "risk_exact", "risk_closed_loop", "risk_closed_loop_states", "success",
                    "conditioned_delta"):
            values = [g[key] for g in group if key in g]
            row[key] = float(np.mean(values)) if values else float("nan")
        reached = [g["distance"] for g in group if g.get("success") == 1.0]
        row["distance"] = float(np.mean(reached)) if reached else float("nan")
        row["distance_std"] = float(np.std(reached, ddof=1)) if len(reached) > 1 else 0.0
        for measure in RISK_KEYS:
            kept = [g["distance"] for g in group if keeps_bound(g, measure)]
            row[f"within_{measure}"] = len(kept)
            row[f"distance_within_{measure}"] = float(np.mean(kept)) if kept else float("nan")
        se = [g["risk_closed_loop_se"] for g in group if "risk_closed_loop_se" in g]
        row["risk_closed_loop_se"] = float(np.sqrt(np.sum(np.square(se))) / len(se)) if se else float("nan")
        row["seeds_over_bound"] = int(sum(g["risk_exact"] > delta for g in group if "risk_exact" in g))
        if "certification" in group[0]:
            row["certified"] = int(sum(g["certification"] == "certified" for g in group))
        if "status" in group[0]:
            row["status"] = ", ".join(sorted({g["status"] for g in group}))
        row["seeds"] = len(group)
        rows.append(row)
    return rows


def _within(r: dict[str, Any], measure: str) -> str:
    n, d = r.get(f"within_{measure}", 0), r.get(f"distance_within_{measure}", float("nan"))
    return f"none of {r['seeds']}" if n == 0 else f"{d:.2f} ({n} of {r['seeds']})"


def table_md(title: str, rows: list[dict[str, Any]], quick: bool, paper: dict | None = None) -> str:
    lines = [f"# {title}" + (" (QUICK RUN: reduced budgets, not the paper's protocol)" if quick else ""), ""]
    lines.append("| method | Delta | certified | distance, plans within Delta (state) | distance, within Delta "
                 "(closed loop) | distance, all that reached | planning time [s] | risk (paper-way, MC 500) "
                 "| risk (exact state) | seeds with exact risk > Delta | risk (closed loop) ± se "
                 "| closed loop, states only | success | seeds |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r.get("status", "optimal") != "optimal":
            lines.append(f"| {r['method']} | {r['delta']:.2f} | | no plan: {r['status']} | | | | | | | | | "
                         f"{r['success']:.2f} | {r['seeds']} |")
            continue
        distance = "no success" if math.isnan(r["distance"]) else f"{r['distance']:.2f} ± {r['distance_std']:.2f}"
        certified = f"{r['certified']} of {r['seeds']}" if "certified" in r else "n/a"
        lines.append(f"| {r['method']} | {r['delta']:.2f} | {certified} | {_within(r, 'state')} | "
                     f"{_within(r, 'closed_loop')} | {distance} | {r['plan_time_s']:.4f} | "
                     f"{r['risk']:.3f} | {r['risk_exact']:.3f} | {r['seeds_over_bound']} of {r['seeds']} | "
                     f"{r['risk_closed_loop']:.3f} ± {r['risk_closed_loop_se']:.3f} | "
                     f"{r['risk_closed_loop_states']:.3f} | {r['success']:.2f} | {r['seeds']} |")
    lines += ["", "Methods: `risk_sac` is the raw policy conditioned on Delta; `risk_sac_certified_state` and "
              "`risk_sac_certified_closed_loop` the certified plans (`mjrisk.plan.certify`: the largest conditioning "
              "bound Delta' <= Delta whose plan passes the test; where none does, the raw plan, counted as not "
              "certified). Distance: to where the path crosses the goal circle, the same for every planner; "
              "the first two distance columns average only the seeds whose plan reached the goal within Delta "
              "under that column's risk measure (state: exact paper-way risk; closed loop: the point estimate), "
              "with how many did; the third, mean ± sample std over all that reached the goal. Closed loop: "
              "noisy executions touching a wall on the way (swept disc), the policy conditioned on the plan's "
              "Delta'; states only: executions from the same noise seed, tested only at the states reached, as "
              "the paper-way risk is."]
    if paper:
        lines += ["", "The paper's numbers, for comparison (\"distance travelled to goal\"; the paper does not say "
                  "where in the goal region it ends):", "",
                  "| method | Delta | distance | time [s] | risk |", "|---|---|---|---|---|"]
        for method, values in paper.items():
            for d, (dist, t, risk) in values.items():
                lines.append(f"| {method} | {d:.2f} | {dist:.2f} | {t} | {risk:.3f} |")
    return "\n".join(lines) + "\n"
