"""The reproduction's figures (matplotlib, Agg backend), each written atomically as a small PNG.

World x is the horizontal axis and y the vertical one.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mjrisk._io import atomic_path

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle
except ImportError as err:  # pragma: no cover
    raise ImportError("mjrisk's figures need matplotlib: pip install 'mjrisk[repro]'") from err

COLORS = ("tab:red", "tab:orange", "tab:blue", "tab:green", "tab:purple")


def _save(fig, path: Path) -> None:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=90, bbox_inches="tight")
    finally:
        plt.close(fig)


def draw_maze(ax, env) -> None:
    maze = env.maze
    h, w = maze.shape
    ax.add_patch(Rectangle((0, 0), h, w, fill=False, lw=2, color="0.2"))
    for b in maze.wall_boxes():
        ax.add_patch(Rectangle((b.x0, b.y0), b.x1 - b.x0, b.y1 - b.y0, color="0.35"))
    ax.add_patch(Circle(tuple(env.goal), env.goal_radius, color="tab:green", alpha=0.25))
    ax.plot(*maze.start, marker="*", color="k", ms=12)
    ax.set_xlim(-0.3, h + 0.3)
    ax.set_ylim(-0.3, w + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def paths_figure(env_id: str, planner, deltas: Sequence[float], path: Path, suffix: str = "",
                 ira: bool = False) -> None:
    """Paths of the policy (circles) and, optionally, IRA (squares) at each bound (paper Fig. 3 / Fig. 4)."""
    import gymnasium as gym

    from mjrisk.plan.ira import plan_ira

    env = gym.make(env_id).unwrapped
    fig, ax = plt.subplots(figsize=(5, 5))
    draw_maze(ax, env)
    for d, color in zip(deltas, COLORS):
        plan = planner.plan(delta=d, certify="state")
        p, tag = plan.positions, "certified" if plan.certified else "NOT certified"
        ax.plot(p[:, 0], p[:, 1], "-o", color=color, ms=4, label=f"risk SAC ({tag}), Delta={d:.1f}")
        if ira:
            result = plan_ira(env.maze, d, sigma=planner.meta["risk_noise_std"], goal_radius=env.goal_radius,
                              radius=env.scene.radius)
            if result.success:
                wp = result.waypoints
                ax.plot(wp[:, 0], wp[:, 1], "--s", color=color, ms=4, mfc="none", label=f"IRA, Delta={d:.1f}")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"{env_id.split('/')[1]}: paths by risk bound{suffix}")
    _save(fig, path)


def flytrap_figure(planner, path: Path, suffix: str = "", *, starts: int = 20, delta: float = 0.2) -> dict:
    """Paths from random free starts at one bound, certified state plans (paper Fig. 5): in colour where
    certified, grey and dashed where the planner found no certified plan (so none is shown as within the bound);
    returns [`mjrisk.experiments.evaluation.random_start_summary`][] of the drawn paths."""

    from mjrisk.experiments.evaluation import random_start_plans, random_start_summary

    env = planner.make_env().unwrapped
    scored = random_start_plans(planner, delta, starts=starts, seed=0, certify="state")
    summary = random_start_summary(scored, delta)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    draw_maze(ax, env)
    for k, (plan, _) in enumerate(scored):
        p = plan.positions
        color, line = (COLORS[k % len(COLORS)], "-") if plan.certified else ("0.45", "--")
        ax.plot(p[:, 0], p[:, 1], line, color=color, lw=1.2, alpha=0.8)
        ax.plot(*p[0], "o" if plan.certified else "x", color=color, ms=3 if plan.certified else 5)
    ok = round(summary["success"] * starts)
    certified = sum(plan.certified for plan, _ in scored)
    ax.set_title(f"FlyTrapBig, Delta={delta}: certified {certified}/{starts} (grey: no certified plan), "
                 f"success {ok}/{starts}, mean risk {summary['risk_exact_mean']:.3f}{suffix}", fontsize=8)
    _save(fig, path)
    return summary


def _curves(runs: Sequence[Path], key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tables = []
    for run in runs:
        with open(Path(run) / "progress.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        tables.append(([float(r["env_steps"]) for r in rows], [float(r[key]) for r in rows]))
    n = min(len(t[0]) for t in tables)
    x = np.array(tables[0][0][:n])
    y = np.array([t[1][:n] for t in tables])
    return x, y.mean(0), y.std(0)


def training_curves(sac_runs: Sequence[Path], risk_runs: Sequence[Path], path: Path, suffix: str = "",
                    delta: float = 0.2) -> None:
    """Plain SAC vs risk SAC at a fixed bound: steps, distance and risk, one-std bands (paper Fig. 2)."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for runs, label, color in ((sac_runs, f"SAC ({len(sac_runs)} seeds)", "tab:gray"),
                               (risk_runs, f"risk SAC ({len(risk_runs)} seeds)", "tab:blue")):
        for ax, key, title in zip(axes, ("eval_steps", "eval_distance", "eval_risk"),
                                  ("steps to goal", "distance", "execution risk")):
            x, m, s = _curves(runs, key)
            ax.plot(x, m, color=color, label=label)
            ax.fill_between(x, m - s, m + s, color=color, alpha=0.2)
            ax.set_title(title)
            ax.set_xlabel("environment steps")
    axes[2].axhline(delta, color="tab:orange", ls="--", label=f"Delta={delta}")
    axes[2].legend(fontsize=7)
    fig.suptitle(f"OneObstacle, fixed Delta={delta}{suffix}", y=1.04)
    _save(fig, path)


