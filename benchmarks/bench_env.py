"""Environment speed, measured in one run against Gymnasium-Robotics' PointMaze_UMaze-v3 as the reference.

    pip install -e ".[bench]" && python benchmarks/bench_env.py [--steps 20000] [--repeats 5]

Measures env steps/s (random actions, pre-drawn, episodes reset on termination or truncation) for
PointMaze and for mjrisk envs with ``risk_method="exact"`` and ``"mc"``, and the time of one 500-sample
MuJoCo Monte Carlo risk query. Each figure is the median of ``--repeats`` interleaved repetitions; each target's
ratio is the median of the ratios within a repetition (the two envs run back to back).
The map-conditioned env (``mjrisk/RandomMaze-Point-v0``) is measured on one map and with a new map every episode,
and the time of a reset of each, and with 4 movers (`MOVERS_4`). Targets: a step with exact risk at least 1.5x
PointMaze's plain step rate; a 500-sample MC query under 0.5 ms; a new map per episode keeps at least 0.8x the step
rate on one map; 4 movers keep at least 0.7x the rate without.
Writes ``results/bench_env.json``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _report import finish, output_file

import mjrisk
import mjrisk.sim.mazegen
from mjrisk.risk.state import MonteCarloRisk

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_env.json"
#: The movers of the movers row: two constant-velocity discs, a random-walk box and disc (mjrisk.sim.movers).
MOVERS_4 = [
    {"kind": "constant_velocity", "count": 2, "shape": "disc", "radius": 0.3, "speed": [0.05, 0.2], "accel_std": 0.03},
    {"kind": "random_walk", "shape": "box", "half_size": [0.25, 0.25], "step_std": 0.1},
    {"kind": "random_walk", "shape": "disc", "radius": 0.25, "step_std": 0.12},
]


def steps_per_second(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def mc_query_seconds(mc: MonteCarloRisk, positions: np.ndarray, rng: np.random.Generator) -> float:
    mc(positions[0], rng)  # warm-up
    start = time.perf_counter()
    for p in positions:
        mc(p, rng)
    return (time.perf_counter() - start) / len(positions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()

    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    rng = np.random.default_rng(0)
    envs = {
        "PointMaze_UMaze-v3 (reference)": gym.make("PointMaze_UMaze-v3"),
        "OneObstacle-Point exact": gym.make("mjrisk/OneObstacle-Point-v0"),
        "OneObstacle-Point exact, random starts": gym.make("mjrisk/OneObstacle-Point-v0", random_start=True),
        "FlyTrapBig-Point exact": gym.make("mjrisk/FlyTrapBig-Point-v0"),
        "TwoRooms-Dubins exact": gym.make("mjrisk/TwoRooms-Dubins-v0"),
        "OneObstacle-Point mc (500 samples)": gym.make("mjrisk/OneObstacle-Point-v0", risk_method="mc"),
        # The map-conditioned env: one map (its rays and route on every step) and a new map every episode.
        "RandomMaze-Point, one map": gym.make("mjrisk/RandomMaze-Point-v0", maze=mjrisk.sim.mazegen.random_maze(
            (10, 10), "rooms", 0)),
        "RandomMaze-Point, a new map per episode": gym.make("mjrisk/RandomMaze-Point-v0"),
        "RandomMaze-Point, a new map per episode, 4 movers": gym.make("mjrisk/RandomMaze-Point-v0", movers=MOVERS_4),
    }
    actions = {name: np.stack([env.action_space.sample() for _ in range(args.steps)])
               for name, env in envs.items() for _ in [env.action_space.seed(0)]}
    mc_steps = max(args.steps // 20, 200)
    maze = mjrisk.get_maze("OneObstacle")
    mc = MonteCarloRisk(maze, samples=500)
    free = np.array([maze.sample_free(rng, 0.1) for _ in range(500)])
    near = free[maze.clearance(free) < 1.0]

    rates: dict[str, list[float]] = {name: [] for name in envs}
    mc_free, mc_near = [], []
    for _ in range(args.repeats):  # interleaved, so drifts in machine load hit every figure alike
        for name, env in envs.items():
            n = mc_steps if " mc " in name else args.steps
            rates[name].append(steps_per_second(env, actions[name][:n]))
        mc_free.append(mc_query_seconds(mc, free, rng))
        mc_near.append(mc_query_seconds(mc, near, rng))

    ref = statistics.median(rates["PointMaze_UMaze-v3 (reference)"])
    rows = []
    for name, values in rates.items():
        med = statistics.median(values)
        rows.append({"env": name, "steps_per_s": med, "ratio_to_pointmaze": med / ref,
                     "repeats": [round(v, 1) for v in values]})
    mc_row = {"mc_query_ms_random_free_state": statistics.median(mc_free) * 1e3,
              "mc_query_ms_within_1_of_a_wall": statistics.median(mc_near) * 1e3}

    def paired(name: str, reference: str) -> float:
        """The median over repeats of one repeat's rate over the reference's in the same repeat: the two ran
        back to back, so a drift in the machine's load between repeats cancels (medians of each apart do not)."""
        return statistics.median(a / b for a, b in zip(rates[name], rates[reference]))

    exact_ratio = paired("OneObstacle-Point exact", "PointMaze_UMaze-v3 (reference)")
    new_map = paired("RandomMaze-Point, a new map per episode", "RandomMaze-Point, one map")
    with_movers = paired("RandomMaze-Point, a new map per episode, 4 movers", "RandomMaze-Point, a new map per episode")
    resets = {}
    for name in ("RandomMaze-Point, one map", "RandomMaze-Point, a new map per episode"):
        env = envs[name]
        start = time.perf_counter()
        for seed in range(200):
            env.reset(seed=seed)
        resets[name] = (time.perf_counter() - start) / 200 * 1e3
    result = {
        "command": "python benchmarks/bench_env.py " + f"--steps {args.steps} --repeats {args.repeats}",
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "versions": {"mjrisk": mjrisk.__version__, "mujoco": __import__("mujoco").__version__,
                     "gymnasium": gym.__version__, "gymnasium_robotics": gymnasium_robotics.__version__},
        "env_steps": rows,
        "mc_risk_query": mc_row,
        "reset_ms": resets,
        "targets": {
            "new_map_step_rate_vs_one_map": {"target": ">= 0.8", "measured": round(new_map, 3), "met": new_map >= 0.8},
            "four_movers_step_rate_vs_none": {"target": ">= 0.7", "measured": round(with_movers, 3),
                                              "met": with_movers >= 0.7},
            "exact_step_rate_vs_pointmaze": {"target": ">= 1.5", "measured": round(exact_ratio, 3),
                                             "met": exact_ratio >= 1.5},
            "mc_500_sample_query_ms": {"target": "< 0.5", "measured": round(mc_row["mc_query_ms_random_free_state"], 3),
                                       "met": mc_row["mc_query_ms_random_free_state"] < 0.5},
        },
    }
    print(f"{'env':<40} {'steps/s':>10} {'x PointMaze':>12}")
    for row in rows:
        print(f"{row['env']:<40} {row['steps_per_s']:>10.0f} {row['ratio_to_pointmaze']:>12.2f}")
    for key, value in mc_row.items():
        print(f"{key:<40} {value:>10.3f} ms")
    finish(result, args.out)


if __name__ == "__main__":
    main()
