"""Planning with a trained policy: ``Planner.load(run_dir_or_policy_file)``, then ``plan`` or batched ``act``.

A plan is a rollout of the deterministic policy in the noise-free environment from a start to the goal, the
way the paper measures planning: the path, its actions, success and the wall time it took. By default a plan
is *certified* ([`mjrisk.plan.certify`][]): its risk is checked against the bound, and where the plan drawn for
Delta exceeds it, the planner conditions the policy on a lower bound Delta' until the plan passes, or says
that no plan does. Only the exported policy (``policy.pt``: weights and metadata, loaded with
``torch.load(weights_only=True)``, [`mjrisk.learn.checkpoints`][]) is needed.

A ``"state"`` certificate also looks beyond the policy's mean: it samples ``samples`` plans from the policy's
own action distribution (conditioned on bounds spread over ``[0, Delta]``; in the same batch, the mean's plans
for bounds above Delta where the plan for Delta passed; all at once with the vehicles' kinematics,
[`mjrisk.plan.closed_loop.simulate`][]), and returns the shortest plan that keeps the bound, its
states re-checked in the environment itself. One forward pass per step serves every sample, and a sample finds
certified plans where the mean's plan for Delta' = 0 is still over the bound.

A map-conditioned policy (trained on ``mjrisk/RandomMaze-*-v0``) plans on any map: ``plan(maze=...)``, with the same
certificates, checked on that map.

Executing a plan: a ``"state"`` certificate is about the plan's states: replay ``plan.actions`` open loop, or
track ``plan.positions``. A ``"closed_loop"`` certificate is about the policy conditioned on
``plan.conditioned_delta`` (not the Delta asked for) in the loop: ``planner.act(obs, plan.conditioned_delta)``
(a remaining-budget policy: [`mjrisk.plan.policies.TrainedPolicy`][] with that bound). [`Planner.executor`][]
gives the controller that executes a plan the way its certificate speaks of, for
[`mjrisk.plan.closed_loop.closed_loop_risk`][].
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from mjrisk._io import check_unit
from mjrisk.envs.wrappers import remaining_budget
from mjrisk.learn.checkpoints import ENV_KEYS, CheckpointError, read_policy
from mjrisk.learn.sac import Policy
from mjrisk.limits import MAX_EVALS, MAX_PLAN_SAMPLES, MAX_ROLLOUTS, MAX_SAMPLE_BATCHES, MAX_STEPS
from mjrisk.plan.certify import (
    CERTIFIED,
    DEFAULT_ALPHA,
    DEFAULT_MAX_EVALS,
    MEASURES,
    NOT_CERTIFIED,
    UNCERTIFIED,
    Trial,
    clopper_pearson_upper,
    decided_count,
    retest_stage,
    rollout_stages,
    search_conditioning,
    search_tries,
)
from mjrisk.plan.paths import distance_to_goal, distances_to_goal
from mjrisk.plan.routes import planning_horizon
from mjrisk.risk.state import execution_risk, execution_risks
from mjrisk.sim.maze import Maze, MazeError, as_maze, as_point

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
#: The largest weight magnitude a policy file may hold (trained networks here stay under 100).
MAX_WEIGHT = 1e6
#: Closed-loop executions per certification try, by default, and at most (when the first test is close).
DEFAULT_ROLLOUTS = 500
DEFAULT_MAX_ROLLOUTS = 16000
# The search bisects the conditioning bound to delta / this, not finer (see search_conditioning): 500 noisy
# executions cannot tell closer bounds apart, and a state certificate's batch of sampled plans (spread over
# [0, delta]) returned the same plans with it as with bisections to the end of the tries, on 72 of 72 (run,
# delta) pairs of the reproduction's runs (training/README.md).
SEARCH_RESOLUTION = 16
#: Plans sampled from the policy's distribution for a ``"state"`` certificate, by default.
DEFAULT_SAMPLES = 128
#: Bounds above Delta whose mean plans a ``"state"`` certificate draws in its batch, spaced from Delta to the
#: ceiling as the squares of ``linspace(0, 1)``: denser near Delta, where plans that still pass lie.
MEAN_LEVELS_ABOVE = 16
#: Conditioning bounds the samples are spread over: ``linspace(0, Delta, SAMPLE_LEVELS)``.
SAMPLE_LEVELS = 4
#: Batches a ``"state"`` certificate draws in all, by default, while none of its plans passes: a plan that is
#: hard to find costs more tries, one that is easy costs none (the first batch's plan is returned).
DEFAULT_SAMPLE_BATCHES = 4
#: The format tag of a plan saved as JSON ([`Plan.save`][]).
PLAN_FORMAT = "mjrisk-plan-v1"
#: The seed of the map a map-conditioned planner plans on until it is given one ([`Planner.maze`][]).
DRAWN_MAP_SEED = 0


def pretrained_names() -> list[str]:
    """Names accepted by [`Planner.pretrained`][]."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.pt"))