def calibration_plot(cal: dict, path: Path, suffix: str = "") -> None:
    """Achieved execution risk against the bound, with the line risk = Delta."""
    deltas = np.array(cal["deltas"])
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    ax.plot(deltas, deltas, "--", color="0.4", label="risk = Delta")
    for (env_id, entry), color in zip(cal["envs"].items(), COLORS[2:]):
        m, s = np.array(entry["risk_mean"]), np.array(entry["risk_std"])
        ax.errorbar(deltas, m, yerr=s, fmt="-o", color=color, ms=4, capsize=2,
                    label=f"{env_id.split('/')[1]} ({entry['seeds']} seeds)")
        if "critic_risk_mean" in entry:
            ax.plot(deltas, entry["critic_risk_mean"], ":", color=color, label="  its risk critic at the start")
    ax.set_xlabel("risk bound Delta")
    ax.set_ylabel("execution risk (exact, fixed start)")
    ax.legend(fontsize=7)
    ax.set_title(f"Calibration{suffix}")
    _save(fig, path)


# Distance against risk: a colour per config (the planner name's part before ", "), a line style and marker per
# way of planning with it; the baselines in black and grey.
_VARIANT_STYLE = {"raw": (":", "o"), "certified (state)": ("--", "s"), "certified (closed loop)": ("-", "^")}
_BASELINE_STYLE = {"IRA": ("black", "-", "D"), "reference (state)": ("0.55", "-", "x")}


def _planner_style(name: str, config_colors: dict[str, object]) -> tuple[object, str, str]:
    if name in _BASELINE_STYLE:
        return _BASELINE_STYLE[name]
    config, _, variant = name.partition(", ")
    line, marker = _VARIANT_STYLE.get(variant, ("-.", "v"))
    return config_colors[config], line, marker


def _finite(v) -> bool:
    """A measured number: not None (strict JSON's null) and not NaN."""
    return v is not None and bool(np.isfinite(v))


def tradeoff_plot(summaries: dict[str, list[dict]], path: Path, suffix: str = "") -> None:
    """Distance against risk, one row of panels per environment (state risk, closed-loop risk), one line per
    planner over the bounds ([`mjrisk.experiments.tradeoff.summarise`][]; certified planners over their certified
    plans).
    A config keeps its colour in every panel; dotted: raw, dashed: certified state, solid: certified closed loop.
    Hollow markers: the mean risk exceeds Delta."""
    envs = list(summaries)
    names = {s["planner"] for rows in summaries.values() for s in rows}
    configs = sorted({n.partition(", ")[0] for n in names if n not in _BASELINE_STYLE})
    config_colors = {c: plt.cm.tab10(k % 10) for k, c in enumerate(configs)}
    fig, axes = plt.subplots(len(envs), 2, figsize=(10, 4.4 * len(envs)), squeeze=False)
    for row, env_id in enumerate(envs):
        planners = sorted({s["planner"] for s in summaries[env_id]})
        for col, (key, label) in enumerate((("risk_state", "exact state risk (paper-way)"),
                                            ("risk_closed_loop", "closed-loop risk (swept, noisy)"))):
            ax = axes[row, col]
            for name in planners:
                color, line, marker = _planner_style(name, config_colors)
                pts = sorted((s for s in summaries[env_id] if s["planner"] == name), key=lambda s: s["delta"])
                pts = [s for s in pts if _finite(s["distance"]) and _finite(s[key])]
                x, y = np.array([s[key] for s in pts]), np.array([s["distance"] for s in pts])
                over = np.array([s[key] > s["delta"] for s in pts], dtype=bool)
                ax.plot(x, y, line, color=color, lw=1.2, label=name)
                ax.plot(x[~over], y[~over], marker, color=color, ms=5, ls="none")
                ax.plot(x[over], y[over], marker, color=color, ms=5, ls="none", mfc="none")
            ax.set_xlabel(label)
            ax.set_ylabel("distance to the goal region")
            ax.set_title(f"{env_id.split('/')[1]}: {label.split(' (')[0]}{suffix}", fontsize=9)
            if col == 1:
                ax.legend(fontsize=6, loc="upper right")
    fig.subplots_adjust(hspace=0.32)
    _save(fig, path)
