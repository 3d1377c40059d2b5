"""Simple reference policies for rollouts and videos: random actions, and heading straight for the goal."""

from __future__ import annotations

import math

import numpy as np

from mjrisk.env import MazeEnv
from mjrisk.wrappers import remaining_budget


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
    """A trained policy (run directory or ``policy.pt``) acting deterministically under the bound ``delta``.

    A policy trained with ``budget = "remaining"`` sees the remaining budget, updated each step with the exact
    immediate risk of the state reached, as in :meth:`mjrisk.Planner.plan`; :meth:`reset` starts an episode.
    """

    def __init__(self, path: str, delta: float = 0.2):
        from mjrisk.planner import Planner

        prefix = "pretrained:"
        self.planner = Planner.pretrained(path[len(prefix):]) if path.startswith(prefix) else Planner.load(path)
        self.delta = delta
        self._exact = None
        self.reset()

    def reset(self) -> None:
        self._remaining, self._started = float(self.delta), False

    def __call__(self, env: MazeEnv, obs: np.ndarray) -> np.ndarray:
        if self.planner.meta.get("budget") == "remaining":
            if self._started:
                if self._exact is None:
                    from mjrisk.risk import ExactRisk

                    self._exact = ExactRisk(env.maze, radius=env.scene.radius,
                                            sigma=self.planner.meta["risk_noise_std"])
                self._remaining = remaining_budget(self._remaining, self._exact.at(*env.position))
            self._started = True
        return self.planner.act(obs[None], self._remaining)[0]


POLICIES = {"random": RandomPolicy, "straight": StraightPolicy}
