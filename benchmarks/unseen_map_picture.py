"""The README's picture: a certified plan of the map-conditioned policy on a held-out map, rendered offscreen.

    MUJOCO_GL=egl python benchmarks/unseen_map_picture.py [--policy pretrained:RandomMaze-Point] [--seed 3]
        [--delta 0.1] [--out docs/images/unseen_map.png]

The map is drawn from the held-out stream of ``bench_generalize.py`` (never a training map's seed stream): the
first seed from ``--seed`` on whose plan is certified "state" at ``--delta`` and goes round a wall (longer than
1.3 times the straight line). The plan is replayed in the environment and drawn with its trail; the caption
gives the bound, the plan's exact state risk and its distance.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from bench_generalize import HELD_OUT

import mjrisk  # noqa: F401  (registers the ids)
from mjrisk._io import atomic_path
from mjrisk.envs.rendering import caption
from mjrisk.plan.planner import Planner
from mjrisk.sim.mazegen import random_maze

OUT = Path(__file__).resolve().parent.parent / "docs" / "images" / "unseen_map.png"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="pretrained:RandomMaze-Point")
    parser.add_argument("--seed", type=int, default=3, help="the held-out map's seed")
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--size", type=int, default=12)
    parser.add_argument("--delta", type=float, default=0.1)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    planner = Planner.from_spec(args.policy)
    for seed in range(args.seed, args.seed + 100):  # the first map whose certified plan goes round a wall
        maze = random_maze((args.size, args.size), args.family, np.random.default_rng([HELD_OUT, seed]),
                           name=f"{args.family}-{seed}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = planner.plan(maze=maze, delta=args.delta)
        straight = float(np.hypot(*(np.asarray(maze.goal) - maze.start)))
        if plan.certified and plan.distance > 1.3 * straight:
            break
    else:
        raise SystemExit(f"no certified plan round a wall at Delta {args.delta} on seeds {args.seed} to {seed}")
    print(f"held-out map seed {seed}: {plan}")
    env = planner.make_env(maze=maze, render_mode="rgb_array", width=480, height=480).unwrapped
    env.reset(seed=0, options={"start": tuple(plan.positions[0]), "goal": plan.goal})
    for a in plan.actions:
        env.step(a)
    frame = caption(env.render(), f"unseen map, Delta {args.delta:g}: certified, state risk {plan.risk:.3f}, "
                                  f"distance {plan.distance:.2f}")
    env.close()
    from PIL import Image

    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        Image.fromarray(frame).save(tmp, format="PNG", optimize=True)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
