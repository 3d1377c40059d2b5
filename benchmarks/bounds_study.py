"""Do the bounds hold? Issue 8's targets, measured on trained runs: raw, certified and constrained planners,
IRA and the reference planner, over Delta = 0.05, 0.10, ..., 0.40 from each scene's fixed start.

    python benchmarks/bounds_study.py --group paper=runs/one_obstacle-seed{0,1,2} \\
        --group lagrangian=runs/one_obstacle_lagrangian-seed{0,1,2} \\
        --group swept=runs/one_obstacle_swept-seed{0,1,2} [--rollouts 500] [--threads 1]

Every group's runs must share one environment; a study may mix environments (each gets its own rows). A run
may be ``pretrained:NAME``. Rows come from :func:`mjrisk.experiments.tradeoff.tradeoff_rows` (one scorer for every
planner: the fair distance, the exact state risk, the closed-loop risk with fresh noise). Writes
``results/bounds_study.json`` and ``results/bounds_tradeoff.png``, and prints each target, met or not:

- certified "state": a certified plan exists for every (seed, Delta), and its exact risk is <= Delta;
- certified "closed_loop": closed-loop risk on fresh rollouts <= Delta + 2 standard errors for every
  (seed, Delta) where a plan was certified, and how many were;
- each constrained group raw: (seed, Delta) pairs over Delta on the state risk (target 0), mean risk/Delta
  (target >= 0.85); a swept-trained group: closed loop <= Delta + 2 se at every Delta, mean ratio >= 0.7;
- distance: at every Delta, each group's certified plans (mean over the seeds that have one) against IRA's
  where IRA keeps the bound under the same measure (target: no longer), and the certified state plans against
  the reference planner's (target: within 5 %).

``--ceiling`` sets the certification searches' ceiling (:meth:`mjrisk.Planner.plan`): by default each policy
searches up to the top of its training range where its file records it.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from _report import finish, output_file

from mjrisk.experiments import figures
from mjrisk.experiments.reproduce import CALIBRATION_DELTAS as DELTAS
from mjrisk.experiments.tradeoff import summarise, tradeoff_rows
from mjrisk.plan.planner import Planner

RESULTS = Path(__file__).resolve().parent.parent / "results"


def _keeps(row: dict, measure: str) -> bool:
    """Whether a row's plan keeps its bound under ``measure``: the exact state risk, or the closed-loop touch
    fraction within Delta + 2 se (the test the certified closed-loop plans are held to on fresh rollouts)."""
    if measure == "state":
        return row["risk_state"] <= row["delta"]
    return row["risk_closed_loop"] <= row["delta"] + 2 * row["risk_closed_loop_se"]


def _targets(rows: list[dict], groups: dict[str, list[Planner]]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    by = defaultdict(list)
    for r in rows:
        by[r["planner"]].append(r)
    for name, planners in groups.items():
        cert = by[f"{name}, certified (state)"]
        ok = [r["status"] == "certified" and r["risk_state"] <= r["delta"] for r in cert]
        out[f"{name}: certified state plan exists and keeps Delta"] = {
            "target": f"{len(cert)} of {len(cert)}", "measured": f"{sum(ok)} of {len(cert)}", "met": all(ok)}
        loop = [r for r in by[f"{name}, certified (closed loop)"] if r["status"] == "certified"]
        held = [_keeps(r, "closed_loop") for r in loop]
        n_all = len(by[f"{name}, certified (closed loop)"])
        out[f"{name}: certified closed loop <= Delta + 2 se on fresh rollouts"] = {
            "target": f"{n_all} of {n_all}", "measured": f"{sum(held)} of {len(loop)} certified, of {n_all}",
            "met": len(loop) == n_all and all(held)}
        raw = by[f"{name}, raw"]
        over = sum(r["risk_state"] > r["delta"] for r in raw)
        ratio = float(np.mean([r["risk_state"] / r["delta"] for r in raw]))
        out[f"{name}: raw (seed, Delta) pairs over Delta, state risk"] = {
            "target": "0", "measured": f"{over} of {len(raw)}", "met": over == 0}
        out[f"{name}: raw mean state risk / Delta"] = {"target": ">= 0.85", "measured": round(ratio, 3),
                                                      "met": ratio >= 0.85}
        if planners[0].meta.get("risk_model") == "swept":
            cl_over = sum(not _keeps(r, "closed_loop") for r in raw)
            cl_ratio = float(np.mean([r["risk_closed_loop"] / r["delta"] for r in raw]))
            out[f"{name}: raw closed loop > Delta + 2 se"] = {"target": "0", "measured": f"{cl_over} of {len(raw)}",
                                                              "met": cl_over == 0}
            out[f"{name}: raw mean closed-loop risk / Delta"] = {"target": ">= 0.7", "measured": round(cl_ratio, 3),
                                                                 "met": cl_ratio >= 0.7}
    return out


def _distance_targets(rows: list[dict], env_id: str, groups: dict[str, list[Planner]]) -> dict[str, dict]:
    """Per group, measure and Delta: the mean distance of its certified plans over the seeds that have one,
    against IRA's where IRA's plan keeps the bound under the same measure, and (state) the reference
    planner's; the worst Delta is reported."""
    out = {}
    for name in groups:
        for measure, column in (("state", "state"), ("closed loop", "closed_loop")):
            vs_ira, vs_ref = [], []
            for d in DELTAS:
                mine = [r["distance"] for r in rows if r["planner"] == f"{name}, certified ({measure})"
                        and r["delta"] == d and r["status"] == "certified"]
                ira = [r["distance"] for r in rows if r["planner"] == "IRA" and r["delta"] == d and _keeps(r, column)]
                ref = [r["distance"] for r in rows if r["planner"] == "reference (state)" and r["delta"] == d]
                if mine and ira:
                    vs_ira.append(float(np.mean(mine)) - ira[0])
                if mine and ref and measure == "state":  # the reference keeps state bounds, not closed-loop ones
                    vs_ref.append(float(np.mean(mine)) / ref[0] - 1.0)
            if vs_ira:
                out[f"{env_id} {name}: certified {measure} distance minus IRA's, worst Delta"] = {
                    "target": "<= 0", "measured": round(max(vs_ira), 3), "met": max(vs_ira) <= 0.0,
                    "per_delta": [round(v, 3) for v in vs_ira]}
            if vs_ref:
                out[f"{env_id} {name}: certified state distance over the reference, worst Delta"] = {
                    "target": "<= 5 %", "measured": f"{100 * max(vs_ref):.1f} %", "met": max(vs_ref) <= 0.05}
    return out


