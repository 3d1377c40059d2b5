"""The shortest free route on a map's grid, and the planning horizon that follows from it.

`route_length` searches the map's free cells, 8-connected: a move to one of the 4 neighbours sharing an edge
costs 1, a diagonal move costs sqrt(2) and is allowed only where both cells it passes between are free too (it
never cuts a wall's corner, nor squeezes through a pinch where two walls meet at a corner). Two free cells are
then connected exactly when they share a region (`mjrisk.sim.maze.Maze.regions`: cells that share an edge),
so the route is finite exactly where the environment lets the vehicle reach the goal.

`planning_horizon` is how many steps `mjrisk.Planner.plan` rolls a policy out for where ``max_steps`` is not
given (``None``): see `HORIZON_MARGIN`.
"""

from __future__ import annotations

import heapq
import math

from mjrisk.limits import MAX_STEPS
from mjrisk.sim.maze import Maze, MazeError, as_point

#: The vehicles' top speed, in map units per environment step: ``mjrisk.envs.env.STEP_DURATION`` (1 s) times
#: 1 unit/s, the point mass's per-axis speed bound (|v|_inf <= 1, so along a corridor 1 unit per step) and the
#: Dubins car's top speed (``DubinsCar.max_speed``). A route of length L takes the car at least L steps, and the point
#: mass as many along corridors (diagonally it covers up to sqrt(2) a step).
TOP_SPEED_PER_STEP = 1.0
#: The default planning horizon (``Planner.plan(max_steps=None)``): the steps the shortest free route takes at the
#: top speed (its length / `TOP_SPEED_PER_STEP`) times ``HORIZON_MARGIN``, plus ``HORIZON_SLACK`` steps (a policy
#: keeps off the walls, slows and turns; the car turns at most pi/4 a step), rounded up; never fewer than
#: ``MIN_HORIZON`` (the environments' episode length, the planner's one horizon before: on every shipped map the
#: rule gives at most this, so no plan there changed) and never more than ``mjrisk.limits.MAX_STEPS``.
HORIZON_MARGIN = 2.0
HORIZON_SLACK = 20
MIN_HORIZON = 100

_DIAGONAL = math.sqrt(2.0)


def route_length(maze: Maze, start=None, goal=None) -> float:
    """The length (map units) of the shortest free route from ``start`` to ``goal`` (default: the map's): from
    ``start`` straight to the centre of its cell, from cell centre to cell centre through free cells (8-connected,
    never cutting a corner: see the module docstring), and straight on to ``goal``; ``|goal - start|`` where both
    lie in one cell. ``math.inf`` where walls separate them (no route: different regions of the map). A point that
    is not on a free cell of the map is a `mjrisk.sim.maze.MazeError` naming it."""
    start = maze.start if start is None else as_point(start, "start")
    goal = maze.goal if goal is None else as_point(goal, "goal")
    maze.check_point(start, what="start")
    maze.check_point(goal, what="goal")
    h, w = maze.shape
    walls = maze.walls

    def cell(p):
        return min(int(p[0]), h - 1), min(int(p[1]), w - 1)

    a, b = cell(start), cell(goal)
    if a == b:
        return math.hypot(goal[0] - start[0], goal[1] - start[1])

    def free(i: int, j: int) -> bool:
        return 0 <= i < h and 0 <= j < w and not walls[i, j]

    best = {a: 0.0}
    queue = [(0.0, a)]
    while queue:
        d, (i, j) = heapq.heappop(queue)
        if (i, j) == b:
            return (math.hypot(a[0] + 0.5 - start[0], a[1] + 0.5 - start[1]) + d
                    + math.hypot(goal[0] - b[0] - 0.5, goal[1] - b[1] - 0.5))
        if d > best[(i, j)]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if (di == 0 and dj == 0) or not free(i + di, j + dj):
                    continue
                if di and dj and not (free(i + di, j) and free(i, j + dj)):
                    continue  # a diagonal move only past two free cells
                nd = d + (_DIAGONAL if di and dj else 1.0)
                key = (i + di, j + dj)
                if nd < best.get(key, math.inf):
                    best[key] = nd
                    heapq.heappush(queue, (nd, key))
    return math.inf


def planning_horizon(maze: Maze, start=None, goal=None) -> int:
    """The steps a plan from ``start`` to ``goal`` (default: the map's) on ``maze`` is rolled out for when no
    ``max_steps`` is given: ``ceil(HORIZON_MARGIN * route_length / TOP_SPEED_PER_STEP + HORIZON_SLACK)``, within
    ``[MIN_HORIZON, MAX_STEPS]`` (see `HORIZON_MARGIN`). A goal that walls separate from the start is a
    `mjrisk.sim.maze.MazeError` (no horizon reaches it)."""
    length = route_length(maze, start, goal)
    if not math.isfinite(length):
        s = maze.start if start is None else as_point(start, "start")
        g = maze.goal if goal is None else as_point(goal, "goal")
        raise MazeError(f"maze {maze.name!r}: no route from the start ({s[0]:g}, {s[1]:g}) to the goal "
                        f"({g[0]:g}, {g[1]:g}): walls separate them")
    steps = math.ceil(HORIZON_MARGIN * length / TOP_SPEED_PER_STEP + HORIZON_SLACK - 1e-9)
    return int(min(max(steps, MIN_HORIZON), MAX_STEPS))
