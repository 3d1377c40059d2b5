"""Planning with a trained policy: ``Planner.load(run_dir_or_policy_file)``, then ``plan`` or batched ``act``.

A plan is a rollout of the deterministic policy in the noise-free environment from a start to the goal, the
way the paper measures planning: the path, its actions, success and the wall time it took. Only the exported
policy (``policy.pt``: weights and metadata, loaded with ``torch.load(weights_only=True)``) is needed.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from mjrisk.sac import Policy
from mjrisk.trainer import POLICY_FORMAT, safe_load
from mjrisk.wrappers import remaining_budget

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"


def pretrained_names() -> list[str]:
    """Names accepted by :meth:`Planner.pretrained`."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.pt"))


@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned path."""

    positions: np.ndarray  # (T + 1, 2) from the start
    actions: np.ndarray  # (T, act_dim) in the environment's units
    risks: np.ndarray  # (T,) immediate risk of each reached state
    success: bool
    wall_time_s: float
    delta: float

    @property
    def length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))


class Planner:
    """A trained (risk-conditioned or plain) SAC policy."""

    def __init__(self, policy: Policy, meta: dict):
        self.policy = policy.eval()
        self.meta = meta
        self.env_id: str = meta["env_id"]
        self.conditioned: bool = meta["conditioned"]
        self._obs_center = torch.tensor(meta["obs_center"], dtype=torch.float32)
        self._obs_half = torch.tensor(meta["obs_half"], dtype=torch.float32)
        self._act_low = torch.tensor(meta["act_low"], dtype=torch.float32)
        self._act_high = torch.tensor(meta["act_high"], dtype=torch.float32)
        self._env: gym.Env | None = None

    @classmethod
    def load(cls, path: str | Path) -> Planner:
        """From a run directory (its ``policy.pt``) or a policy file."""
        path = Path(path)
        if path.is_dir():
            path = path / "policy.pt"
        if not path.exists():
            raise FileNotFoundError(f"no policy at {path}")
        blob = safe_load(path, POLICY_FORMAT)
        meta = json.loads(blob["meta"])
        policy = Policy(meta["obs_dim"] + (1 if meta["conditioned"] else 0), meta["act_dim"], tuple(meta["hidden"]))
        policy.load_state_dict(blob["state_dict"])
        return cls(policy, meta)

    @classmethod
    def pretrained(cls, name: str) -> Planner:
        """A policy shipped with the package, by environment name (``"OneObstacle-Point"``); see
        :func:`pretrained_names`. Each is the seed-0 run of the paper's full config for that environment;
        a name with a suffix is another shipped config's (``OneObstacle-Point-lambda100``:
        ``training/one_obstacle_lambda100.toml``, which holds low bounds that the paper's config exceeds)."""
        path = PRETRAINED_DIR / f"{name}.pt"
        if not path.is_file():
            raise KeyError(f"no pretrained policy {name!r}; shipped: {', '.join(pretrained_names()) or 'none'}")
        return cls.load(path)

    # ------------------------------------------------------------------ batched
    def network_input(self, obs: np.ndarray, delta: np.ndarray | float | None = None) -> torch.Tensor:
        """The networks' input ``(B, obs_dim [+ 1])``: observations ``(B, obs_dim)`` (the environment's, without
        Delta) normalised as in training, with the bounds ``(B,)`` appended for a risk-conditioned policy."""
        x = (torch.as_tensor(np.asarray(obs), dtype=torch.float32) - self._obs_center) / self._obs_half
        if x.ndim == 1:
            x = x[None]
        if self.conditioned:
            if delta is None:
                raise ValueError("this policy is risk-conditioned: pass delta")
            d = torch.as_tensor(np.broadcast_to(np.asarray(delta, dtype=np.float32), (x.shape[0],)).copy())
            x = torch.cat([x, d[:, None]], dim=-1)
        return x

    @torch.no_grad()
    def act(self, obs: np.ndarray, delta: np.ndarray | float | None = None) -> np.ndarray:
        """Deterministic actions ``(B, act_dim)`` for observations ``(B, obs_dim)`` (the environment's, without
        Delta) and bounds ``(B,)`` (ignored by plain SAC policies)."""
        a = self.policy.act(self.network_input(obs, delta))
        return (self._act_low + (a + 1.0) * 0.5 * (self._act_high - self._act_low)).double().numpy()

    # ------------------------------------------------------------------ one path
    def plan(self, start: tuple[float, float] | None = None, goal: tuple[float, float] | None = None,
             delta: float = 0.2, *, max_steps: int = 100) -> Plan:
        """Roll the policy out from ``start`` (default: the scene's) to ``goal`` under bound ``delta``."""
        if not (0.0 <= float(delta) <= 1.0):
            raise ValueError(f"delta must be in [0, 1], got {delta!r}")
        if self._env is None:
            self._env = gym.make(self.env_id, risk_noise_std=self.meta["risk_noise_std"]).unwrapped
        env = self._env
        options = {}
        if start is not None:
            options["start"] = start
        if goal is not None:
            options["goal"] = goal
        t0 = time.perf_counter()
        obs, info = env.reset(seed=0, options=options)
        positions, actions, risks = [env.position], [], []
        remaining = float(delta)
        success = False
        for _ in range(max_steps):
            a = self.act(obs[None], remaining)[0]
            obs, _, terminated, _, info = env.step(a)
            positions.append(env.position)
            actions.append(a)
            risks.append(info["risk"])
            if self.meta.get("budget") == "remaining":
                remaining = remaining_budget(remaining, info["risk"])
            if terminated:
                success = True
                break
        wall = time.perf_counter() - t0
        return Plan(np.array(positions), np.array(actions).reshape(len(actions), -1), np.array(risks), success,
                    wall, float(delta))
