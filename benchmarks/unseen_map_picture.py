"""The README's picture: a certified plan of the map-conditioned policy on a held-out map, rendered offscreen.

    MUJOCO_GL=egl python benchmarks/unseen_map_picture.py [--policy pretrained:RandomMaze-Point] [--seed 3]
        [--delta 0.1] [--out docs/images/unseen_map.png]

The map is drawn from the held-out stream of ``bench_generalize.py`` (never a training map's seed stream): the
first seed from ``--seed`` on whose plan is certified "state" at ``--delta`` and goes round a wall (longer than
1.3 times the straight line). The map is written beside the picture (``unseen_map.txt``) and
the picture drawn by ``mjrisk render --out FILE.png`` (the command is printed): the map, the plan, the bound, the
certificate's verdict, the plan's exact state risk and its distance.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from bench_generalize import HELD_OUT

import mjrisk  # noqa: F401  (registers the ids)
from mjrisk import cli
from mjrisk._io import atomic_write_text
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    map_file = args.out.with_suffix(".txt")
    atomic_write_text(maze.to_ascii() + "\n", map_file)
    # The picture is what `mjrisk render` draws of the plan: the command a reader can run on the map file.
    argv = ["render", "--policy", args.policy, "--maze-map", str(map_file), "--start", *map(repr, maze.start),
            "--goal", *map(repr, maze.goal), "--delta", repr(args.delta), "--out", str(args.out)]
    print("mjrisk " + " ".join(argv))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raise SystemExit(cli.main(argv))


if __name__ == "__main__":
    main()
