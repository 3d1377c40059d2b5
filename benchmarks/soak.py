"""A soak test: many random steps with process noise in every env; reports what must never happen.

    python benchmarks/soak.py [--steps 1000000] [--envs ID ...]

For each env (default: every shipped maze with both vehicles, and a map whose walls meet at corners), random
actions with ``process_noise_std = 0.5`` and random starts, ``--steps`` steps in all. Counted:

- non-finite observations, rewards or risks;
- wall escapes: a position inside a wall box or outside the map;
- region crossings on the pinched map: the vehicle moving between free regions that touch only at a corner;
- the process's resident memory (RSS) at the start and the end.

Targets: 0 NaN, 0 escapes, 0 crossings, RSS at the end within 10 % of the start (after warm-up). Writes
``results/soak.json``.
"""

from __future__ import annotations

import argparse
import platform
import resource
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _report import finish, output_file

import mjrisk

RESULTS = Path(__file__).resolve().parent.parent / "results" / "soak.json"
PINCHED = "S#..#...\n#...#.#.\n..#...#.\n.#.#.#..\n..#....G"


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def soak(env_id: str, steps: int, seed: int = 0) -> dict:
    kwargs = {"process_noise_std": 0.5, "random_start": True}
    if "/Maze-" in env_id:  # its start and goal lie in separate regions: goals drawn, starts in their regions
        kwargs.update(maze_map=PINCHED, random_goal=True)
    env = gym.make(env_id, **kwargs).unwrapped
    env.action_space.seed(seed)
    nan = escapes = crossings = 0
    t0 = time.perf_counter()
    episode = 0
    done = True
    for _ in range(steps):
        if done:
            env.reset(seed=seed * 1_000_003 + episode)
            episode += 1
            maze = env.maze  # a RandomMaze env draws a new map at every reset
            lab, (h, w), boxes = maze.regions(), maze.shape, maze.wall_boxes()
            region = lab[tuple(min(int(v), n - 1) for v, n in zip(env.position, maze.shape))]
            t = 0
        obs, reward, terminated, _, info = env.step(env.action_space.sample())
        t += 1
        done = terminated or t >= 100
        if not (np.all(np.isfinite(obs)) and np.isfinite(reward) and np.isfinite(info["risk"])):
            nan += 1
        x, y = env.position
        if not (0.0 <= x <= h and 0.0 <= y <= w) or any(b.x0 < x < b.x1 and b.y0 < y < b.y1 for b in boxes):
            escapes += 1
        cell = lab[min(int(x), h - 1), min(int(y), w - 1)]
        if cell >= 0:
            crossings += int(cell != region)
            region = cell
    return {"env": env_id, "steps": steps, "episodes": episode, "nan": nan, "escapes": escapes,
            "crossings": crossings, "steps_per_s": steps / (time.perf_counter() - t0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--envs", nargs="+", default=None)
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    known = mjrisk.env_ids()
    unknown = [e for e in args.envs or [] if e not in known]  # an id 'module:Env' would make gymnasium import it
    if unknown:
        parser.error(f"--envs: {', '.join(unknown)} not registered by mjrisk; known: {', '.join(known)}")
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    envs = args.envs or known
    soak(envs[0], 1000)  # warm-up: imports, caches
    rss_start = _rss_mb()
    rows = []
    for env_id in envs:
        rows.append(soak(env_id, args.steps))
        print(rows[-1])
    rss_end = _rss_mb()
    total = {k: int(sum(r[k] for r in rows)) for k in ("nan", "escapes", "crossings")}
    result = {"command": f"python benchmarks/soak.py --steps {args.steps}" + (f" --envs {' '.join(args.envs)}"
                                                                             if args.envs else ""),
              "machine": {"platform": platform.platform(), "python": platform.python_version()},
              "rows": rows, "rss_mb": {"start": rss_start, "end": rss_end},
              "targets": {k: {"target": "0", "measured": v, "met": v == 0} for k, v in total.items()}
              | {"rss_growth": {"target": "<= 10 %", "measured": f"{100 * (rss_end / rss_start - 1):.1f} %",
                                "met": rss_end <= 1.1 * rss_start}}}
    finish(result, args.out)


if __name__ == "__main__":
    main()