@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned path, with the risk it was checked for (see [`mjrisk.plan.certify`][])."""

    positions: np.ndarray  # (T + 1, 2) from the start
    actions: np.ndarray  # (T, act_dim) in the environment's units
    risks: np.ndarray  # (T,) exact immediate risk of each reached state
    success: bool  # the plan reaches the goal circle (it may touch a wall: the certificate's trial says whether)
    wall_time_s: float  # the whole planning call, certification included
    delta: float  # the bound asked for
    goal: tuple[float, float] = (0.0, 0.0)
    goal_radius: float = 0.0
    measure: str = "state"  # the risk measure of ``risk``: "state" (paper-way) or "closed_loop" (swept)
    risk: float = float("nan")  # under ``measure``: exact execution risk, or the closed-loop touch fraction
    risk_upper: float = float("nan")  # what was tested against delta: ``risk`` (state) or its upper bound
    conditioned_delta: float = float("nan")  # the bound the policy was conditioned on to draw this plan
    status: str = UNCERTIFIED  # "certified", "no certified plan" or "uncertified" (certify=None)
    trials: tuple[Trial, ...] = ()  # the certification search's tries, in order
    monotone: bool = True  # whether the tried risks never fell as the conditioning bound grew
    sampled: bool = False  # found by the batched search (a sample, or the mean above Delta): track its path
    reason: str = ""  # why no plan is certified (and a goal the policy was not trained for); "" otherwise
    # ``risk`` is from a closed-loop test stopped once its touches decided it (Trial.stopped): a lower bound on
    # what all its executions would have shown, not an estimate of the risk
    risk_stopped: bool = False
    maze: Maze | None = None  # the map it was planned (and certified) on
    movers: object = None  # the movers it was planned among (a placed mjrisk.sim.movers.Movers), or None

    def __str__(self) -> str:
        why = f" ({self.reason})" if self.reason else ""
        risk = (f"{self.measure} risk at least {self.risk:.4f} (its test stopped once the touches decided it)"
                if self.risk_stopped else f"{self.measure} risk {self.risk:.4f}")
        return (f"{self.status}{why}: Delta {self.delta:g}, {risk}, distance {self.distance:.3f}, reached the goal: "
                f"{self.success}")

    def to_dict(self) -> dict:
        """The plan as plain data (`PLAN_FORMAT`): its path, actions, certificate and the map it was planned
        on, as [`save`][] writes it. Numbers never measured (NaN) are ``None``."""
        return {"format": PLAN_FORMAT, "status": self.status, "delta": self.delta, "measure": self.measure,
                "risk": self.risk, "risk_upper": self.risk_upper, "risk_stopped": self.risk_stopped,
                "state_risk": self.state_risk, "conditioned_delta": self.conditioned_delta, "reason": self.reason,
                "success": self.success, "sampled": self.sampled, "distance": self.distance,
                "wall_time_s": self.wall_time_s, "goal": list(self.goal), "goal_radius": self.goal_radius,
                "positions": self.positions.tolist(), "actions": self.actions.tolist(), "risks": self.risks.tolist(),
                "trials": [dataclasses.asdict(t) for t in self.trials],
                "maze": None if self.maze is None else self.maze.to_dict(),
                "movers": None if self.movers is None else _movers_record(self.movers)}

    def save(self, path) -> None:
        """Write [`to_dict`][] to ``path`` as strict JSON, atomically (the previous file stays on a failure).
        The map comes back with ``Maze.from_ascii(d["maze"]["map"], start=..., goal=...)``."""
        from mjrisk._io import write_json

        write_json(self.to_dict(), path)

    @property
    def certified(self) -> bool:
        """Whether the plan passed its risk test against ``delta``."""
        return self.status == CERTIFIED

    @property
    def state_risk(self) -> float:
        """The path's exact paper-way execution risk ``1 - prod(1 - r_b)`` over its states."""
        return execution_risk(self.risks)

    @property
    def length(self) -> float:
        """The whole path's length."""
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))

    @property
    def distance(self) -> float:
        """The distance travelled until the path enters the goal region (`mjrisk.plan.paths`)."""
        return distance_to_goal(self.positions, self.goal, self.goal_radius)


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
        self._movers = None  # the scene's movers plans are made among (use_movers), or None

    def __repr__(self) -> str:
        m = self.meta
        return (f"Planner({self.env_id!r}, algo={m['algo']!r}, conditioned={self.conditioned}, "
                f"budget={m['budget']!r}, risk_model={m.get('risk_model', 'state')!r}, "
                f"constraint={m.get('constraint', 'penalty')!r}, delta_range={self.delta_range}, epoch={m['epoch']})")

    @property
    def vehicle(self) -> str:
        """The environment's vehicle: ``"point"`` or ``"dubins"``."""
        return self._planning_env().vehicle.name

    @property
    def env_kwargs(self) -> dict:
        """The keywords beside `env_id` that make the policy's environment: the map of a ``Maze-*`` run
        (its file carries it), with the risk noise it was trained at."""
        data = {k: self.meta[k] for k in ENV_KEYS if k in self.meta}
        return {**data, "risk_noise_std": self.meta["risk_noise_std"]}

    def make_env(self, **kwargs) -> gym.Env:
        """A new environment of the policy's (``gym.make``; ``kwargs`` such as ``render_mode`` go to it). A
        map-conditioned policy's environment keeps the map plans are made on ([`maze`][]) for every episode,
        so what is planned and what is scored or rendered is one map; ``maze=`` gives another."""
        if self.map_conditioned and "maze" not in kwargs:
            kwargs["maze"] = self.maze
        return self._new_env(**kwargs)

    def _new_env(self, **kwargs) -> gym.Env:
        if self.tracked_movers or "movers" in kwargs:  # its observation's tracker slots: as it was trained
            kwargs.setdefault("tracked_movers", self.tracked_movers)
        own = self.env_kwargs
        if "maze" in kwargs:  # one map for every episode: what the file says of its map or of the maps drawn goes
            own = {k: v for k, v in own.items() if k not in ENV_KEYS}
        return gym.make(self.env_id, **{**own, **kwargs})

    @property
    def tracked_movers(self) -> int:
        """The movers its observation's tracker reports (trained among movers), 0 for a policy that sees movers
        through its rays alone."""
        return int(self.meta.get("tracked_movers", 0))

    @property
    def map_conditioned(self) -> bool:
        """Whether the policy plans on any map (trained on maps drawn per episode, seen through its sensors)."""
        from mjrisk.envs.registration import draws_maps

        return draws_maps(self.env_id)

    @property
    def maze(self):
        """The map plans are made on: the policy's own, or the last one given to [`use_maze`][]. A
        map-conditioned policy whose file carries no map (trained on maps drawn per episode) plans, until it is
        given one, on the map its environment draws with seed `DRAWN_MAP_SEED` (its name says so)."""
        return self._planning_env().maze

    def use_maze(self, maze, *, start=None, goal=None) -> None:
        """Plan on ``maze`` from now on (a [`Maze`][mjrisk.sim.maze.Maze], or ASCII text with ``start`` / ``goal``
        where it has no ``S`` / ``G``; map-conditioned policies only).
        A map outside the sizes the policy was trained on gets a warning: its perception is local, so it may plan
        there, and the certificate decides whether it did."""
        if not self.map_conditioned:
            raise ValueError(f"maze=: this policy was trained on one map ({self.env_id}); planning on another needs "
                             "a map-conditioned policy (trained on mjrisk/RandomMaze-*-v0, such as "
                             "Planner.pretrained('RandomMaze-Point'))")
        env = self._planning_env()
        maze = as_maze(maze, "maze", start=start, goal=goal)
        if maze is not env.maze:
            env.set_maze(maze)
        lo, hi = self.meta.get("maze_size", (None, None))
        if lo is not None and not all(lo <= side <= hi for side in maze.shape):
            warnings.warn(f"maze {maze.name!r} is {maze.shape[0]} x {maze.shape[1]} cells, outside the sides "
                          f"{lo} to {hi} this policy was trained on", stacklevel=3)

    def _check_route(self, start, goal) -> None:
        """A map-conditioned plan needs a route for the vehicle from ``start`` to ``goal`` (default: the map's)."""
        m = self.maze
        radius = self._planning_env().scene.radius
        start = m.start if start is None else as_point(start, "start")
        goal = m.goal if goal is None else as_point(goal, "goal")
        m.check_point(start, what="start", radius=radius)
        m.check_point(goal, what="goal")
        if m.region_of(start) != m.region_of(goal):
            raise MazeError(f"maze {m.name!r}: no route for the vehicle from the start ({start[0]:g}, {start[1]:g}) "
                            f"to the goal ({goal[0]:g}, {goal[1]:g}): walls separate them")

    @property
    def random_goal(self) -> bool:
        """Whether the policy was trained for any goal on its map (``random_goal``), not only the map's."""
        return bool(self.meta.get("random_goal", False))

    def goal_note(self, goal) -> str:
        """A note where ``goal`` is not the goal a fixed-goal policy was trained for ("" otherwise)."""
        trained = self.meta.get("trained_goal")
        if goal is None or self.random_goal:
            return ""
        trained = tuple(self._planning_env().maze.goal) if trained is None else tuple(trained)
        if np.hypot(float(goal[0]) - trained[0], float(goal[1]) - trained[1]) <= 1e-9:
            return ""
        return (f"the policy was trained for the goal ({trained[0]:g}, {trained[1]:g}) alone (random_goal = "
                f"false), not ({float(goal[0]):g}, {float(goal[1]):g})")

    @classmethod
    def load(cls, path: str | Path) -> Planner:
        """From a run directory (its ``policy.pt``) or a policy file."""
        path = Path(path)
        if path.is_dir():
            path = path / "policy.pt"
        if not path.exists():
            raise FileNotFoundError(f"no policy at {path}")
        state_dict, meta = read_policy(path)
        policy = Policy(meta["obs_dim"] + (1 if meta["conditioned"] else 0), meta["act_dim"], tuple(meta["hidden"]))
        try:
            policy.load_state_dict(state_dict)
        except (RuntimeError, TypeError) as err:
            raise CheckpointError(f"{path}: the weights do not fit the network its metadata describes: {err}") \
                from None
        worst = max((float(t.abs().max()) if t.numel() else 0.0 for t in policy.state_dict().values()), default=0.0)
        if not worst <= MAX_WEIGHT:  # NaN fails the comparison
            raise CheckpointError(f"{path}: weights of magnitude {worst:g} (a trained network's stay far below "
                                  f"{MAX_WEIGHT:g}); the file is damaged or not a trained policy")
        planner = cls(policy, meta)
        env = planner._planning_env()
        space = env.observation_space.shape[0], env.action_space.shape[0]
        if space != (meta["obs_dim"], meta["act_dim"]):
            raise CheckpointError(f"{path}: its metadata says {meta['env_id']} with observations of "
                                  f"{meta['obs_dim']} and actions of {meta['act_dim']}, but that environment has "
                                  f"{space[0]} and {space[1]}: the metadata does not describe these weights")
        return planner

    @classmethod
    def from_spec(cls, spec: str | Path) -> Planner:
        """``pretrained:NAME`` ([`pretrained`][]) or a run directory / policy file ([`load`][])."""
        prefix = "pretrained:"
        text = str(spec)
        return cls.pretrained(text[len(prefix):]) if text.startswith(prefix) else cls.load(spec)

    @classmethod
    def pretrained(cls, name: str) -> Planner:
        """A policy shipped with the package, by environment name (``"OneObstacle-Point"``); see
        `pretrained_names`. Each is the seed-0 run of the paper's full config for that environment;
        a name with a suffix is another shipped config's seed-0 run: ``OneObstacle-Point-lambda100``
        (``training/one_obstacle_lambda100.toml``, which holds low bounds that the paper's config exceeds) and
        ``OneObstacle-Point-swept`` (``training/one_obstacle_swept.toml``: trained on the swept risk with process
        noise; with its seeds 1 and 2 it has closed-loop certified plans at every Delta 0.05 ... 0.40, shorter
        than IRA's; ``results/archive/bounds_study_one_obstacle_ceiling.json``) and ``OneObstacle-Point-dual``
        (``training/one_obstacle_dual.toml``: multipliers that follow the measured risk; its raw plans, like
        those of seeds 1 and 2, keep the state bound at every Delta 0.05 ... 0.40, at 0.89 Delta on average over
        the three; ``results/bounds_study_one_obstacle_rescue.json``) and ``OneObstacle-Point-swept-dual``
        (``training/one_obstacle_swept_dual.toml``: the swept risk with those multipliers, on bounds from 0; with
        its seeds 1 and 2 its raw policy keeps the closed-loop bound within 2 se at every Delta, and it has
        closed-loop certified plans at every Delta 0.05 ... 0.40, shorter than IRA's;
        ``results/bounds_study_one_obstacle_rescue.json``) and ``TwoRooms-Dubins-dual``
        (``training/two_rooms_dubins_dual.toml``: the car with those multipliers on the state risk, bounds from
        0, capped at 400; its raw plans, like those of seeds 1 and 2, keep the state bound at every Delta 0.05 ...
        0.40, and with them it has closed-loop certified plans at every Delta 0.05 ... 0.40;
        ``results/bounds_study_two_rooms_dubins_rescue.json``) and ``TwoRooms-Dubins-swept-dual-warm``
        (``training/two_rooms_dubins_swept_dual_warm.toml``: the car on the swept risk with those multipliers,
        started from the state dual run's networks; with its seeds 1 and 2 its raw policy keeps the closed-loop
        bound within 2 se at every Delta 0.05 ... 0.40, and it has closed-loop certified plans at every Delta;
        ``results/bounds_study_two_rooms_dubins_swept_warm_d0.json``) and ``RandomMaze-Point``
        (``training/random_maze_point.toml``: any map and goal, trained on a new procedural map every episode; plan
        on a map with ``plan(maze=...)``; what it was measured to do on maps it never saw, beside IRA, is in
        ``results/generalize.json`` and ``docs/any-map.md``)."""
        if not isinstance(name, str) or name not in pretrained_names():  # a name, never a path
            raise KeyError(f"no pretrained policy {name!r}; shipped: {', '.join(pretrained_names()) or 'none'}")
        return cls.load(PRETRAINED_DIR / f"{name}.pt")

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
            d_np = np.asarray(delta, dtype=np.float32)
            if not np.all((d_np >= 0.0) & (d_np <= 1.0)):  # NaN fails too
                raise ValueError(f"delta must be in [0, 1], got {delta!r}")
            d = torch.as_tensor(np.broadcast_to(d_np, (x.shape[0],)).copy())
            x = torch.cat([x, d[:, None]], dim=-1)
        return x

    @torch.no_grad()
    def sample(self, obs: np.ndarray, delta: np.ndarray | float | None, generator: torch.Generator) -> np.ndarray:
        """Actions ``(B, act_dim)`` drawn from the policy's distribution (as [`act`][], which takes its mean)."""
        a, _ = self.policy.sample(self.network_input(obs, delta), generator)
        return self._env_units(a)

    @torch.no_grad()
    def act(self, obs: np.ndarray, delta: np.ndarray | float | None = None) -> np.ndarray:
        """Deterministic actions ``(B, act_dim)`` for observations ``(B, obs_dim)`` (the environment's, without
        Delta) and bounds ``(B,)`` (ignored by plain SAC policies).

        The observation layout is the environment's: point mass ``(x, y, goal_x, goal_y)``; Dubins car ``(x, y,
        cos theta, sin theta, v, goal_x, goal_y)``; actions come back in the environment's units."""
        return self._env_units(self.policy.act(self.network_input(obs, delta)))

    def _env_units(self, a: torch.Tensor) -> np.ndarray:
        """Policy actions in ``[-1, 1]`` to the environment's action box."""
        return (self._act_low + (a + 1.0) * 0.5 * (self._act_high - self._act_low)).double().numpy()

    def controller(self, delta: float, *, goal=None, rollouts: int = DEFAULT_ROLLOUTS):
        """A batched controller for [`mjrisk.plan.closed_loop.closed_loop_risk`][]: this policy conditioned on
        ``delta`` (pass a certified plan's ``conditioned_delta``), steering to ``goal`` (default: the scene's)."""
        from mjrisk.plan.closed_loop import policy_controller

        env = self._planning_env()
        return policy_controller(self, delta, goal=env.maze.goal if goal is None else goal,
                                 vehicle=env.vehicle.name, rollouts=rollouts, exact=env.risk,
                                 observe=env.batch_observation, sees_movers=self._movers is not None)

    def executor(self, plan: Plan, *, rollouts: int = DEFAULT_ROLLOUTS):
        """The [`Controller`][mjrisk.plan.closed_loop.Controller] that executes ``plan`` in closed loop, as its
        certificate assumed: the policy conditioned on ``plan.conditioned_delta`` for a plan drawn from the policy's
        mean (what a ``"closed_loop"`` certificate is about), a waypoint tracker of ``plan.positions`` for a sampled
        plan (a path, as IRA's is executed). Run it with [`mjrisk.plan.closed_loop.simulate`][] (``rollouts`` at
        once) or one step at a time; ``docs/certified-planning.md`` shows how."""
        from mjrisk.plan.closed_loop import waypoint_tracker

        if plan.sampled:
            return waypoint_tracker(plan.positions, self.vehicle)
        self._scene_of(plan)  # the policy sees what it saw when certified: the plan's map and movers
        return self.controller(plan.conditioned_delta, goal=plan.goal, rollouts=rollouts)

    def _scene_of(self, plan: Plan) -> None:
        """Plan (and act) on ``plan``'s map and among its movers again, where the planner has moved on since."""
        if self.map_conditioned and plan.maze is not None and plan.maze is not self.maze:
            self.use_maze(plan.maze)
        if plan.movers is not self._movers:
            self.use_movers(plan.movers)

    # ------------------------------------------------------------------ one path
    def plan(self, start: tuple[float, float] | None = None, goal: tuple[float, float] | None = None,
             delta: float = 0.2, *, certify: str | None = "state", max_steps: int | None = None,
             rollouts: int = DEFAULT_ROLLOUTS, alpha: float = DEFAULT_ALPHA, max_evals: int = DEFAULT_MAX_EVALS,
             samples: int = DEFAULT_SAMPLES, seed: int = 0, max_rollouts: int = DEFAULT_MAX_ROLLOUTS,
             ceiling: float | None = None, maze=None, sample_batches: int = DEFAULT_SAMPLE_BATCHES,
             movers=None) -> Plan:
        """Roll the policy out from ``start`` (default: the scene's) to ``goal`` under bound ``delta``.

        ``movers``: plan among moving obstacles, a placed [`Movers`][mjrisk.sim.movers.Movers] on the planning map
        ([`use_movers`][]; ``None``: none). Every risk is then conditional on their motion models: the
        ``"closed_loop"`` certificate executes the policy with fresh vehicle noise and a fresh draw of every
        mover's motion from its model for each execution, touches of walls and movers during each step counted;
        the ``"state"`` certificate scores each state of the plan at its time against the movers' predicted
        distributions ([`predict`][mjrisk.sim.movers.Movers.predict]: isotropic Gaussians that ignore walls, so the
        closed loop is the stronger promise), for a plan executed on its clock; it draws no sampled plans (nor the
        batch's plans above ``delta``): the search's tries alone.

        ``maze``: for a map-conditioned policy ([`map_conditioned`][], trained on ``mjrisk/RandomMaze-*-v0``), the
        map to plan on (a [`Maze`][mjrisk.sim.maze.Maze] or ASCII text), with its own start and goal unless ``start``
        / ``goal`` are given; it stays the planning map for later calls (and [`executor`][]) until another is
        given. A start or goal that is not free, or a goal the vehicle cannot reach from the start, is a
        ``MazeError`` naming it.

        ``certify``: ``"state"`` (default) checks the plan's exact paper-way risk against ``delta``;
        ``"closed_loop"`` checks a Clopper-Pearson upper bound on the closed-loop touch probability over
        ``rollouts`` noisy executions (noise seeded by ``seed``, the risk model's sigma), retested on up to
        ``max_rollouts`` where the bound fails but could pass with more executions ([`retest_stage`][]; after
        the search and only where no try passed: retests rescue a search that would certify nothing), each test
        at level ``1 - alpha / (tries x stages)``, ``tries`` the most the search can make ([`search_tries`][]:
        6 with the defaults) (Bonferroni: the search as a whole presents a plan whose touch probability exceeds
        ``delta`` with probability at most ``alpha``, however many tests it took). Either
        searches the conditioning bound with at most ``max_evals`` rollouts of the policy (see
        [`mjrisk.plan.certify`][]) in ``[0, delta]`` when the plan for ``delta`` fails. When it passes, bounds in
        ``(delta, max(delta, ceiling)]`` are tried too: by the closed-loop search (at most ``max_evals // 2``
        tries), or as the mean's plans for ``MEAN_LEVELS_ABOVE`` bounds in the state certificate's batch
        (below). The shortest plan that passed is returned, so ``plan.conditioned_delta`` may exceed
        ``delta``. ``ceiling`` defaults to 1, the input's whole range: above the bounds the policy was trained
        on ([`delta_range`][]) it extrapolates, and only a plan that passes the test counts; ``ceiling=0``
        keeps every try within ``[0, delta]``. ``"state"`` also samples ``samples`` plans from the policy's
        distribution (seeded by ``seed``; ``samples=0`` turns sampling off) and returns the shortest plan that
        passes, of the search's and the batch's (the 4 shortest plans of the batch that pass its test are
        replayed in the environment, and the first that passes there counts). Where nothing passed, a new batch
        is drawn (fresh noise from the same seeded stream), up to ``sample_batches`` batches in all: the test is
        exact, so more tries find more plans without weakening it.
        ``None``: the raw plan for ``delta``, scored with the exact state risk but not checked. ``plan.status``
        says which it is.

        ``max_steps``: the steps each rollout of the policy (each try) may take before it counts as not reaching
        the goal, also the horizon of a closed-loop test's executions. ``None`` (default): from the map
        ([`horizon`][]): twice the steps the shortest free route from the start to the goal takes at the vehicles'
        top speed (1 map unit a step), plus 20, never fewer than 100 (what every plan had before: the shipped
        maps' routes need no more) nor more than ``mjrisk.limits.MAX_STEPS``
        (`mjrisk.plan.routes.planning_horizon`). A plan whose tries ran out of steps says so in ``plan.reason``
        (``"step limit reached (N steps)"``): give a larger ``max_steps``.
        """
        delta = check_unit(delta, "delta", "the risk bound")
        for name, value, least, most in (("max_steps", 1 if max_steps is None else max_steps, 1, MAX_STEPS),
                                         ("samples", samples, 0, MAX_PLAN_SAMPLES),
                                         ("rollouts", rollouts, 1, MAX_ROLLOUTS),
                                         ("max_rollouts", max_rollouts, 1, MAX_ROLLOUTS),
                                         ("max_evals", max_evals, 1, MAX_EVALS),
                                         ("sample_batches", sample_batches, 1, MAX_SAMPLE_BATCHES)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not least <= value <= most:
                raise ValueError(f"{name} must be an integer in [{least}, {most:,}], got {value!r}")
        if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 < alpha < 1.0:
            raise ValueError(f"alpha (the certificate's error probability) must be in (0, 1), got {alpha!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
            raise ValueError(f"seed must be an integer in [0, 2**63), got {seed!r}")
        if certify is not None and certify not in MEASURES:
            raise ValueError(f"certify must be one of {MEASURES} or None, got {certify!r}")
        delta = float(delta)
        ceiling = self._ceiling(delta, ceiling)
        t0 = time.perf_counter()
        if maze is not None:
            self.use_maze(maze, start=start, goal=goal)
        self.use_movers(movers)
        if movers is not None:
            samples = 0  # sampled plans are scored without movers' times: the search's tries alone
        if self.map_conditioned:
            self._check_route(start, goal)
        if max_steps is None:
            max_steps = self.horizon(start, goal)
        note = self.goal_note(goal)
        if note:
            warnings.warn(note, stacklevel=2)
        if certify is None:
            path = self._rollout(start, goal, delta, max_steps)
            return self._plan(path, delta, t0, measure="state", risk=path["state_risk"],
                              risk_upper=path["state_risk"], conditioned_delta=delta, status=UNCERTIFIED,
                              reason=_reason([path], note, tested=False, max_steps=max_steps))

        paths: dict[float, dict] = {}  # by conditioning bound: the raw plan for delta is the first try
        stages = rollout_stages(rollouts, max_rollouts)
        search = dict(max_evals=max_evals, max_above=0 if certify == "state" else None,  # the batch looks above
                      resolution=delta / SEARCH_RESOLUTION)
        level = alpha / (search_tries(delta, **search) * len(stages))  # every test the search may make

        passed = False  # a try after the first pass is never tested again: retests rescue, at a price

        def evaluate(d: float):
            nonlocal passed
            path = paths[d] = self._rollout(start, goal, d, max_steps)
            if certify == "state":
                return path, Trial(d, path["state_risk"], path["state_risk"], path["clear"])
            # At or below delta the search reads only a try's decision; above it, a failing try's risk places
            # the next (_interpolate), so those run all their executions.
            trial = self._closed_loop_trial(path, d, delta, stages if not passed else stages[:1], level,
                                            max_steps, seed, retest=False, stop_when_decided=d <= delta)
            passed = passed or trial.passes(delta)
            return path, trial

        def rescue(path: dict, trial: Trial) -> Trial | None:
            """Where no try passed on its first executions: the try tested again on more (retest_stage)."""
            if trial.stopped or not trial.reached_clear or trial.conditioned_delta > delta:
                return None  # decided, or a try above delta (made only after a pass)
            again = self._closed_loop_trial(path, trial.conditioned_delta, delta, stages, level, max_steps, seed,
                                            stop_when_decided=True, after=trial)
            return None if again is trial else again  # the same trial: no stage could show it under delta

        found = search_conditioning(evaluate, delta, ceiling=ceiling, **search,
                                    prefer=lambda path: distance_to_goal(path["positions"], path["goal"],
                                                                         path["goal_radius"]),
                                    rescue=rescue if certify == "closed_loop" else None)
        if len(found.trials) > search_tries(delta, **search):  # the level above counted on it
            raise RuntimeError(f"the search made {len(found.trials)} tries, more than its tests were levelled for")
        if found.certified:
            path, trial, status = found.candidate, found.trial, CERTIFIED
        else:  # the raw plan, never presented as certified
            path, trial, status = paths[delta], found.trials[0], NOT_CERTIFIED
        sampled = False
        above = delta + (ceiling - delta) * np.linspace(0.0, 1.0, MEAN_LEVELS_ABOVE + 1)[1:] ** 2 \
            if certify == "state" and ceiling > delta and found.trials[0].passes(delta) and movers is None \
            else np.empty(0)  # the batch is rolled out without movers: among them the search's tries alone
        if certify == "state" and (samples or len(above)):
            shortest = distance_to_goal(path["positions"], path["goal"], path["goal_radius"]) if found.certified \
                else np.inf
            generator = torch.Generator().manual_seed(int(seed))
            better = self._batched_plan(paths[delta], delta, samples, above, max_steps, generator,
                                        shorter_than=shortest)
            for _ in range(sample_batches - 1 if samples and not found.certified else 0):
                if better is not None:
                    break
                better = self._batched_plan(paths[delta], delta, samples, np.empty(0), max_steps, generator,
                                            shorter_than=shortest)
            if better is not None:
                (path, trial), status, sampled = better, CERTIFIED, True
        return self._plan(path, delta, t0, measure=certify, risk=trial.risk, risk_upper=trial.risk_upper,
                          risk_stopped=trial.stopped, conditioned_delta=trial.conditioned_delta, status=status,
                          trials=found.trials,
                          monotone=found.monotone, sampled=sampled,
                          reason=note if status == CERTIFIED else _reason(list(paths.values()), note,
                                                                          max_steps=max_steps))

    def horizon(self, start=None, goal=None) -> int:
        """The steps [`plan`][] gives each rollout where ``max_steps`` is ``None``: from the shortest free route from
        ``start`` to ``goal`` (default: the scene's) on the planning map, by
        `mjrisk.plan.routes.planning_horizon` (100 on every shipped map). Walls between them: a ``MazeError``."""
        return planning_horizon(self._planning_env().maze, start, goal)

    @property
    def delta_range(self) -> tuple[float, float] | None:
        """The bounds ``(low, high)`` the policy was trained on (``U[low, high]`` per episode), where its file
        records them (older files do not)."""
        low_high = self.meta.get("delta_range")
        return None if low_high is None else (float(low_high[0]), float(low_high[1]))

    def _ceiling(self, delta: float, ceiling: float | None) -> float:
        """The largest conditioning bound a certification search may try: ``max(delta, ceiling)``, ``ceiling``
        by default 1 (the input's whole range) for a risk-conditioned policy, ``delta`` for a plain one."""
        if ceiling is None:
            return max(delta, 1.0 if self.conditioned else delta)
        return max(delta, check_unit(ceiling, "ceiling", "the largest conditioning bound"))

    def use_movers(self, movers) -> None:
        """Plan among ``movers`` from now on: a placed [`Movers`][mjrisk.sim.movers.Movers] on the planning map (the
        scene's movers as they stand when planning starts, and their motion models), or ``None`` for none. The
        planning env gets their bodies (the policy sees them through its rays, and its tracker where it was
        trained with one); plans start from their state, and a closed-loop certificate draws their motion anew
        for each execution ([`mjrisk.plan.closed_loop.simulate`][])."""
        from mjrisk.sim.movers import Movers

        if movers is not None and not isinstance(movers, Movers):
            raise TypeError(f"movers must be a placed mjrisk.sim.movers.Movers (or None), got {type(movers).__name__}")
        shapes = () if movers is None else tuple(spec.shape for spec in movers.specs)
        env = self._planning_env()
        if movers is not None:
            placed_on = movers.maze
            if placed_on is None or not np.array_equal(placed_on.walls, env.maze.walls):
                raise ValueError("movers: placed on another map than the one plans are made on (place them on "
                                 "planner.maze, or give that map with maze=)")
        if shapes != env.mover_shapes:  # a scene with these movers' bodies, on the same map
            specs = () if movers is None else tuple(movers.specs)
            self._env = self._build_planning_env(env.maze if self.map_conditioned else None, specs)
        self._movers = movers

    def _planning_env(self):
        if self._env is None:
            self._env = self._build_planning_env(None, ())
        return self._env

    def _build_planning_env(self, maze, specs: tuple):
        """The env plans are made in: on ``maze`` (a map-conditioned policy's; ``None``: the policy's own), with the
        bodies of the movers ``specs``."""
        kwargs = {} if maze is None else {"maze": maze}
        if specs:
            kwargs["movers"] = list(specs)
        env = self._new_env(**kwargs).unwrapped
        if self.map_conditioned and env.fixed_maze is None:  # one definite map, never the env's placeholder
            env.reset(seed=DRAWN_MAP_SEED)
            drawn = env.maze
            env.set_maze(Maze(name=f"{drawn.name} (drawn with seed {DRAWN_MAP_SEED})", walls=drawn.walls,
                              start=drawn.start, goal=drawn.goal))
        return env

    def _rollout(self, start, goal, delta: float, max_steps: int) -> dict:
        """The deterministic policy conditioned on ``delta``, from ``start`` until it reaches the goal."""
        remaining = delta
        follows_budget = self.meta.get("budget") == "remaining"

        def policy(obs, last_risk):
            nonlocal remaining
            if follows_budget and last_risk is not None:
                remaining = remaining_budget(remaining, last_risk)
            return self.act(obs[None], remaining)[0]
        return self._drive(start, goal, policy, max_steps)

    def _replay(self, start, goal, actions: np.ndarray) -> dict:
        """``actions`` executed open loop in the planning environment, until the goal is reached."""
        remaining = iter(actions)
        return self._drive(start, goal, lambda obs, last_risk: next(remaining), len(actions))

    def _drive(self, start, goal, next_action, max_steps: int) -> dict:
        """A path in the noise-free planning environment: ``next_action(obs, risk of the last state or None)``
        each step, until the goal is reached or ``max_steps``; the exact risk of each state reached, and
        whether the path is ``clear``: it reaches the goal and the vehicle touches no wall on the way (the
        environment lets a vehicle slide along a wall; a certificate never accepts a plan that does)."""
        env = self._planning_env()
        options = {}
        if start is not None:
            options["start"] = start
        if goal is not None:
            options["goal"] = goal
        if self._movers is not None:
            options["movers"] = self._movers  # from the scene's movers as they stand (one draw of their motion)
        obs, info = env.reset(seed=0, options=options)
        positions, actions, risks = [env.position], [], []
        success = touched = touched_mover = False
        for _ in range(max_steps):
            a = next_action(obs, risks[-1] if risks else None)
            obs, _, terminated, _, info = env.step(a)
            positions.append(env.position)
            actions.append(a)
            risks.append(info["risk"])
            touched = touched or bool(info["collision"])
            touched_mover = touched_mover or bool(info.get("mover_collision", False))
            if terminated:
                success = True
                break
        if self._movers is not None:  # each state at its time, against the movers' predicted distributions
            from mjrisk.risk.movers import predicted_risks

            risks = predicted_risks(env.risk, np.array(positions[1:]), self._movers, sigma=env.risk.sigma,
                                    radius=env.scene.radius).tolist()
        return {"positions": np.array(positions), "actions": np.array(actions).reshape(len(actions), -1),
                "risks": np.array(risks), "success": success, "clear": success and not touched,
                "touched_mover": touched_mover,
                "state_risk": execution_risk(risks), "goal": tuple(env.goal.tolist()), "goal_radius": env.goal_radius}

    def _batched_plan(self, first: dict, delta: float, samples: int, above: np.ndarray, max_steps: int,
                      generator: torch.Generator, *, shorter_than: float, checks: int = 4
                      ) -> tuple[dict, Trial] | None:
        """The shortest of ``samples`` plans drawn from the policy's distribution and of the mean's plans for
        the bounds ``above`` (above ``delta``) that keeps ``delta`` (exact state risk) and is shorter than
        ``shorter_than``, or ``None``.

        All plans advance together with the vehicle's kinematics ([`mjrisk.plan.closed_loop.simulate`][], noise-free);
        a plan whose swept disc touches a wall is dropped (a certificate never accepts one). The samples'
        conditioning bounds are spread over ``[0, delta]``. Plans run for at most twice the steps of ``first`` (the
        raw plan for ``delta``): a longer one would not be the shortest. The ``checks`` shortest candidates are
        replayed in the environment, and the first whose replayed states keep the bound is returned: the certificate
        rests on the environment's states and the closed-form risk, never on the batched kinematics alone.
        """
        from mjrisk.plan.closed_loop import policy_controller, simulate

        env = self._planning_env()
        start, goal = first["positions"][0], first["goal"]
        conditioning = np.concatenate([np.resize(np.linspace(0.0, delta, SAMPLE_LEVELS), samples), above])
        mean = np.arange(len(conditioning)) >= samples
        controller = policy_controller(self, conditioning, goal=goal, vehicle=env.vehicle.name,
                                       rollouts=len(conditioning), exact=env.risk, generator=generator, mean=mean,
                                       observe=env.batch_observation)
        steps = min(max_steps, 2 * len(first["actions"])) if first["success"] else max_steps
        out = simulate(env.maze, controller, start=start, goal=goal, goal_radius=first["goal_radius"], sigma=0.0,
                       vehicle=env.vehicle.name, radius=env.scene.radius, rollouts=len(conditioning),
                       max_steps=steps, rng=np.random.default_rng(0))
        ok = out.reached & ~out.touched
        if not ok.any():
            return None
        idx = np.nonzero(ok)[0]
        r = env.risk(out.positions[idx, 1:].reshape(-1, 2)).reshape(len(idx), -1)
        risk = execution_risks(np.where(np.arange(r.shape[1])[None] < out.steps[idx, None], r, 0.0))
        length = distances_to_goal(out.positions[idx], out.steps[idx], goal, first["goal_radius"])
        keep = (risk <= delta) & (length < shorter_than)
        for j in np.nonzero(keep)[0][np.argsort(length[keep])][:checks]:
            i = idx[j]
            path = self._replay(start, goal, out.actions[i, :out.steps[i]])
            replayed = distance_to_goal(path["positions"], goal, path["goal_radius"])
            if path["clear"] and path["state_risk"] <= delta and replayed < shorter_than:
                d = float(conditioning[i])
                return path, Trial(d, path["state_risk"], path["state_risk"], True)
        return None

    def _closed_loop_trial(self, path: dict, d: float, delta: float, stages: list[int], level: float,
                           max_steps: int, seed: int, *, retest: bool = True, stop_when_decided: bool = False,
                           after: Trial | None = None) -> Trial:
        """The closed-loop test of the policy conditioned on ``d`` on ``stages[0]`` executions (or, continuing
        the trial ``after`` of the same try, on its executions and more); where it fails, retested at the first
        later stage (a cumulative count) where it could pass ([`retest_stage`][]). ``retest=False``: the first
        stage alone, a later call with ``after`` may go on (``stages[:1]``: a try that is never tested again).
        With ``stop_when_decided``, a stage's executions stop once their touches decide the test over
        ``stages`` ([`decided_count`][]): the same decision, and the trial says it ``stopped``. ``after``
        itself comes back where no later stage could show it under ``delta``."""
        if after is None:
            touches, done, total = 0, 0, stages[0]
        else:
            touches, done = round(after.risk * after.rollouts), after.rollouts
            total = retest_stage(touches, done, stages, delta, level)
            if total is None:
                return after
        while True:
            limit = decided_count(total, stages, delta, level) - touches if stop_when_decided else None
            new = self._closed_loop_touches(path, d, total - done, max_steps, seed, stages.index(total),
                                            stop=limit)
            touches, done = touches + new, total
            upper = clopper_pearson_upper(touches, done, level)
            stopped = limit is not None and new > limit
            if upper <= delta or stopped or not retest:
                break
            total = retest_stage(touches, done, stages, delta, level)
            if total is None:
                break  # no number of executions within max_rollouts can be expected to show it under delta
        return Trial(d, touches / done, upper, path["clear"], rollouts=done, stopped=stopped)

    def _closed_loop_touches(self, path: dict, d: float, rollouts: int, max_steps: int, seed: int,
                             stage: int = 0, *, stop: int | None = None) -> int:
        """How many of ``rollouts`` noisy executions of the policy conditioned on ``d`` touch a wall (all of them
        stop once more than ``stop`` have). Fresh noise for each try and stage, from a stream of its own (the
        evaluators report with other streams)."""
        from mjrisk.plan.closed_loop import simulate

        env = self._planning_env()
        rng = np.random.default_rng([0x63657274, int(seed), round(d * 1_000_000)] + ([stage] if stage else []))
        out = simulate(env.maze, self.controller(d, goal=path["goal"], rollouts=rollouts),
                       start=path["positions"][0], goal=path["goal"], goal_radius=path["goal_radius"],
                       sigma=float(self.meta["risk_noise_std"]), vehicle=env.vehicle.name, radius=env.scene.radius,
                       rollouts=rollouts, max_steps=max_steps, rng=rng, stop_touches=stop, movers=self._movers)
        return int(out.touched.sum())

    def _plan(self, path: dict, delta: float, t0: float, **fields) -> Plan:
        return Plan(path["positions"], path["actions"], path["risks"], path["success"], time.perf_counter() - t0,
                    delta, goal=path["goal"], goal_radius=path["goal_radius"], maze=self.maze, movers=self._movers,
                    **fields)


def _movers_record(movers) -> dict:
    """Movers as data: their config tables ([`mjrisk.sim.movers.movers_to_config`][]; their counts expand in the
    order of ``positions``) and where they stood, and how fast they went, when planning started."""
    from mjrisk.sim.movers import movers_to_config

    return {"config": movers_to_config(movers.specs), "positions": movers.positions[0].tolist(),
            "velocities": movers.velocities[0].tolist()}


def _reason(paths: list[dict], note: str = "", *, tested: bool = True, max_steps: int | None = None) -> str:
    """Why none of ``paths`` (the tries of a search) is certified: none reached the goal, every one that did
    touched a wall on the way, or every clear one was over the bound; then, where tries were rolled out for
    ``max_steps`` and ran out of them before the goal, ``"step limit reached (N steps)"`` (with how many tries did,
    where not all of several); with ``note`` (a goal the policy was not trained for) after it. ``tested=False`` (a
    raw plan): only what is wrong with the path itself."""
    if not any(p["success"] for p in paths):
        why = "goal not reached" + (" at any conditioning tried" if tested and len(paths) > 1 else "")
    elif not any(p["clear"] for p in paths):
        what = "a mover" if all(p.get("touched_mover") for p in paths if p["success"]) else \
            "a wall or a mover" if any(p.get("touched_mover") for p in paths) else "a wall"
        why = f"touches {what}" + (" at every conditioning tried" if tested and len(paths) > 1 else "")
    else:
        why = "over the bound at every conditioning tried" if tested else ""
    cut = 0 if max_steps is None else \
        sum(not p["success"] and len(p.get("actions", ())) >= max_steps for p in paths)
    limit = ""
    if cut:
        limit = f"step limit reached ({max_steps} steps)" + \
            (f" by {cut} of {len(paths)} tries" if cut < len(paths) else "")
    return "; ".join(x for x in (why, limit, note) if x)
