"""A new map every episode, seen the way a map-conditioned policy sees one: ``mjrisk/RandomMaze-{Point,Dubins}-v0``.

Each [`RandomMazeEnv.reset`][] draws a map from [`mjrisk.sim.mazegen`][] (a family and a size, both uniform) with
a start and a goal that are connected for the vehicle, writes its walls into the env's one compiled scene
([`mjrisk.sim.slots`][]: no compile per map; ``env.model`` and ``env.data`` are rewritten in place, so they describe
the current map only), and computes the route to the goal ([`mjrisk.sim.perception.Route`][]).
``reset(options={"maze": ...})`` takes a map of the caller's (a [`Maze`][mjrisk.sim.maze.Maze] or ASCII text) for
the episode, with its start and goal unless ``start`` / ``goal`` are given too; ``maze=`` at construction keeps one
map for every episode (how the planner plans on a map it is given).

The observation holds nothing of where the map is, only what the vehicle could sense of it; see
[`RandomMazeEnv`][] for the layout.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from mjrisk.envs.env import MazeEnv
from mjrisk.sim.maze import MAX_SIDE, MIN_SEPARATION, Maze, as_maze
from mjrisk.sim.mazegen import ALL_FAMILIES, FAMILIES, random_maze
from mjrisk.sim.perception import DEFAULT_LOOKAHEAD, DEFAULT_RANGE, DEFAULT_RAYS, Lidar, Route
from mjrisk.sim.scene import WALL_HEIGHT
from mjrisk.sim.slots import SlotScenes

#: The goal's offset is seen up to this distance (farther, only its direction).
GOAL_SCALE = 10.0
DEFAULT_SIZE = (8, 12)


def check_size(size) -> tuple[int, int]:
    """``size``: the least and the largest side ``(lo, hi)`` of a drawn map (an int: both), within the mazes
    [`mjrisk.sim.mazegen`][] draws."""
    pair = (size, size) if isinstance(size, (int, np.integer)) and not isinstance(size, bool) else size
    if not (isinstance(pair, (tuple, list)) and len(pair) == 2
            and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in pair)
            and 5 <= pair[0] <= pair[1] <= MAX_SIDE):
        raise ValueError(f"maze_size must be a side or a pair (least, largest) of sides with 5 <= least <= largest "
                         f"<= {MAX_SIDE}, got {size!r}")
    return int(pair[0]), int(pair[1])


def check_families(families) -> tuple[str, ...]:
    if isinstance(families, str):
        families = (families,)
    if not (isinstance(families, (tuple, list)) and families and all(f in ALL_FAMILIES for f in families)):
        raise ValueError(f"maze_families must be a non-empty list of {', '.join(ALL_FAMILIES)}, got {families!r}")
    return tuple(families)


class RandomMazeEnv(MazeEnv):
    """[`MazeEnv`][] on a map drawn per episode, observed through range readings and a route.

    ======================  ===========================================================================
    Observation (point)     float32 ``(ranges[0..R-1], goal_dx, goal_dy, route_dx, route_dy)``
    Observation (dubins)    float32 ``(cos theta, sin theta, v, ranges[0..R-1], goal_dx, goal_dy, route_dx,
                            route_dy)``
    ranges                  distance to the nearest wall along ``2 pi k / R`` (world frame), cut at ``ray_range``
                            (MuJoCo ray casts, [`mjrisk.sim.perception.Lidar`][])
    goal_dx, goal_dy        the goal's offset ``g - p`` divided by ``max(|g - p|, GOAL_SCALE)``: in the unit disc
    route_dx, route_dy      the offset of the point ``lookahead`` cells ahead on the route to the goal, divided by
                            ``max(|offset|, lookahead + 1.5)`` ([`mjrisk.sim.perception.Route`][])
    Reward                  minus the route's length from the vehicle to the goal after the step (a geodesic
                            distance; the fixed-map envs use the straight one)
    ======================  ===========================================================================

    Actions, termination, ``info`` and the risk models are [`MazeEnv`][]'s.

    Args:
        maze_size: the least and largest side of a drawn map (rows and columns drawn independently), or one side
            (default `DEFAULT_SIZE`; not with ``maze``, which keeps one map).
        maze_families: the [`mjrisk.sim.mazegen`][] families drawn from, uniformly (default the three of
            `FAMILIES`, what the shipped policies were trained on; `ALL_FAMILIES` adds spirals, serpentines, L walls
            and pillars).
        maze: one map for every episode (a [`Maze`][mjrisk.sim.maze.Maze] or ASCII text) instead of drawn ones.
        maze_map, start, goal: the same as ASCII text, with its start and goal where it has no ``S`` / ``G`` (how
            a config's ``maze_map`` reaches this env: a perceiving policy trained on one map).
        rays, ray_range, lookahead: the perception ([`mjrisk.sim.perception`][]).
        random_start, random_goal: on a drawn map its start and goal are always drawn; on a given map (``maze``,
            or ``options["maze"]``) they are its own unless these are set (then drawn as [`MazeEnv`][] does).
        The other keywords are [`MazeEnv`][]'s.
    """

    _cache_estimators = False  # a map drawn per episode is never met again

    def __init__(self, *, maze_size=None, maze_families=None, maze: Maze | str | None = None,
                 rays: int = DEFAULT_RAYS, ray_range: float = DEFAULT_RANGE, lookahead: int = DEFAULT_LOOKAHEAD,
                 **kwargs: Any):
        maze_map, start, goal = (kwargs.pop(k, None) for k in ("maze_map", "start", "goal"))
        if maze_map is not None:  # the ASCII form of maze=, as a config and a policy file carry it
            if maze is not None:
                raise TypeError("RandomMazeEnv takes maze= or maze_map=, not both")
            maze = as_maze(maze_map, "maze_map", start=start, goal=goal)
        elif start is not None or goal is not None:
            raise TypeError("RandomMazeEnv takes start= and goal= only with maze_map= (one map of ASCII text)")
        if maze is not None and (maze_size is not None or maze_families is not None):
            given = ", ".join(k for k, v in (("maze_size", maze_size), ("maze_families", maze_families))
                              if v is not None)
            raise ValueError(f"{given} and a map of your own (maze= or maze_map=): {given} choose the maps the env "
                             "draws, and a map given is kept for every episode; drop one of them")
        self.maze_size = check_size(DEFAULT_SIZE if maze_size is None else maze_size)
        self.maze_families = check_families(FAMILIES if maze_families is None else maze_families)
        if isinstance(lookahead, bool) or not isinstance(lookahead, (int, np.integer)) or not 1 <= lookahead <= 16:
            raise ValueError(f"lookahead must be an integer in [1, 16], got {lookahead!r}")
        self.lookahead = int(lookahead)
        self._fixed = None if maze is None else as_maze(maze, "maze")
        self._rays, self._ray_range = rays, ray_range  # checked by the first Lidar, in _build
        first = self._fixed or random_maze((self.maze_size[0],) * 2, self.maze_families[0], 0)
        super().__init__(first, **kwargs)
        self._routes, self._routes_of = {}, None  # by goal, for the map self._routes_of
        n = self.lidar.rays
        car = self.vehicle.yaw is not None
        low = [-1.0, -1.0, 0.0] * car + [0.0] * n + [-1.0] * 4
        high = [1.0, 1.0, 1.0] * car + [self.lidar.max_range] * n + [1.0] * 4
        self.observation_space = self._with_trackers(low, high)

    @property
    def fixed_maze(self) -> Maze | None:
        """The one map kept for every episode (``maze=`` or [`set_maze`][]); ``None`` where each draws one."""
        return self._fixed

    def set_maze(self, maze: Maze | str) -> None:
        """Keep ``maze`` for every episode from the next reset on (how a planner plans on a map it is given)."""
        self._fixed = as_maze(maze, "maze")
        self._use(self._fixed)

    def _use(self, maze: Maze) -> None:
        if maze is not self.maze:
            self._build(maze)

    def _new_scene(self, maze: Maze):
        """A scene from this env's [`SlotScenes`][mjrisk.sim.slots.SlotScenes]: a new map without a compile."""
        if getattr(self, "_slots", None) is None:
            self._slots = SlotScenes(self.vehicle.name, radius=self._radius, goal_radius=self.goal_radius,
                                     movers=self.mover_shapes)
        return self._slots.scene(maze)

    def _build(self, maze: Maze) -> None:
        """[`MazeEnv._build`][], and the rays against this map's walls."""
        super()._build(maze)
        previous = getattr(self, "lidar", None)
        self.lidar = (Lidar(self.maze, rays=self._rays, max_range=self._ray_range) if previous is None
                      else previous.on(self.maze))
        self._body = self.model.body("vehicle/body").id

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        gym.Env.reset(self, seed=seed)  # seeds np_random once: the map, then the start and goal, are drawn from it
        options = dict(options or {})
        given = options.pop("maze", None)
        if given is not None:  # its start and goal: the options' where given (a map without S / G needs them)
            maze, own = as_maze(given, "options['maze']", start=options.get("start"), goal=options.get("goal")), True
        elif self._fixed is not None:
            maze, own = self._fixed, True
        else:
            size = tuple(int(self.np_random.integers(self.maze_size[0], self.maze_size[1] + 1)) for _ in range(2))
            family = self.maze_families[int(self.np_random.integers(len(self.maze_families)))]
            apart = max(self.goal_radius, MIN_SEPARATION)  # as MazeEnv draws goals: never within reach of the start
            maze, own = random_maze(size, family, self.np_random, radius=self._radius, min_separation=apart), False
        self._use(maze)
        self._drawn = not own  # one region by construction (mjrisk.sim.mazegen): nothing to check at the reset
        if not (own and self.random_start):
            options.setdefault("start", maze.start)
        if not (own and self.random_goal):
            options.setdefault("goal", maze.goal)
        obs, info = MazeEnv.reset(self, seed=None, options=options)
        return obs, info

    def _check_reachable(self, start, goal) -> None:
        if not getattr(self, "_drawn", False):
            super()._check_reachable(start, goal)

    def _warn_high_risk(self, sigma: float) -> None:
        if self._fixed is not None:  # a drawn map's start and goal are drawn anew each episode: nothing to warn of
            super()._warn_high_risk(sigma)

    # ------------------------------------------------------------------ observation and reward
    def _sync_route(self) -> Route:
        return self.route((self._gx, self._gy))

    def route(self, goal) -> Route:
        """The route to ``goal`` on the current map, computed once per map and goal (the episode's, and the few
        goals the planners' batched observations ask for)."""
        key = (float(goal[0]), float(goal[1]))
        if self._routes_of is not self.maze:
            self._routes, self._routes_of = {}, self.maze
        route = self._routes.get(key)
        if route is None:
            if len(self._routes) >= 8:
                self._routes.clear()
            route = self._routes[key] = Route(self.maze, key, lookahead=self.lookahead)
        return route

    def _observation(self) -> np.ndarray:
        """[`batch_observation`][]'s layout for the vehicle here, with MuJoCo's ray casts (in Python floats: a
        step is a few microseconds of arithmetic)."""
        x, y = self._x, self._y
        ranges = self.lidar.mujoco(self.model, self.data, (x, y), 0.5 * WALL_HEIGHT, self._body).tolist()
        route = self._sync_route()
        gx, gy = self._gx - x, self._gy - y
        scale = max(math.hypot(gx, gy), GOAL_SCALE)
        wx, wy = route.waypoint(x, y)
        wx, wy = wx - x, wy - y
        ahead = max(math.hypot(wx, wy), self.lookahead + 1.5)
        state = [] if self.vehicle.yaw is None else [math.cos(self.vehicle.yaw), math.sin(self.vehicle.yaw),
                                                     self.vehicle.speed]
        return np.array(state + ranges + [gx / scale, gy / scale, wx / ahead, wy / ahead] + self._tracker(),
                        dtype=np.float32)

    def batch_observation(self, positions, theta, speed, goal, movers=None) -> np.ndarray:
        """As [`MazeEnv.batch_observation`][]: the ranges cast in numpy against the same wall boxes (and each
        vehicle's movers, where given: ``(positions (B, M, 2), velocities (B, M, 2))``)."""
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        shapes = None if movers is None or self._movers is None else (movers[0], self._movers.disc,
                                                                      self._movers.sizes)
        out = self._compose(pos, self.lidar.numpy(pos, movers=shapes), theta, speed, self.route(goal))
        tracker = self._batch_tracker(pos, movers)
        return np.concatenate([out, *tracker], axis=1) if tracker else out

    def _compose(self, pos: np.ndarray, ranges: np.ndarray, theta, speed, route: Route) -> np.ndarray:
        goal = route.goal[None] - pos
        goal = goal / np.maximum(np.hypot(goal[:, 0], goal[:, 1]), GOAL_SCALE)[:, None]
        ahead = route.waypoints(pos) - pos
        ahead = ahead / np.maximum(np.hypot(ahead[:, 0], ahead[:, 1]), self.lookahead + 1.5)[:, None]
        parts = [ranges, goal, ahead]
        if self.vehicle.yaw is not None:
            theta = np.asarray(theta, dtype=np.float64).reshape(-1, 1)
            parts = [np.cos(theta), np.sin(theta), np.asarray(speed, dtype=np.float64).reshape(-1, 1)] + parts
        return np.concatenate(parts, axis=1)

    def _reward(self, dist: float) -> float:
        geodesic = self._sync_route().geodesic_one(self._x, self._y)
        return -geodesic if np.isfinite(geodesic) else -dist
