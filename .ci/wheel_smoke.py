"""Run from outside the checkout with a plain (non-editable) install: every env must build from the wheel."""

import pathlib
import sys

import gymnasium as gym

import mjrisk
from mjrisk.sim.scene import assets_dir

here = pathlib.Path(mjrisk.__file__).resolve().parent
assert "site-packages" in str(here), f"mjrisk imported from {here}, not from the installed wheel"
assert assets_dir() == here / "assets" / "xml", assets_dir()
assert (assets_dir() / "point.xml").is_file() and (assets_dir() / "one_obstacle_point.xml").is_file()
from mjrisk.plan.planner import Planner, pretrained_names  # noqa: E402

assert "OneObstacle-Point" in pretrained_names(), pretrained_names()
assert Planner.pretrained("OneObstacle-Point").plan(delta=0.2).success
for env_id in mjrisk.env_ids():
    kwargs = {"maze_map": "S..\n.#.\n..G"} if "/Maze-" in env_id else {}
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
print(f"wheel smoke test: {len(mjrisk.env_ids())} envs built from {here}", file=sys.stderr)
