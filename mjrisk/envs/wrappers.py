"""Risk-bound conditioning: the bound Delta joins the observation, and the running execution risk is reported."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

BUDGETS = ("fixed", "remaining")


def remaining_budget(delta, risk):
    """The bound left for the rest of a path after a state of immediate risk ``risk``: ``(delta - r) / (1 - r)``,
    clipped at 0 (0 where ``r = 1``). Works on floats and on numpy arrays alike."""
    d, r = np.asarray(delta, dtype=np.float64), np.asarray(risk, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(r >= 1.0, 0.0, np.maximum(0.0, (d - r) / (1.0 - r)))
    return float(out) if out.ndim == 0 else out


def _check_bound(name: str, value: Any) -> float:
    if isinstance(value, (bool, str, bytes)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return v


class RiskBound(gym.Wrapper):
    """Appends the risk bound Delta to the observation and tracks the execution risk of the episode.

    Delta is drawn from ``U[low, high]`` at each reset (from the environment's ``np_random``) unless
    ``reset(options={"risk_bound": d})`` fixes it. ``info["execution_risk"]`` is the running
    ``1 - prod_t (1 - r_b(s_t))`` over the states reached by the episode's steps (the start state is given,
    not chosen, and is not counted), ``info["risk_bound"]`` the episode's Delta and
    ``info["remaining_budget"]`` the remaining budget (below).

    With ``budget="fixed"`` the observed bound is the episode's Delta throughout. With
    ``budget="remaining"`` it is the remaining budget ``Delta_{t+1} = (Delta_t - r_b) / (1 - r_b)``
    (clipped at 0): the bound that the rest of the path must satisfy for the whole path to satisfy Delta,
    which makes the constraint Markov in the observation.
    """

    def __init__(self, env: gym.Env, low: float = 0.05, high: float = 0.4, budget: str = "fixed"):
        super().__init__(env)
        self.low, self.high = _check_bound("low", low), _check_bound("high", high)
        if self.low > self.high:
            raise ValueError(f"low ({low}) must not exceed high ({high})")
        if budget not in BUDGETS:
            raise ValueError(f"budget must be one of {BUDGETS}, got {budget!r}")
        self.budget = budget
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError("RiskBound needs a flat Box observation space")
        self.observation_space = gym.spaces.Box(
            np.append(space.low, np.float32(0.0)).astype(np.float32),
            np.append(space.high, np.float32(1.0)).astype(np.float32), dtype=np.float32,
        )
        self.delta = self.low
        self._remaining = self.low
        self._survival = 1.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        fixed = options.pop("risk_bound", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        if fixed is not None:
            self.delta = _check_bound("risk_bound", fixed)
        else:
            self.delta = float(self.env.unwrapped.np_random.uniform(self.low, self.high))
        self._remaining = self.delta
        self._survival = 1.0
        return self._observe(obs), self._augment(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        r = float(info["risk"])
        self._survival *= 1.0 - r
        self._remaining = remaining_budget(self._remaining, r)
        return self._observe(obs), reward, terminated, truncated, self._augment(info)

    def get_state(self) -> dict[str, Any]:
        return {"delta": self.delta, "remaining": self._remaining, "survival": self._survival}

    def set_state(self, state: dict[str, Any]) -> None:
        self.delta, self._remaining, self._survival = state["delta"], state["remaining"], state["survival"]

    @property
    def observed_bound(self) -> float:
        return self.delta if self.budget == "fixed" else self._remaining

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        return np.append(obs, np.float32(self.observed_bound)).astype(np.float32)

    def _augment(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["execution_risk"] = 1.0 - self._survival
        info["risk_bound"] = self.delta
        info["remaining_budget"] = self._remaining
        return info
