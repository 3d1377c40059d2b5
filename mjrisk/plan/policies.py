"""Simple reference policies for rollouts and videos: random actions, and heading straight for the goal."""

from __future__ import annotations

import math

import numpy as np

from mjrisk._io import check_unit
from mjrisk.envs.env import MazeEnv
from mjrisk.envs.wrappers import remaining_budget


class RandomPolicy:
    """Uniform random actions from the action space, seeded."""

    def __init__(self, env: MazeEnv, seed: int | None = None):
        self.space = env.action_space
        self.space.seed(seed)

    def __call__(self, env: MazeEnv, obs: np.ndarray) -> np.ndarray:
        return self.space.sample()


class StraightPolicy:
    """Full speed straight at the goal (point), or steer toward it at a moderate speed (Dubins)."""

    def __init__(self, env: MazeEnv, seed: int | None = None):
        del seed

    def __call__(self, env: MazeEnv, obs: np.ndarray) -> np.ndarray:
        to_goal = env.goal - env.position
        if env.vehicle.name == "point":
            scale = max(np.abs(to_goal).max(), 1e-9)
            return np.clip(to_goal / scale, -1.0, 1.0)
        heading = math.atan2(to_goal[1], to_goal[0])
        turn = math.atan2(math.sin(heading - env.vehicle.theta), math.cos(heading - env.vehicle.theta))
        accel = 0.6 - env.vehicle.speed
        return np.clip([turn, accel], env.vehicle.action_low, env.vehicle.action_high)


class TrainedPolicy:
    """A trained policy (run directory, ``policy.pt``, ``pretrained:NAME`` or a loaded Planner) acting
    deterministically under the bound ``delta``.

    ``certify`` (``"state"`` or ``"closed_loop"``; default ``None``, the raw policy): plan from ``start`` to
    ``goal`` (default: the scene's; ``maze``: the map of a map-conditioned policy) with `mjrisk.Planner.plan`
    first and execute the certified plan as its
    certificate speaks of it: act with its ``conditioned_delta``, or, for a plan sampled from the policy's
    distribution, track its path ([`mjrisk.plan.closed_loop.waypoint_tracker`][]). ``self.plan`` is that plan and
    ``self.status`` its status; where no plan is certified the policy acts with ``delta`` and says so in
    ``status``. ``movers``: a placed [`Movers`][mjrisk.sim.movers.Movers] to plan among (``Planner.plan(movers=)``);
    ``max_steps``: the plan's horizon (``Planner.plan(max_steps=)``; default: from the map's route).

    A policy trained with ``budget = "remaining"`` sees the remaining budget, updated each step with the exact
    immediate risk of the state reached, as in `mjrisk.Planner.plan`; [`reset`][] starts an episode.
    """

    def __init__(self, path, delta: float = 0.2, *, certify: str | None = None, start=None, goal=None,
                 maze=None, movers=None, max_steps: int | None = None):
        from mjrisk.plan.planner import Planner

        self.planner = path if isinstance(path, Planner) else Planner.from_spec(path)  # or a loaded one
        if maze is not None:  # a map-conditioned policy's map (a one-map policy refuses it by name)
            self.planner.use_maze(maze, start=start, goal=goal)  # a map without S / G takes them from here
        delta = check_unit(delta, "delta", "the risk bound")
        self.delta, self.plan, self.status = delta, None, "uncertified"
        if certify is not None:  # among ``movers`` (placed on the planning map) where given
            self.plan = self.planner.plan(start=start, goal=goal, delta=delta, certify=certify, movers=movers,
                                          max_steps=max_steps)
            self.status = self.plan.status
            if self.plan.certified:
                self.delta = self.plan.conditioned_delta
        self._exact = None
        self._tracker = None
        if self.plan is not None and self.plan.certified and self.plan.sampled:
            from mjrisk.plan.closed_loop import waypoint_tracker

            self._tracker = waypoint_tracker(self.plan.positions, self.planner.vehicle)
        self.reset()

    def reset(self) -> None:
        self._remaining, self._started, self._step = float(self.delta), False, 0

    def __call__(self, env: MazeEnv, obs: np.ndarray) -> np.ndarray:
        if self._tracker is not None:
            yaw = env.vehicle.yaw
            heading, speed = (0.0, 0.0) if yaw is None else (yaw, env.vehicle.speed)
            self._step += 1
            return self._tracker(np.zeros(1, dtype=int), env.position[None], np.array([heading]),
                                 np.array([speed]), self._step - 1)[0]
        if self.planner.meta.get("budget") == "remaining":
            if self._started:
                if self._exact is None:
                    from mjrisk.risk.state import ExactRisk

                    self._exact = ExactRisk(env.maze, radius=env.scene.radius,
                                            sigma=self.planner.meta["risk_noise_std"])
                self._remaining = remaining_budget(self._remaining, self._exact.at(*env.position))
            self._started = True
        return self.planner.act(obs[None], self._remaining)[0]


POLICIES = {"random": RandomPolicy, "straight": StraightPolicy}
