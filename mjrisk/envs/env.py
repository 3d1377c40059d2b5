"""The gymnasium environment: a vehicle in a maze, rewarded for approaching the goal, scored for risk.

The scene ([`mjrisk.sim.scene`][]) knows the geometry, the mover ([`mjrisk.sim.physics`][]) moves the vehicle
through it, the risk estimators ([`mjrisk.risk.state`][]) score positions; this module composes them into the
gymnasium contract.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from mjrisk.risk.state import DEFAULT_SAMPLES, DEFAULT_SIGMA, ExactRisk, check_samples, check_sigma, make_estimator
from mjrisk.risk.swept import SweptRisk
from mjrisk.sim.maze import MIN_SEPARATION, Maze, MazeError, as_point, get_maze
from mjrisk.sim.physics import Mover
from mjrisk.sim.scene import DEFAULT_RADIUS, Scene
from mjrisk.sim.vehicles import VEHICLE_TYPES

STEP_DURATION = 1.0  # seconds of simulated time per environment step
RISK_MODELS = ("state", "swept")
#: A fixed start or goal whose immediate risk exceeds this gets a warning at construction.
HIGH_RISK = 0.3


def _nonneg(name: str, value: Any) -> float:
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


#: The largest rendered frame side (pixels).
MAX_FRAME = 4096


class MazeEnv(gym.Env):
    """A point mass or Dubins car in a maze with physical walls and a per-step immediate risk.

    ======================  ===========================================================================
    Action (point)          ``(vx, vy)`` in ``[-1, 1]^2``, units per second, held for one step of 1 s
    Action (dubins)         ``(d_theta, d_v)`` in ``[-pi/4, pi/4] x [-0.5, 0.5]``; speed kept in [0, 1]
    Observation (point)     float32 ``(x, y, goal_x, goal_y)``
    Observation (dubins)    float32 ``(x, y, cos theta, sin theta, v, goal_x, goal_y)``
    Reward                  ``-||p - goal||`` after the step
    Terminated              within ``goal_radius`` of the goal (default 1.2 point, 1.0 dubins)
    Truncated               by the registered ``TimeLimit`` (100 steps)
    ======================  ===========================================================================

    ``info`` on every step (and on reset): ``risk`` (the immediate risk under ``risk_model``),
    ``collision`` (the vehicle touched a wall during the step), ``distance_to_goal``, ``path_length``
    (cumulative distance travelled), ``is_success``.

    Actions outside the box are clipped to it; NaN or infinite actions, and actions of the wrong shape, raise
    ``ValueError``. ``action_noise_std`` adds Gaussian noise to the (clipped) action, which is clipped again;
    ``process_noise_std`` adds a Gaussian displacement to each step's motion (the walls still stop it);
    ``risk_noise_std`` is the position uncertainty ``sigma`` that defines the immediate risk. All noise is
    drawn from generators seeded through ``self.np_random``.

    Two risk models (``risk_model``) define ``info["risk"]``:

    - ``"state"`` (the paper's): ``r_b(s')``, the probability that a disc at the new position displaced by
      ``N(0, risk_noise_std^2 I)`` touches a wall ([`mjrisk.risk.state`][]).
    - ``"swept"``: ``r(s, a)``, the probability that the step's motion from ``s`` to its nominal end (the
      commanded velocity for one step, before any process noise) displaced by the same noise touches a wall on
      the way ([`mjrisk.risk.swept.SweptRisk`][]): what a closed-loop execution under that noise hits, including
      corners cut between states. Monte Carlo only: ``risk_method="mc"`` (MuJoCo capsule queries, the default)
      or ``"numpy"`` (the exact segment test on the same samples). On reset it is the swept risk of standing
      still. Train on it with ``process_noise_std = risk_noise_std`` to learn the closed-loop risk.

    Args:
        maze: a shipped maze name (``"OneObstacle"``, ...) or a [`Maze`][mjrisk.sim.maze.Maze].
        maze_map: an ASCII map instead of ``maze`` (``#`` wall, ``.`` free, ``S`` start, ``G`` goal).
        start, goal: the map's start and goal ``(x, y)``, in place of its ``S`` / ``G`` cells (``maze_map``
            only; a shipped maze has its own, and ``reset(options={"start": ..., "goal": ...})`` moves them).
        vehicle: ``"point"`` or ``"dubins"``.
        radius: the vehicle's collision radius.
        goal_radius: success distance to the goal (``None``: the vehicle's default).
        random_start: draw each episode's start uniformly from the free space (how the paper trains).
        random_goal: draw each episode's goal uniformly from the free space too, in the start's region (reachable
            for the vehicle), at least `MIN_SEPARATION` from the start (and outside the goal
            region); with ``random_start`` the goal is drawn first and the start in its region.
        risk_model: ``"state"`` or ``"swept"`` (above).
        risk_method: ``"exact"`` (closed form; state model only, its default) or ``"mc"`` (Monte Carlo MuJoCo
            collision queries; the swept model's default), or ``"numpy"`` (swept model only).
        risk_samples: Monte Carlo samples per risk query.
        render_mode: ``None`` or ``"rgb_array"`` (offscreen; see `mjrisk.envs.rendering`).
        width, height: frame size for rendering.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / STEP_DURATION)}
    #: Whether the risk estimators of a map are cached (shared by the envs of one map).
    _cache_estimators = True

    def __init__(
        self,
        maze: str | Maze = "OneObstacle",
        *,
        maze_map: str | None = None,
        start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None,
        vehicle: str = "point",
        radius: float = DEFAULT_RADIUS,
        goal_radius: float | None = None,
        random_start: bool = False,
        random_goal: bool = False,
        risk_model: str = "state",
        risk_method: str | None = None,
        risk_samples: int = DEFAULT_SAMPLES,
        risk_noise_std: float = DEFAULT_SIGMA,
        process_noise_std: float = 0.0,
        action_noise_std: float = 0.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        movers=None,
        tracked_movers: int | None = None,
    ):
        if maze_map is not None:
            maze = Maze.from_ascii(maze_map, name="Maze", start=None if start is None else as_point(start, "start"),
                                   goal=None if goal is None else as_point(goal, "goal"))
        elif start is not None or goal is not None:
            raise ValueError("start= and goal= place the start and goal of a maze_map; a shipped maze has its "
                             "own (move them per episode with reset(options={'start': ..., 'goal': ...}))")
        elif isinstance(maze, str):
            maze = get_maze(maze)
        elif not isinstance(maze, Maze):
            raise TypeError(f"maze must be a maze name or a mjrisk.sim.maze.Maze, got {type(maze).__name__}")
        if vehicle not in VEHICLE_TYPES:
            raise ValueError(f"unknown vehicle {vehicle!r}; choose one of {', '.join(VEHICLE_TYPES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for key, value in (("random_start", random_start), ("random_goal", random_goal)):
            if not isinstance(value, bool):
                raise ValueError(f"{key} must be a bool, got {value!r}")
        for key, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_FRAME:
                raise ValueError(f"{key} must be an integer in [1, {MAX_FRAME}] (pixels), got {value!r}")
        self.vehicle = VEHICLE_TYPES[vehicle]()
        self.goal_radius = (self.vehicle.default_goal_radius if goal_radius is None
                            else _nonneg("goal_radius", goal_radius))
        if self.goal_radius <= 0.0:
            raise ValueError(f"goal_radius must be > 0 (a goal region of no size is never reached), "
                             f"got {goal_radius!r}")
        check_samples(risk_samples)
        check_sigma(risk_noise_std, "risk_noise_std")
        self.process_noise_std = _nonneg("process_noise_std", process_noise_std)
        self.action_noise_std = _nonneg("action_noise_std", action_noise_std)
        self.random_start, self.random_goal = random_start, random_goal
        self.render_mode = render_mode
        if risk_model not in RISK_MODELS:
            raise ValueError(f"risk_model must be one of {RISK_MODELS}, got {risk_model!r}")
        methods = ("exact", "mc") if risk_model == "state" else ("mc", "numpy")
        risk_method = methods[0] if risk_method is None else risk_method
        if risk_method not in methods:
            raise ValueError(f"risk_method for risk_model={risk_model!r} must be one of {methods}, got "
                             f"{risk_method!r}" + (" (the swept risk has no closed form)"
                                                   if risk_model == "swept" and risk_method == "exact" else ""))
        self.risk_model, self.risk_method = risk_model, risk_method
        self._radius, self._risk_noise_std, self._risk_samples = radius, risk_noise_std, risk_samples
        self._renderer = None
        self._movers = None
        if movers is not None or tracked_movers:
            from mjrisk.envs.movers import EnvMovers

            self._movers = EnvMovers([] if movers is None else movers, radius=radius, sigma=risk_noise_std,
                                     tracked=tracked_movers)
        if self.goal_radius > max(maze.shape):
            given = (f"got {goal_radius!r}" if goal_radius is not None else
                     f"the {self.vehicle.name}'s default is {self.goal_radius:g}: give a smaller goal_radius, or a "
                     "larger map")
            raise ValueError(f"goal_radius must be at most the map's extent ({max(maze.shape)} units); {given}")
        self._build(maze)
        self.maze.check_point(self.maze.start, what="start", radius=self.scene.radius)
        if not random_goal:
            self._check_reachable(self.maze.start, self.maze.goal)
        self._warn_high_risk(risk_noise_std)

        h, w = (float(s) for s in self.maze.shape)
        state_low = {"x": 0.0, "y": 0.0, "cos_theta": -1.0, "sin_theta": -1.0, "v": 0.0}
        state_high = {"x": h, "y": w, "cos_theta": 1.0, "sin_theta": 1.0, "v": 1.0}
        labels = self.vehicle.state_labels
        low = [state_low[k] for k in labels] + [0.0, 0.0]
        high = [state_high[k] for k in labels] + [h, w]
        self.observation_space = self._with_trackers(low, high)
        self.action_space = gym.spaces.Box(self.vehicle.action_low.astype(np.float32),
                                           self.vehicle.action_high.astype(np.float32), dtype=np.float32)
        self._act_shape = self.vehicle.action_low.shape
        self._act_bounds = (tuple(self.vehicle.action_low.tolist()), tuple(self.vehicle.action_high.tolist()))
        self._width, self._height = int(width), int(height)
        self._x, self._y = self.maze.start
        self._gx, self._gy = self.maze.goal
        self._trail: list[tuple[float, float]] = []
        self._noise_rng = np.random.default_rng(0)
        self._risk_rng = np.random.default_rng(0)
        self._path_length = 0.0

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        start = options.pop("start", None)
        goal = options.pop("goal", None)
        given_movers = options.pop("movers", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; MazeEnv takes 'start', 'goal' and "
                             "'movers'")
        if given_movers is not None and self._movers is None:
            raise ValueError("reset options['movers']: this env has no movers (give movers= when making it)")
        # Independent streams for process/action noise and Monte Carlo risk, both seeded from np_random.
        self._noise_rng, self._risk_rng = (np.random.default_rng(s) for s in
                                           self.np_random.integers(0, 2**63, size=2))
        if goal is not None:
            goal = as_point(goal, "goal")
            self.maze.check_point(goal, what="goal")
        elif self.random_goal and self.random_start and start is None:
            start, goal = self._draw_pair()
        elif self.random_goal:
            goal = self._draw_goal(start)
        else:
            goal = self.maze.goal
        self._gx, self._gy = goal
        if start is not None:
            start = as_point(start, "start")
            self.maze.check_point(start, what="start", radius=self.scene.radius)
        elif self.random_start:
            start = self.maze.sample_free(self.np_random, self.scene.radius, avoid=goal,
                                          avoid_radius=self.goal_radius, connected_to=goal)
        else:
            start = self.maze.start
        self._check_reachable(start, goal)
        if self._movers is not None:  # a stream of their own, drawn after the others: no-mover episodes unchanged
            mover_rng = np.random.default_rng(self.np_random.integers(0, 2**63))
            self._movers.reset(mover_rng, self.maze, start, goal, avoid_radius=self.goal_radius, given=given_movers)
        self.vehicle.reset()
        self._x, self._y = float(start[0]), float(start[1])
        # The frame marks this episode's start and goal, wherever options or random starts put them.
        self.model.site_pos[self._sites["start"], :2] = (self._x, self._y)
        self.model.site_pos[self._sites["goal"], :2] = (self._gx, self._gy)
        self.model.site_pos[self._sites["goal_center"], :2] = (self._gx, self._gy)
        self._sync_pose()
        self._path_length = 0.0
        self._trail = [(self._x, self._y)]
        dist = math.hypot(self._x - self._gx, self._y - self._gy)
        return self._observation(), self._info(self._risk_of(self._x, self._y, 0.0, 0.0), False, dist, False)

    def step(self, action):
        if np.iscomplexobj(action):
            raise ValueError(f"action must be real, got {action!r}")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._act_shape:
            raise ValueError(f"action must have shape {self._act_shape}, got {a.shape}")
        a0, a1 = a.tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got {[a0, a1]}")
        (lo0, lo1), (hi0, hi1) = self._act_bounds
        a0, a1 = min(max(a0, lo0), hi0), min(max(a1, lo1), hi1)
        if self.action_noise_std > 0.0:
            n0, n1 = self._noise_rng.normal(0.0, self.action_noise_std, 2).tolist()
            a0, a1 = min(max(a0 + n0, lo0), hi0), min(max(a1 + n1, lo1), hi1)
        vx, vy = self.vehicle.velocity(a0, a1)
        x0, y0 = self._x, self._y
        risk = self._risk_of(x0, y0, vx * STEP_DURATION, vy * STEP_DURATION) if self.swept is not None else None
        if self.process_noise_std > 0.0:
            e0, e1 = self._noise_rng.normal(0.0, self.process_noise_std, 2).tolist()
            vx, vy = vx + e0 / STEP_DURATION, vy + e1 / STEP_DURATION
        if self.vehicle.yaw is not None:
            self.mover.set_yaw(self.vehicle.yaw)
        movers = self._movers
        if movers is None:
            self._x, self._y, collision = self.mover.move_xy(x0, y0, vx, vy, STEP_DURATION)
            touched_mover = False
        else:  # moved first: the vehicle's move ends in the kinematics that places their bodies for the rays
            movers.advance()
            self._x, self._y, collision = self.mover.move_xy(x0, y0, vx, vy, STEP_DURATION)
            touched_mover = movers.touched(x0, y0, self._x, self._y)
        self._path_length += math.hypot(self._x - x0, self._y - y0)
        self._trail.append((self._x, self._y))
        dist = math.hypot(self._x - self._gx, self._y - self._gy)
        if risk is None:
            risk = self._risk_of(self._x, self._y, 0.0, 0.0)
        info = self._info(risk, collision, dist, touched_mover)
        return self._observation(), self._reward(dist), dist < self.goal_radius, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from mjrisk.envs.rendering import OffscreenRenderer

        if self._renderer is None:
            self._renderer = OffscreenRenderer(self.model, width=self._width, height=self._height)
        return self._renderer.render(self.data, trail=self._trail, vehicle=(self._x, self._y, self.vehicle.yaw),
                                     mover_trails=() if self._movers is None else self._movers.trails)

    def render_path(self, positions) -> np.ndarray | None:
        """A still frame of the map (``rgb_array`` mode): ``positions`` ``(T + 1, 2)`` drawn as the trail, the
        vehicle's marker at the last of them, the episode's start and goal marked (reset to the path's first)."""
        if self.render_mode != "rgb_array":
            return None
        from mjrisk.envs.rendering import OffscreenRenderer

        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        if self._renderer is None:
            self._renderer = OffscreenRenderer(self.model, width=self._width, height=self._height)
        return self._renderer.render(self.data, trail=[tuple(q) for q in p.tolist()],
                                     vehicle=(float(p[-1, 0]), float(p[-1, 1]), None))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ exact resume
    def get_state(self) -> dict[str, Any]:
        """Everything that determines the rest of the episode, as plain JSON-able values."""
        state = {
            "x": self._x, "y": self._y, "gx": self._gx, "gy": self._gy, "path_length": self._path_length,
            "trail": [list(p) for p in self._trail],
            "np_random": self.np_random.bit_generator.state,
            "noise_rng": self._noise_rng.bit_generator.state, "risk_rng": self._risk_rng.bit_generator.state,
        }
        if self.vehicle.yaw is not None:
            state["theta"], state["speed"] = self.vehicle.theta, self.vehicle.speed
        if self._movers is not None:
            state["movers"] = self._movers.get_state()
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what [`get_state`][] returned (same environment id and arguments)."""
        self._x, self._y, self._gx, self._gy = state["x"], state["y"], state["gx"], state["gy"]
        self._path_length = state["path_length"]
        self._trail = [tuple(p) for p in state["trail"]]
        for name, target in (("np_random", None), ("noise_rng", "_noise_rng"), ("risk_rng", "_risk_rng")):
            gen = np.random.Generator(np.random.PCG64())
            gen.bit_generator.state = state[name]
            if target is None:
                self.np_random = gen
            else:
                setattr(self, target, gen)
        if self.vehicle.yaw is not None:
            self.vehicle.theta, self.vehicle.speed = state["theta"], state["speed"]
        if self._movers is not None:
            self._movers.set_state(state["movers"], self.maze)
        self._sync_pose()

    # ------------------------------------------------------------------ helpers
    def _build(self, maze: Maze) -> None:
        """Everything that depends on the map: the compiled scene, the mover, the risk estimators."""
        model_before, shape_before = getattr(self, "model", None), getattr(getattr(self, "maze", None), "shape", None)
        self.scene, data = self._new_scene(maze)
        self.maze = self.scene.maze
        extent = float(max(self.maze.shape))
        for name, value in (("process_noise_std", self.process_noise_std), ("action_noise_std", self.action_noise_std)):
            if value > extent:  # sub-stepping a motion many maps long would not end in useful time
                raise ValueError(f"{name} must be at most the map's extent ({extent:g} units): a step's noise larger "
                                 f"than the map has no physical meaning, got {value!r}")
        # The state estimator (exact closed form for the state model) scores positions in both models.
        sigma, samples = self._risk_noise_std, self._risk_samples
        self.risk = make_estimator(self.maze, method=self.risk_method if self.risk_model == "state" else "exact",
                                   radius=self.scene.radius, sigma=sigma, samples=samples,
                                   cache=self._cache_estimators)
        self.swept = (SweptRisk(self.maze, radius=self.scene.radius, sigma=sigma, samples=samples,
                                engine="mujoco" if self.risk_method == "mc" else "numpy")
                      if self.risk_model == "swept" else None)
        self.mover = Mover(self.scene, data)
        self.model, self.data = self.scene.model, self.mover.data
        if self._movers is not None:
            self._movers.attach(self.scene.mover_mocap, self.model, self.data)
        self._sites = {name: self.model.site(name).id for name in ("start", "goal", "goal_center")}
        # A renderer's GL context holds what the model was at its start (textures, and the extent that scales the
        # clipping and shadow planes): a new one for a new model or a model rewritten for another map shape.
        if self._renderer is not None and (self.model is not model_before or self.maze.shape != shape_before):
            self._renderer.close()
            self._renderer = None

    def _new_scene(self, maze: Maze) -> tuple[Scene, mujoco.MjData | None]:
        """The compiled scene of ``maze`` and the ``MjData`` to move in (``None``: a new one)."""
        return Scene.create(maze, self.vehicle.name, radius=self._radius, goal_radius=self.goal_radius,
                            movers=self.mover_shapes), None

    @property
    def risk_noise_std(self) -> float:
        """The position noise ``sigma`` of the immediate risk (``risk_noise_std=``)."""
        return float(self._risk_noise_std)

    @property
    def mover_shapes(self) -> tuple:
        """The shapes of the env's movers (``movers=``), in order; ``()`` for none."""
        return () if self._movers is None else self._movers.shapes

    @property
    def movers(self):
        """The env's [`Movers`][mjrisk.sim.movers.Movers] (their state is this episode's), or ``None``."""
        return None if self._movers is None else self._movers.movers

    def _check_reachable(self, start, goal) -> None:
        """A [`MazeError`][] where walls separate ``goal`` from ``start`` (regions of the map: the vehicle could
        never reach it), at construction and at every reset alike."""
        if self.maze.region_of(start) != self.maze.region_of(goal):
            raise MazeError(f"goal ({goal[0]:g}, {goal[1]:g}) cannot be reached from start ({start[0]:g}, "
                            f"{start[1]:g}) on map {self.maze.name!r}: walls separate them (give a goal in the "
                            "start's region, or random_goal=True)")

    def _draw_goal(self, start: Any) -> tuple[float, float]:
        """A goal drawn for ``random_goal``, reachable from the start given in the options or the map's, at least
        MIN_SEPARATION from it."""
        origin = self.maze.start if start is None else as_point(start, "start")
        return self.maze.sample_free(self.np_random, self.scene.radius, avoid=origin,
                                     avoid_radius=max(self.goal_radius, MIN_SEPARATION), connected_to=origin)

    def _draw_pair(self, goals: int = 20) -> tuple[tuple[float, float], tuple[float, float]]:
        """``random_start`` and ``random_goal``: a goal anywhere a disc fits, then a start in its region at least
        MIN_SEPARATION from it; a goal in a region too small for that is drawn again (up to ``goals`` times)."""
        r, apart = self.scene.radius, max(self.goal_radius, MIN_SEPARATION)
        for _ in range(goals - 1):
            goal = self.maze.sample_free(self.np_random, r)
            try:
                return self.maze.sample_free(self.np_random, r, avoid=goal, avoid_radius=apart, connected_to=goal,
                                             max_tries=4096), goal
            except MazeError:
                continue
        goal = self.maze.sample_free(self.np_random, r)  # the last try's error names the map
        return self.maze.sample_free(self.np_random, r, avoid=goal, avoid_radius=apart, connected_to=goal), goal

    def _warn_high_risk(self, sigma: float) -> None:
        """A warning where the map's fixed start or goal carries an immediate risk above [`HIGH_RISK`][] at the
        risk noise: a plan from or to it spends most of any bound there."""
        exact = self.risk if isinstance(self.risk, ExactRisk) else \
            make_estimator(self.maze, method="exact", radius=self.scene.radius, sigma=sigma)
        for what, point in (("start", self.maze.start), ("goal", self.maze.goal)):
            r = float(exact.at(*point))
            if r > HIGH_RISK:
                warnings.warn(f"maze {self.maze.name!r}: the {what} ({point[0]:g}, {point[1]:g}) has immediate risk "
                              f"{r:.3f} at risk_noise_std {sigma:g} (above {HIGH_RISK}); a plan there spends most "
                              f"of any bound on that one state: move it away from the walls", stacklevel=3)

    @property
    def position(self) -> np.ndarray:
        """The vehicle's current ``(x, y)``."""
        return np.array([self._x, self._y])

    @property
    def goal(self) -> np.ndarray:
        return np.array([self._gx, self._gy])

    def _sync_pose(self) -> None:
        self.mover.data.qpos[self.scene.qpos_x:self.scene.qpos_x + 2] = (self._x, self._y)
        if self.vehicle.yaw is not None:
            self.mover.set_yaw(self.vehicle.yaw)
        mujoco.mj_kinematics(self.model, self.data)

    def _risk_of(self, x: float, y: float, dx: float, dy: float) -> float:
        """The state model's ``r_b`` at ``(x, y)``, or the swept model's risk of the motion by ``(dx, dy)``."""
        if self.swept is not None:
            return float(self.swept(np.array([[x, y]]), np.array([[x + dx, y + dy]]), self._risk_rng)[0])
        if self.risk_method == "exact":
            return self.risk.at(x, y)
        return float(self.risk(np.array([x, y]), self._risk_rng)[0])

    def _reward(self, dist: float) -> float:
        return -dist

    def batch_observation(self, positions: np.ndarray, theta: np.ndarray, speed: np.ndarray, goal,
                          movers=None) -> np.ndarray:
        """The observations ``(B, obs_dim)`` of vehicles at ``positions`` ``(B, 2)`` with headings and speeds ``(B,)``
        (the car's; ignored for the point mass) steering to ``goal``: what `step` returns, for the batched
        planners ([`mjrisk.plan.closed_loop`][]). ``movers``: each vehicle's movers ``(positions (B, M, 2),
        velocities (B, M, 2))``, where the env has any."""
        own = self.vehicle.observe_batch(positions, theta, speed)
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        return np.concatenate([own, np.tile(np.asarray(goal, dtype=np.float64), (len(own), 1)),
                               *self._batch_tracker(pos, movers)], axis=1)

    def _observation(self) -> np.ndarray:
        return np.array(self.vehicle.observe(self._x, self._y) + [self._gx, self._gy] + self._tracker(),
                        dtype=np.float32)

    def _tracker(self) -> list[float]:
        """The tracked movers' part of the observation ([`mjrisk.envs.movers`][]; none without movers)."""
        return [] if self._movers is None else self._movers.features(self._x, self._y)

    def _with_trackers(self, low: list[float], high: list[float]) -> gym.spaces.Box:
        """The observation space of ``low`` / ``high`` with the tracked movers' features appended."""
        if self._movers is not None:
            more_low, more_high = self._movers.space()
            low, high = low + more_low, high + more_high
        return gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)

    def _batch_tracker(self, pos: np.ndarray, movers) -> list[np.ndarray]:
        """[`_tracker`][] of many vehicles, each with its movers ``(positions (B, M, 2), velocities (B, M, 2))``."""
        if self._movers is None or not self._movers.tracked:
            return []
        if movers is None:
            if self._movers.count:
                raise ValueError("this env tracks movers: batch_observation needs movers=(positions, velocities)")
            movers = (np.zeros((len(pos), 0, 2)), np.zeros((len(pos), 0, 2)))  # slots without movers: empty
        return [self._movers.batch_features(pos, *movers)]

    def _info(self, risk: float, collision: bool, dist: float, touched_mover: bool = False) -> dict[str, Any]:
        info = {"risk": risk, "collision": bool(collision or touched_mover), "distance_to_goal": dist,
                "path_length": self._path_length, "is_success": dist < self.goal_radius}
        if self._movers is not None:  # the parts apart, and their union bound as the risk
            movers = self._movers.risk(self._x, self._y)
            info.update(risk=min(1.0, risk + movers), risk_walls=risk, risk_movers=movers,
                        wall_collision=bool(collision), mover_collision=bool(touched_mover))
        return info


class CustomMazeEnv(MazeEnv):
    """[`MazeEnv`][] on a user's ASCII map (``maze_map`` is required); registered as ``mjrisk/Maze-*-v0``."""

    def __init__(self, maze_map: str, **kwargs: Any):
        if "maze" in kwargs:
            raise TypeError("mjrisk/Maze-*-v0 takes maze_map= (an ASCII map), not maze=")
        if not isinstance(maze_map, str):
            raise ValueError(f"mjrisk/Maze-*-v0 needs maze_map= (an ASCII map string), got {maze_map!r}")
        super().__init__(maze_map=maze_map, **kwargs)
