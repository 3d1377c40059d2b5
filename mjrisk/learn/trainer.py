"""The training loop: collect, update, evaluate, log, checkpoint; and exact resume.

An epoch (the paper's released protocol) is ``steps_per_epoch`` exploration steps, ``updates_per_epoch``
gradient updates and deterministic evaluation episodes from the fixed start, one per evaluation Delta.

A run directory holds ``config.toml`` (resolved), ``progress.csv`` (one row per epoch), ``policy.pt`` (the
exported policy: weights and metadata only, loadable with ``torch.load(weights_only=True)``),
``checkpoint.pt`` (the full training state, for ``--resume``) and, when tensorboard is installed, ``tb/``.
Both ``.pt`` files are written atomically: a kill at any moment leaves the previous file intact.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mjrisk._io import FolderLock, atomic_write_text, csv_cell
from mjrisk.envs.wrappers import RiskBound
from mjrisk.learn import warm_start
from mjrisk.learn.buffer import ReplayBuffer
from mjrisk.learn.checkpoints import (
    POLICY_FORMAT,
    STATE_FORMAT,
    atomic_save,
    check_regular_file,
    policy_epoch,
    safe_load,
)
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.cpu import ThreadGovernor
from mjrisk.learn.sac import RiskSAC

PROGRESS_FIELDS = ["epoch", "env_steps", "updates", "wall_time_s", "eval_return", "eval_success",
                   "eval_risk", "eval_distance", "eval_steps", "train_episodes", "train_return",
                   "loss_q", "loss_er", "loss_pi", "loss_alpha", "alpha", "q_er_mean", "lambda_mean"]
DETERMINISTIC_FIELDS = [f for f in PROGRESS_FIELDS if f != "wall_time_s"]


class TrainingError(RuntimeError):
    """Training cannot go on (a diverged loss, a missing or mismatched checkpoint)."""


# ---------------------------------------------------------------------- environments
def make_env(config: TrainConfig, *, train: bool) -> RiskBound:
    """The run's environment: for training (random starts and goals as configured, the process noise), or for
    evaluation (the map's fixed start and goal, noise-free)."""
    env = gym.make(config.env_id, **config.env_kwargs(), **config.mover_kwargs(),
                   random_start=config.random_start if train else False,
                   random_goal=config.random_goal if train else False,
                   risk_noise_std=config.risk_noise_std, risk_model=config.risk_model,
                   process_noise_std=config.process_noise_std if train else 0.0)
    return RiskBound(env, low=config.delta_low, high=config.delta_high, budget=config.budget)


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit:
    while not isinstance(env, gym.wrappers.TimeLimit):
        env = env.env
    return env


class Normalizer:
    """Maps observations (without Delta) from their Box bounds to [-1, 1], and actions from [-1, 1] to the env."""

    def __init__(self, obs_space: gym.spaces.Box, act_space: gym.spaces.Box):
        self.obs_center = (obs_space.high + obs_space.low).astype(np.float64) / 2
        self.obs_half = (obs_space.high - obs_space.low).astype(np.float64) / 2
        self.act_low = act_space.low.astype(np.float64)
        self.act_high = act_space.high.astype(np.float64)

    def obs(self, obs: np.ndarray) -> np.ndarray:
        return (np.asarray(obs, dtype=np.float64) - self.obs_center) / self.obs_half

    def action(self, a: np.ndarray) -> np.ndarray:
        return self.act_low + (np.asarray(a, dtype=np.float64) + 1.0) * 0.5 * (self.act_high - self.act_low)

    def to_meta(self) -> dict[str, list[float]]:
        return {"obs_center": self.obs_center.tolist(), "obs_half": self.obs_half.tolist(),
                "act_low": self.act_low.tolist(), "act_high": self.act_high.tolist()}


# ---------------------------------------------------------------------- progress display
class Progress:
    """A bar with ETA on a terminal; plain log lines otherwise."""

    def __init__(self, total: int, start: int = 0, stream=None):
        self.total, self.start, self.stream = total, start, stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.every = max(1, total // 20)

    def update(self, epoch: int, row: dict[str, Any]) -> None:
        done = epoch - self.start
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / max(done, 1) * (self.total - epoch)
        text = (f"epoch {epoch}/{self.total} return {row['eval_return']:.1f} success {row['eval_success']:.2f} "
                f"risk {row['eval_risk']:.3f} | {elapsed:.0f}s elapsed, ETA {eta:.0f}s")
        if self.tty:
            width = 24
            fill = int(width * epoch / self.total)
            self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {text}   ")
            if epoch == self.total:
                self.stream.write("\n")
        elif epoch % self.every == 0 or epoch == self.total or epoch == self.start + 1:
            self.stream.write(text + "\n")
        self.stream.flush()


# ---------------------------------------------------------------------- the trainer
class Trainer:
    """Trains one agent for ``config`` into ``run_dir``; ``resume=True`` continues from its checkpoint."""

    def __init__(self, config: TrainConfig, run_dir: str | Path, *, resume: bool = False, quiet: bool = False,
                 restart_unstarted: bool = False):
        self.config, self.run_dir, self.quiet = config, Path(run_dir), quiet
        self.device = _device(config.device)
        self.governor = ThreadGovernor(config.threads)
        self.governor.choose()
        self.env = make_env(config, train=True)
        self.eval_env = make_env(config, train=False)
        self.probe_env: RiskBound | None = None  # constraint = "dual" (made on first use)
        inner = self.env.unwrapped
        self.norm = Normalizer(inner.observation_space, inner.action_space)
        self.obs_dim, self.act_dim = inner.observation_space.shape[0], inner.action_space.shape[0]
        torch.manual_seed(config.seed)  # network initialisation
        self.agent = RiskSAC.from_config(config, self.obs_dim, self.act_dim).to(self.device)
        total = config.warmup_steps + config.epochs * config.steps_per_epoch
        max_episode = _time_limit(self.env)._max_episode_steps
        if config.buffer_size < max_episode:
            raise TrainingError(f"buffer_size ({config.buffer_size}) must hold an episode ({max_episode} steps)")
        self.buffer = ReplayBuffer(min(config.buffer_size, total), self.obs_dim, self.act_dim, self.device)
        self.torch_gen = torch.Generator(self.device).manual_seed(config.seed)
        self.np_rng = np.random.default_rng(config.seed)
        self.epoch = 0
        self.env_steps = 0
        self.updates = 0
        self.wall_time = 0.0
        self.train_returns: list[float] = []
        self._episode: dict[str, Any] = {}
        self._last_losses = "none yet"
        if resume and not (self.run_dir / "checkpoint.pt").exists():
            raise TrainingError(f"cannot resume {self.run_dir}: it holds no training state (checkpoint.pt)")
        if config.init_from and not resume:  # before the lock: a source that does not fit leaves no folder behind
            source = warm_start.load(self.agent, config, self.run_dir)
            if not quiet:
                print(f"starting from the networks of {source['path']} (epoch {source['epoch']}, sha256 "
                      f"{source['sha256'][:12]})", file=sys.stderr)
        self._lock: FolderLock | None = FolderLock(self.run_dir)  # one writer per run folder
        try:
            _remove_stale_temporaries(self.run_dir)
            if restart_unstarted and not resume and not (self.run_dir / "checkpoint.pt").exists():
                _clear_unstarted(self.run_dir)  # under the lock: no live writer owns these files
            if resume:
                self._load_checkpoint()
            else:
                self._start_run_dir()
                self._begin_episode(self.env.reset(seed=config.seed)[0])
        except BaseException:  # a full disk, a damaged checkpoint, Ctrl-C: the folder is left without our lock
            self._lock.release()
            self._lock = None
            raise

    # ------------------------------------------------------------------ run directory
    def _start_run_dir(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if holds_run(self.run_dir):
            raise TrainingError(f"{self.run_dir} already holds a run; use --resume or another --out")
        atomic_write_text(self.config.to_toml(), self.run_dir / "config.toml")
        with open(self.run_dir / "progress.csv", "w", newline="") as f:
            csv.DictWriter(f, PROGRESS_FIELDS).writeheader()

    # ------------------------------------------------------------------ collection
    def _begin_episode(self, obs: np.ndarray) -> None:
        self._episode = {"obs": self.norm.obs(obs[:-1]).tolist(), "delta": float(obs[-1]), "ret": 0.0,
                         "indices": [], "risks": []}

    def _policy_action(self) -> np.ndarray:
        if self.env_steps < self.config.warmup_steps:
            return self.np_rng.uniform(-1.0, 1.0, self.act_dim)
        with torch.no_grad():
            x = self.agent.policy_input(
                torch.tensor([self._episode["obs"]], dtype=torch.float32, device=self.device),
                torch.tensor([self._episode["delta"]], dtype=torch.float32, device=self.device))
            a, _ = self.agent.policy.sample(x, self.torch_gen)
        a = a[0].double().cpu().numpy()
        if not np.all(np.isfinite(a)):
            raise TrainingError(
                f"the policy's action became {a.tolist()} at env step {self.env_steps} (epoch {self.epoch + 1}): "
                f"its weights diverged (last losses: {self._last_losses}); training stopped. "
                f"{self._kept_checkpoint()}; lower the learning rates.")
        return a

    def _collect(self, steps: int) -> None:
        ep = self._episode
        for _ in range(steps):
            a = self._policy_action()
            obs, reward, terminated, truncated, info = self.env.step(self.norm.action(a))
            if not (math.isfinite(info["risk"]) and math.isfinite(reward)):  # named here, not as a loss later
                raise TrainingError(
                    f"the environment returned risk {info['risk']} and reward {reward} at env step "
                    f"{self.env_steps} (epoch {self.epoch + 1}); training stopped: check the environment's risk "
                    "model and its noise (risk_noise_std)")
            next_obs = self.norm.obs(obs[:-1]).tolist()
            next_delta = float(obs[-1])
            row = [*ep["obs"], *a.tolist(), reward, *next_obs, float(terminated), ep["delta"], next_delta,
                   info["risk"], 0.0, 0.0]
            ep["indices"].append(self.buffer.add(torch.tensor(row, dtype=torch.float32, device=self.device)))
            ep["risks"].append(info["risk"])
            ep["ret"] += reward
            ep["obs"], ep["delta"] = next_obs, next_delta
            self.env_steps += 1
            if terminated or truncated:
                self._finish_episode()
                self._begin_episode(self.env.reset()[0])
                ep = self._episode

    def _finish_episode(self) -> None:
        ep = self._episode
        # Risk-to-go from each transition's s' on, backward over the finished episode (time-outs included).
        to_go, values = 0.0, []
        for r in reversed(ep["risks"]):
            to_go = r + (1.0 - r) * to_go
            values.append(to_go)
        values.reverse()
        if values:  # an episode is shorter than the buffer, so all its rows are still stored
            self.buffer.set_risk_to_go(ep["indices"], values)
        self.train_returns.append(ep["ret"])

    def _dual_step(self) -> None:
        """``constraint = "dual"``: probe episodes from the fixed start (the deterministic policy, the training
        noise), ``dual_probes`` a stratum of the training range at a bound drawn in it, then the multipliers'
        ascent on each stratum's mean measure (``dual_measure``: the execution risk or the first-touch sum).
        Random bounds, not the knots: no bound is probed more than its neighbours, the evaluation's included.
        Probes stay out of the buffer, and their bounds and noise are drawn from (seed, epoch), so a resumed run
        repeats them."""
        dual = self.agent.dual
        if dual is None:
            return
        if self.probe_env is None:
            self.probe_env = make_env(self.config.replace(random_start=False), train=True)
        c = self.config
        rng = np.random.default_rng([c.seed, self.epoch])
        n, k = dual.knots.numel(), c.dual_probes
        bounds = c.delta_low + (c.delta_high - c.delta_low) * (np.arange(n) + rng.uniform(size=n)) / n
        seeds = rng.integers(2**32, size=n * k).reshape(n, k)  # k = 1 draws what it always did
        key = "eval_first_touch" if c.dual_measure == "first_touch" else "eval_risk"
        risks = [float(np.mean([evaluate_episode(self.agent, self.norm, self.probe_env, float(d), seed=int(s))[key]
                                for s in row]))
                 for d, row in zip(bounds, seeds)]
        dual.ascend(bounds.tolist(), risks)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict[str, float]:
        deltas = self.config.eval_deltas if self.config.conditioned else self.config.eval_deltas[:1]
        rows = [evaluate_episode(self.agent, self.norm, self.eval_env, d, seed=self.config.seed) for d in deltas]
        return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}

    # ------------------------------------------------------------------ the loop
    def train(self, stop_after: int | None = None, on_epoch: Callable[[dict[str, Any]], None] | None = None) -> Path:
        """Train to ``config.epochs`` (or only until epoch ``stop_after``); returns the run directory.
        ``on_epoch(row)`` is called with each epoch's ``progress.csv`` row once it is written (and, on a
        checkpoint epoch, checkpointed): a sweep reports it to its scheduler."""
        if self._lock is None:
            self._lock = FolderLock(self.run_dir)
        try:
            return self._train(stop_after, on_epoch)
        finally:
            self._lock.release()  # the folder is free for the next writer (a resume) once training returns
            self._lock = None

    def _train(self, stop_after: int | None, on_epoch) -> Path:
        c = self.config
        last = c.epochs if stop_after is None else min(stop_after, c.epochs)
        progress = None if self.quiet else Progress(c.epochs, start=self.epoch)
        writer = _tensorboard(self.run_dir, purge_step=self.epoch + 1 if self.epoch else None)
        while self.epoch < last:
            t0 = time.perf_counter()
            self.governor.choose()  # results do not depend on the count (mjrisk.learn.cpu)
            self.train_returns = []
            if self.env_steps == 0 and c.warmup_steps > 0:
                self._collect(c.warmup_steps)
            self._collect(c.steps_per_epoch)
            self._dual_step()
            stats = self._update(c.updates_per_epoch)
            if c.policy_average:
                self.agent.average_policy(max(1.0 / c.policy_average, 1.0 / (self.epoch + 1)))
            # Divergence is named before the evaluation would trip over the policy's non-finite actions.
            bad = [k for k in ("loss_q", "loss_er", "loss_pi", "loss_alpha", "alpha")
                   if c.updates_per_epoch and not math.isfinite(stats[k])]
            if bad:
                raise TrainingError(
                    f"{bad[0]} became {stats[bad[0]]} at epoch {self.epoch + 1}; training stopped. "
                    f"{self._kept_checkpoint()}; lower the learning rates or check the environment's rewards.")
            self._last_losses = ", ".join(f"{k} {stats[k]:.4g}" for k in ("loss_q", "loss_er", "loss_pi"))
            row = {"epoch": self.epoch + 1, "env_steps": self.env_steps, "updates": self.updates}
            row.update(self.evaluate())
            row["train_episodes"] = len(self.train_returns)
            row["train_return"] = float(np.mean(self.train_returns)) if self.train_returns else float("nan")
            row.update(stats)
            self.epoch += 1
            self.wall_time += time.perf_counter() - t0
            row["wall_time_s"] = self.wall_time
            self._append_progress(row)
            if writer is not None:
                for key, value in row.items():
                    if key != "epoch":
                        writer.add_scalar(key, value, self.epoch)
            if self.epoch % c.checkpoint_every == 0 or self.epoch == c.epochs:
                self.save_checkpoint()
            if progress is not None:
                progress.update(self.epoch, row)
            if on_epoch is not None:
                on_epoch(row)
        if writer is not None:
            writer.close()
        if self.epoch == c.epochs and policy_epoch(self.run_dir) != c.epochs:
            atomic_save(self.export_policy(), self.run_dir / "policy.pt")  # killed between the two saves
        return self.run_dir

    def _update(self, n: int) -> dict[str, float]:
        keys = ("loss_q", "loss_er", "loss_pi", "loss_alpha", "alpha", "q_er_mean", "lambda_mean")
        if self.buffer.size == 0 or n == 0:  # batches are drawn with replacement, so any filled buffer will do
            return {k: float("nan") for k in keys} | {"alpha": float(self.agent.log_alpha.detach().exp())}
        totals = None
        for _ in range(n):
            out = self.agent.update(self.buffer.sample(self.config.batch_size, self.torch_gen), self.torch_gen)
            totals = out if totals is None else {k: totals[k] + out[k] for k in keys}
            self.updates += 1
        means = torch.stack([totals[k] for k in keys]) / n  # one synchronisation per epoch
        return dict(zip(keys, means.tolist()))

    def _append_progress(self, row: dict[str, Any]) -> None:
        with open(self.run_dir / "progress.csv", "a", newline="") as f:
            csv.DictWriter(f, PROGRESS_FIELDS).writerow({k: csv_cell(row[k]) for k in PROGRESS_FIELDS})

    # ------------------------------------------------------------------ checkpoints
    def _kept_checkpoint(self) -> str:
        path = self.run_dir / "checkpoint.pt"
        if path.exists():
            return f"The last good checkpoint ({path}, epoch {policy_epoch(self.run_dir)}) is kept"
        return "No checkpoint was written yet (the same command starts the run again)"

    def export_policy(self) -> dict[str, Any]:
        meta = {"env_id": self.config.env_id, "risk_noise_std": self.config.risk_noise_std,
                "conditioned": self.config.conditioned, "budget": self.config.budget,
                "hidden": list(self.config.hidden), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "algo": self.config.algo, "epoch": self.epoch, "risk_model": self.config.risk_model,
                "constraint": self.config.constraint,
                "delta_range": [self.config.delta_low, self.config.delta_high], **self.norm.to_meta(),
                **self.config.env_kwargs()}
        if self.config.movers:  # what it saw in training (a plan's movers are the scene's: Planner.plan(movers=))
            meta.update(trained_movers=[dict(t) for t in self.config.movers],
                        tracked_movers=self.config.tracked_movers)
        if self.config.map_conditioned and not self.config.maze_map:  # maps drawn per episode: any map, any goal
            meta["random_goal"] = True
        else:
            meta.update(random_goal=self.config.random_goal, trained_goal=list(self.eval_env.unwrapped.maze.goal))
        weights = {k: v.cpu() for k, v in self.agent.exported_policy.state_dict().items()}  # loadable anywhere
        return {"format": POLICY_FORMAT, "state_dict": weights, "meta": json.dumps(meta)}

    def save_checkpoint(self) -> None:
        env_state = {"maze": self.env.unwrapped.get_state(), "bound": self.env.get_state(),
                     "elapsed": _time_limit(self.env)._elapsed_steps, "episode": self._episode}
        state = {
            "format": STATE_FORMAT, "config": self.config.to_toml(), "epoch": self.epoch,
            "env_steps": self.env_steps, "updates": self.updates, "wall_time": self.wall_time,
            "agent": self.agent.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in self.agent.optimizers().items()},
            "buffer": self.buffer.state_dict(), "torch_rng": self.torch_gen.get_state(),
            "numpy_rng": json.dumps(self.np_rng.bit_generator.state), "env": json.dumps(env_state),
        }
        # The checkpoint first: a policy.pt of epoch N then implies a checkpoint of epoch N (reuse reads its epoch).
        atomic_save(state, self.run_dir / "checkpoint.pt")
        atomic_save(self.export_policy(), self.run_dir / "policy.pt")

    def _load_checkpoint(self) -> None:
        path = self.run_dir / "checkpoint.pt"  # its existence is checked before the folder is locked
        state = safe_load(path, STATE_FORMAT)
        saved = TrainConfig.from_toml(state["config"], source=f"{path} (its config)")
        c = self.config
        if not saved.replace(epochs=c.epochs).same_run(c):  # the epoch count alone may differ
            raise TrainingError(f"cannot resume {self.run_dir}: its checkpoint was made with another config")
        if c.epochs < saved.epochs:
            raise TrainingError(f"cannot resume {self.run_dir} with {c.epochs} epochs: it was configured for "
                                f"{saved.epochs}, and a run is extended, never shortened")
        extended = c.epochs > saved.epochs
        epoch, env_steps = state["epoch"], state["env_steps"]
        if not (isinstance(epoch, int) and 0 <= epoch <= c.epochs and isinstance(env_steps, int)
                and env_steps == (c.warmup_steps if epoch > 0 else 0) + epoch * c.steps_per_epoch):
            raise TrainingError(f"cannot resume {self.run_dir}: its checkpoint's counters are inconsistent with "
                                f"its config (epoch={epoch!r}, env_steps={env_steps!r}, {c.epochs} epochs)")
        self.agent.load_state_dict(state["agent"])
        for key, opt in self.agent.optimizers().items():
            opt.load_state_dict(state["optimizers"][key])
        try:  # every environment step added one row, so env_steps counts the rows the buffer was given
            self.buffer.load_state_dict(state["buffer"], rows_added=env_steps)
        except ValueError as err:
            raise TrainingError(f"cannot resume {self.run_dir}: {err}") from None
        self.torch_gen.set_state(state["torch_rng"])
        self.np_rng.bit_generator.state = json.loads(state["numpy_rng"])
        self.epoch, self.env_steps = int(state["epoch"]), int(state["env_steps"])
        self.updates, self.wall_time = int(state["updates"]), float(state["wall_time"])
        if extended:  # the folder now describes the longer run; its checkpoints say so from the next one on
            atomic_write_text(c.to_toml(), self.run_dir / "config.toml")
        env_state = json.loads(state["env"])
        self.env.reset(seed=self.config.seed)
        self.env.unwrapped.set_state(env_state["maze"])
        self.env.set_state(env_state["bound"])
        _time_limit(self.env)._elapsed_steps = env_state["elapsed"]
        self._episode = env_state["episode"]
        reconcile_progress(self.run_dir / "progress.csv", self.epoch)


def evaluate_episode(agent: RiskSAC, norm: Normalizer, env: RiskBound, delta: float, *, seed: int,
                     start: tuple[float, float] | None = None) -> dict[str, float]:
    """One deterministic episode at bound ``delta`` from the fixed start (or ``start``).

    Besides its return, success, execution risk, path length and steps, it reports ``eval_touched`` (1 if a step
    touched a wall, ``info["collision"]``, else 0) and ``eval_first_touch``: the sum
    of its steps' risks ``r_t`` up to and including the first step that touched a wall (``info["collision"]``).
    With the swept risk model and the executed noise equal to the risk's, ``r_t`` is the probability that step
    ``t`` touches, given where it starts, so the sum's expectation is the probability that the episode touches at
    all (the probability that the first touch is at ``t`` is the expectation of ``r_t`` while nothing has touched
    yet). That is the closed-loop risk, estimated with less noise than the touch itself. The execution risk
    ``1 - prod(1 - r_t)`` overestimates it where an episode goes on at a wall."""
    options: dict[str, Any] = {"risk_bound": delta}
    if start is not None:
        options["start"] = start
    obs, info = env.reset(seed=seed, options=options)
    ret, steps, done = 0.0, 0, False
    first_touch, touched = 0.0, False
    device = agent.log_alpha.device
    while not done:
        with torch.no_grad():
            x = agent.policy_input(torch.tensor(norm.obs(obs[:-1])[None], dtype=torch.float32, device=device),
                                   torch.tensor([float(obs[-1])], dtype=torch.float32, device=device))
            a = agent.policy.act(x)[0].double().cpu().numpy()
        obs, reward, terminated, truncated, info = env.step(norm.action(a))
        ret += reward
        steps += 1
        done = terminated or truncated
        if not touched:
            first_touch += float(info["risk"])
            touched = bool(info["collision"])
    return {"eval_return": ret, "eval_success": float(info["is_success"]), "eval_risk": info["execution_risk"],
            "eval_distance": info["path_length"], "eval_steps": float(steps), "eval_first_touch": first_touch,
            "eval_touched": float(touched)}


#: progress.csv is read whole at resume; 1,000 epochs take about 400 KB, so this bounds a file that is not one.
MAX_PROGRESS_BYTES = 64 * 1024 * 1024


def reconcile_progress(path: Path, epoch: int) -> None:
    """Make ``path`` (a run's ``progress.csv``) hold exactly the rows of epochs ``1..epoch``, the checkpoint's:
    rows after it (a run killed between checkpoints, a torn last row) are dropped, to be redone. Anything else
    is refused with a [`TrainingError`][] naming the file and line, and the file is left as it is: a header
    that is not a progress.csv's, a row of epochs 1..epoch missing, out of order or malformed (continuing would
    lose rows or keep wrong ones)."""
    check_regular_file(path)
    size = path.stat().st_size
    if size > MAX_PROGRESS_BYTES:
        raise TrainingError(f"cannot resume: {path} is {size:,} bytes, more than a progress.csv holds "
                            f"({MAX_PROGRESS_BYTES:,} at most)")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise TrainingError(f"cannot resume: {path} is not UTF-8 text ({err.reason} at byte {err.start})") from None
    lines = text.splitlines(keepends=True)
    if not lines or next(csv.reader(lines[:1])) != PROGRESS_FIELDS:
        raise TrainingError(f"cannot resume: {path} does not begin with a progress.csv header "
                            f"({','.join(PROGRESS_FIELDS[:3])},...); restore the file or train into a new folder")
    kept = []
    for number, line in enumerate(lines[1:epoch + 1], start=2):
        cells = next(csv.reader([line]), [])
        whole = line.endswith("\n") and len(cells) == len(PROGRESS_FIELDS)
        if not (whole and cells[0] == str(len(kept) + 1) and cells[1].isdigit()):
            raise TrainingError(
                f"cannot resume: {path}, line {number}, is not epoch {len(kept) + 1}'s row ({line[:60].strip()!r}); "
                f"the checkpoint is at epoch {epoch}, so rows 1 to {epoch} must be there: restore the file, or "
                "train into a new folder")
        kept.append(line)
    if len(kept) < epoch:
        raise TrainingError(f"cannot resume: {path} holds the rows of epochs 1 to {len(kept)}, the checkpoint is at "
                            f"epoch {epoch}: the rows of the epochs after {len(kept)} would be lost; restore the "
                            "file, or train into a new folder")
    if len(lines) != epoch + 1:  # rows after the checkpoint: redone
        atomic_write_text("".join(lines[:1] + kept), path)


def describe_folder(run_dir: Path, config: TrainConfig) -> str:
    """What ``run_dir`` holds for a run of ``config``: ``"new"`` (no run), ``"resume"`` (a checkpoint of the same
    run, whose epoch count may grow), ``"restart"`` (the same run stopped before its first checkpoint). A run of
    another config is a [`TrainingError`][] naming the keys that differ."""
    if not holds_run(run_dir):
        return "new"
    saved_path = run_dir / "config.toml"
    if saved_path.exists():
        check_regular_file(saved_path)
        saved = TrainConfig.load(saved_path)
        if not saved.replace(epochs=config.epochs).same_run(config):
            differ = [f.name for f in dataclasses.fields(TrainConfig)
                      if f.name not in ("epochs", "threads") and getattr(saved, f.name) != getattr(config, f.name)]
            raise TrainingError(f"{run_dir} holds a run of another config (it differs in "
                                f"{', '.join(sorted(differ))}); train into another --out, or resume it with "
                                f"--resume {run_dir}")
    return "resume" if (run_dir / "checkpoint.pt").exists() else "restart"


def open_run(config: TrainConfig, run_dir: str | Path, *, quiet: bool = False) -> Trainer:
    """A [`Trainer`][] for ``config`` in ``run_dir``, whatever the folder holds of it ([`describe_folder`][]):
    a new run, the run resumed from its checkpoint (extended where ``config`` has more epochs), or the run
    started again where it stopped before its first checkpoint. What ``mjrisk train`` runs: the same command
    after a kill, a full disk or a diverged first epoch goes on."""
    run_dir = Path(run_dir)
    what = describe_folder(run_dir, config)
    if not quiet and what != "new":
        print(f"{run_dir}: " + ("resuming the run from its checkpoint" if what == "resume" else
                                "the run stopped before its first checkpoint; starting it again"), file=sys.stderr)
    if what == "resume":
        return Trainer(config, run_dir, resume=True, quiet=quiet)
    return Trainer(config, run_dir, quiet=quiet, restart_unstarted=what == "restart")


def holds_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a run already (a new one may not start there)."""
    return (run_dir / "checkpoint.pt").exists() or (run_dir / "progress.csv").exists()


def _device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise TrainingError(f"device = {name!r}, but this torch ({torch.__version__}) sees no CUDA device; "
                            "train with device = 'cpu'")
    return torch.device(name)


def _remove_stale_temporaries(run_dir: Path) -> None:
    """Temporary files of atomic writes that a killed process left behind (``.checkpoint.*.pt``, ...); called
    with the folder's lock held, so no other writer owns them."""
    for name in ("checkpoint.pt", "policy.pt", "progress.csv", "config.toml"):
        stem, suffix = name.rsplit(".", 1)
        for tmp in run_dir.glob(f".{stem}.*.{suffix}"):
            if tmp.is_file():
                tmp.unlink()


def _clear_unstarted(run_dir: Path) -> None:
    """A run killed before its first checkpoint left its ``config.toml`` and ``progress.csv`` and nothing to
    resume from: it starts again. Only those two regular files are removed (``tb/`` keeps the killed attempt's
    events), never anything else; called with the folder's lock held."""
    for name in ("progress.csv", "config.toml"):
        path = run_dir / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise TrainingError(f"{path} is not a regular file written by a run; not touching it")
        if path.is_file():
            path.unlink()


def _tensorboard(run_dir: Path, purge_step: int | None = None):
    """The run's TensorBoard writer (``run_dir/tb``), or ``None`` without tensorboard. ``purge_step``: a resumed
    run's first epoch; TensorBoard hides the events a killed run wrote from that epoch on (it was killed after
    its last checkpoint), so the resumed epochs are not shown twice."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard not installed: CSV only
        return None
    return SummaryWriter(str(run_dir / "tb"), purge_step=purge_step)