def _groups(items: list[list[str]]) -> dict[str, list[str]]:
    """``--group`` arguments to ``{name: [run, ...]}``: each argument's words are ``NAME=RUN[,RUN...]`` or, after
    the first, ``RUN[,RUN...]`` or again ``NAME=...`` with the same name (what a shell's brace expansion of
    ``NAME=runs/x-seed{0,1,2}`` gives)."""
    groups: dict[str, list[str]] = {}
    for words in items:
        name = None
        for word in words:
            head, sep, runs = word.partition("=")
            if sep and (name is None or head == name):
                name = head
            elif name is None or sep:
                raise SystemExit(f"--group {' '.join(words)!r}: expected NAME=RUN[,RUN...], one NAME per --group")
            else:
                runs = word
            if not name:
                raise SystemExit(f"--group {' '.join(words)!r}: the group needs a name (NAME=RUN,...)")
            if name in groups and word == words[0]:
                raise SystemExit(f"--group {name} is given twice; list all its runs in one --group")
            groups.setdefault(name, []).extend(r for r in runs.split(",") if r)
        if not groups.get(name):
            raise SystemExit(f"--group {' '.join(words)!r}: no runs given")
    return groups


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--group", action="append", nargs="+", required=True, metavar="NAME=RUN[,RUN...]",
                        help="a named group of runs (one per seed), repeatable; RUNs after commas or spaces, "
                             "each with or without its NAME= (so a shell's NAME=runs/x-seed{0,1,2} works)")
    parser.add_argument("--rollouts", type=int, default=500)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--no-reference", action="store_true", help="skip the reference planner")
    parser.add_argument("--max-rollouts", type=int, default=None,
                        help="closed-loop certification's most executions per try (default: the planner's)")
    parser.add_argument("--ceiling", type=float, default=None,
                        help="the certification searches' ceiling (Planner.plan): default, each policy's training "
                             "range where its file records it; 0 keeps them within [0, Delta]")
    parser.add_argument("--out", type=output_file, default=RESULTS / "bounds_study.json")
    parser.add_argument("--figure", type=output_file, default=RESULTS / "bounds_tradeoff.png")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    by_env: dict[str, dict[str, list[Planner]]] = defaultdict(dict)
    specs = _groups(args.group)
    for name, runs in specs.items():
        planners = [Planner.from_spec(r) for r in runs]
        envs = {p.env_id for p in planners}
        if len(envs) != 1:
            raise SystemExit(f"--group {name}: its runs are of {len(envs)} environments ({', '.join(sorted(envs))}); "
                             "a group's runs must share one")
        by_env[envs.pop()][name] = planners
    t0 = time.perf_counter()
    result = {"command": "python benchmarks/bounds_study.py " + " ".join(f"--group {name}={','.join(runs)}"
                                                                          for name, runs in specs.items())
              + f" --rollouts {args.rollouts} --threads {args.threads}" + (" --no-reference" if args.no_reference
                                                                           else "")
              + (f" --max-rollouts {args.max_rollouts}" if args.max_rollouts else "")
              + (f" --ceiling {args.ceiling}" if args.ceiling is not None else ""),
              "machine": {"platform": platform.platform(), "python": platform.python_version()},
              "deltas": list(DELTAS), "groups": specs, "envs": {}, "targets": {}}
    for env_id, groups in by_env.items():
        options = {key: value for key, value in (("max_rollouts", args.max_rollouts), ("ceiling", args.ceiling))
                   if value is not None} or None
        rows = tradeoff_rows(env_id, groups, DELTAS, rollouts=args.rollouts, reference=not args.no_reference,
                             plan_options=options)
        result["envs"][env_id] = {"rows": rows, "summary": summarise(rows)}
        result["targets"].update({f"{env_id.split('/')[1]} {k}": v for k, v in _targets(rows, groups).items()})
        result["targets"].update(_distance_targets(rows, env_id.split("/")[1], groups))
        print(f"{env_id}: {len(rows)} rows, {time.perf_counter() - t0:.0f} s so far")
    result["wall_time_s"] = time.perf_counter() - t0
    figures.tradeoff_plot({e: v["summary"] for e, v in result["envs"].items()}, args.figure)
    finish(result, args.out)


if __name__ == "__main__":
    main()
