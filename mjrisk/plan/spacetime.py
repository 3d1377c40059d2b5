"""The classical planner among movers: the shortest time-indexed lattice path whose state risk keeps the bound.

[`plan_spacetime`][] is [`mjrisk.plan.lattice`][]'s planner with time: the same lattice of one-step moves (plus
waiting, a move of length 0), each state scored *at its time* against the movers' predicted distributions
([`mjrisk.sim.movers.Movers.predict`][]: isotropic Gaussians from their state now, under their motion models),
the walls' and the movers' parts joined by the union bound, as [`mjrisk.risk.movers.predicted_risks`][] scores
any time-indexed plan. So a plan may wait for a mover to pass, or go round where it will be.

The search over (time, state) is a dynamic programme, one array operation per move and step, under the same
Lagrangian multiplier search ([`MultiplierSearch`][mjrisk.plan.lattice.MultiplierSearch]) as the static planner;
its lower bound is over lattice paths of at most ``horizon`` steps. The returned plan is re-scored by
[`predicted_risks`][mjrisk.risk.movers.predicted_risks] and checked densely against the walls before it is presented
as certified. What the certificate promises is the state measure among movers: each state of the plan, executed on
its clock, at its time, against the movers' *predicted* positions: conditional on the motion models, and on a
forecast that ignores walls; [`mjrisk.plan.tracked`][] certifies a classical plan in closed loop instead, where the
movers' motion is simulated.
"""

from __future__ import annotations

import math
import time

import numpy as np

from mjrisk.limits import MAX_STEPS
from mjrisk.plan.certify import CERTIFIED, NOT_CERTIFIED
from mjrisk.plan.lattice import DEFAULT_CELLS_PER_STEP, LatticePlan, MultiplierSearch, _Lattice, checked
from mjrisk.plan.planner import Plan
from mjrisk.plan.routes import planning_horizon, route_length
from mjrisk.risk.movers import MoverRisk, predicted_risks
from mjrisk.risk.state import DEFAULT_SIGMA, ExactRisk, execution_risk
from mjrisk.sim.maze import MazeError
from mjrisk.sim.scene import DEFAULT_RADIUS


class _SpaceTime:
    """The lattice's moves as shifts of its grid (one per move, plus waiting), and each state's ``w`` at each
    time ``1 .. horizon``."""

    def __init__(self, lat: _Lattice, risks: np.ndarray, goal, goal_radius: float, budget: float):
        self.lat, self.budget = lat, budget
        ni, nj = lat.shape
        self.offsets, masks = [(0, 0)], [lat.index >= 0]  # waiting: every state may stay
        ij = np.argwhere(lat.index >= 0)  # node id -> grid cell (index is filled in this order)
        d = ij[lat.dst] - ij[lat.src]
        for di, dj in sorted({(int(a), int(b)) for a, b in d}):
            sel = (d[:, 0] == di) & (d[:, 1] == dj)
            m = np.zeros((ni, nj), dtype=bool)
            m[tuple(ij[lat.dst[sel]].T)] = True  # the move into the cell is kept
            self.offsets.append((di, dj))
            masks.append(m)
        self.masks = np.stack(masks)
        # Every move at once: the source of cell (i, j) under move k is flat entry gather[k, i, j] of the values
        # padded by `pad` cells of inf on every side (a source off the grid is no source).
        off = np.array(self.offsets)
        self.pad = int(np.abs(off).max())
        rows = np.arange(ni)[None, :, None] - off[:, 0, None, None] + self.pad  # (moves, ni, 1)
        cols = np.arange(nj)[None, None, :] - off[:, 1, None, None] + self.pad  # (moves, 1, nj)
        self.gather = (rows * (nj + 2 * self.pad) + cols).astype(np.intp)  # flat indices into the padded values
        self.move_length = np.array([math.hypot(di, dj) for di, dj in self.offsets]) * lat.spacing
        self.ij = ij
        with np.errstate(divide="ignore"):
            w = -np.log1p(-np.clip(risks, 0.0, 1.0))  # (T, N)
        self.w = np.full((len(risks), ni, nj), np.inf)
        self.w[:, ij[:, 0], ij[:, 1]] = w
        g = np.asarray(goal, dtype=np.float64)
        self.in_goal = np.zeros((ni, nj), dtype=bool)
        self.in_goal[ij[:, 0], ij[:, 1]] = np.hypot(lat.xy[:, 0] - g[0], lat.xy[:, 1] - g[1]) < goal_radius
        self.start = tuple(ij[lat.start])
        # Each move's length into each cell; into the goal, up to where it enters the circle (as the distance).
        self.lengths = np.broadcast_to(self.move_length[:, None, None], self.masks.shape).copy()
        gi, gj = np.nonzero(self.in_goal)
        xy = np.full((ni, nj, 2), np.nan)
        xy[ij[:, 0], ij[:, 1]] = lat.xy
        for k, (di, dj) in enumerate(self.offsets):
            if k == 0:
                continue
            b = xy[gi, gj]
            a = b - lat.spacing * np.array([di, dj], dtype=np.float64)
            d, e = b - a, a - g
            qa, qb, qc = (d * d).sum(1), 2.0 * (e * d).sum(1), (e * e).sum(1) - goal_radius**2
            t = (-qb - np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
            self.lengths[k, gi, gj] = np.clip(t, 0.0, 1.0) * np.sqrt(qa)
        self.multipliers = MultiplierSearch(self._shortest, budget)

    def _shortest(self, lam: float, length_scale: float = 1.0):
        """The time-indexed path minimising ``length_scale * length + lam * sum w`` that ends at its first state
        in the goal within the horizon: ``(cells (t + 1, 2), length, sum w)``, or ``None``."""
        ni, nj = self.lat.shape
        value = np.full((ni, nj), np.inf)
        value[self.start] = 0.0
        horizon = len(self.w)
        choice = np.zeros((horizon, ni, nj), dtype=np.int16)
        best, best_t, best_cell = np.inf, -1, None
        step_cost = np.where(self.masks, length_scale * self.lengths, np.inf)  # inf: no such move into the cell
        pad = self.pad
        padded = np.full((ni + 2 * pad, nj + 2 * pad), np.inf)
        inner, flat = padded[pad:pad + ni, pad:pad + nj], padded.ravel()
        for t in range(horizon):
            inner[...] = value
            cand = flat.take(self.gather) + step_cost  # (moves, ni, nj): each cell reached from each source
            choice[t] = cand.argmin(axis=0)  # the first of equal moves, waiting first
            new = cand.min(axis=0)
            new += lam * self.w[t] if lam else np.where(np.isfinite(self.w[t]), 0.0, np.inf)
            arrived = np.where(self.in_goal, new, np.inf)
            k = int(np.argmin(arrived))
            if arrived.flat[k] < best:
                best, best_t, best_cell = float(arrived.flat[k]), t, np.unravel_index(k, (ni, nj))
            new[self.in_goal] = np.inf  # a path ends at its first state in the goal
            value = new
            if not value.min() < best:  # every cost is >= 0: no path still running can arrive cheaper
                break
        if best_cell is None:
            return None
        cells = [tuple(int(c) for c in best_cell)]
        for t in range(best_t, -1, -1):
            di, dj = self.offsets[choice[t][cells[-1]]]
            cells.append((cells[-1][0] - di, cells[-1][1] - dj))
        cells = np.array(cells[::-1])
        k = [choice[t][tuple(c)] for t, c in enumerate(cells[1:])]
        length = float(sum(self.lengths[kk][tuple(c)] for kk, c in zip(k, cells[1:])))
        w = float(self.w[np.arange(len(cells) - 1), cells[1:, 0], cells[1:, 1]].sum())
        return cells, length, w


def plan_spacetime(maze, delta: float, movers, *, start=None, goal=None, goal_radius: float | None = None,
                   sigma: float = DEFAULT_SIGMA, radius: float = DEFAULT_RADIUS,
                   cells_per_step: int = DEFAULT_CELLS_PER_STEP, horizon: int | None = None,
                   least_risk: bool = False) -> LatticePlan:
    """The shortest time-indexed lattice path to the goal circle whose state risk among ``movers`` (a placed
    [`Movers`][mjrisk.sim.movers.Movers] on ``maze``, as they stand now) is at most ``delta`` (module docstring),
    for the point mass, within ``horizon`` steps (default: the planner's,
    [`planning_horizon`][mjrisk.plan.routes.planning_horizon]); walls between start and goal: a ``MazeError``.
    Other arguments as [`plan_lattice`][mjrisk.plan.lattice.plan_lattice] (``least_risk`` too). The plan's
    ``movers`` are the movers it was planned among; execute it on its clock (``actions``, one per step, waiting
    included)."""
    from mjrisk.sim.movers import Movers

    t0 = time.perf_counter()
    if not isinstance(movers, Movers):
        raise TypeError(f"movers must be a placed mjrisk.sim.movers.Movers, got {type(movers).__name__}")
    maze, delta, goal_radius, sigma, radius = checked(maze, delta, start, goal, goal_radius, sigma, radius,
                                                      cells_per_step)
    if movers.maze is None or not np.array_equal(movers.maze.walls, maze.walls):
        raise ValueError("movers: placed on another map than the one planned on")
    start, goal = maze.start, maze.goal
    if route_length(maze, start, goal) == math.inf:
        raise MazeError(f"maze {maze.name!r}: walls separate the start {start} from the goal {goal}")
    horizon = planning_horizon(maze, start, goal) if horizon is None else horizon
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or not 1 <= horizon <= MAX_STEPS:
        raise ValueError(f"horizon must be an integer in [1, {MAX_STEPS:,}], got {horizon!r}")
    lat = _Lattice(maze, start, spacing=1.0 / int(cells_per_step), reach=int(cells_per_step), radius=radius,
                   sigma=sigma)
    walls = ExactRisk(maze, radius=radius, sigma=sigma)
    risks = _node_risks(walls, lat.xy, movers, int(horizon), sigma, radius)
    budget = -math.log1p(-delta) if delta < 1.0 else math.inf
    search = _SpaceTime(lat, risks, goal, float(goal_radius), budget)
    built = time.perf_counter()
    if search.in_goal[search.start]:
        found, why = [(np.array([search.start]), 0.0)], ""
    elif not search.in_goal.any():
        found, why = [], "no lattice state fits in the goal circle (a finer cells_per_step may)"
    else:
        found, why = search.multipliers.run(least_risk)
        if not found and "reaches the goal" in why:
            why = f"no lattice path from the start reaches the goal circle within {horizon} steps"
    searched = time.perf_counter()
    common = dict(delta=delta, goal=goal, goal_radius=float(goal_radius), measure="state", maze=maze, movers=movers)

    def result(plan: Plan, multiplier: float) -> LatticePlan:
        return LatticePlan(plan, multiplier, search.multipliers.lower_bound, len(lat.xy), len(lat.src),
                           search.multipliers.runs, built - t0, searched - built)

    if not found:
        return result(Plan(positions=np.array([start], dtype=np.float64), actions=np.zeros((0, 2)),
                           risks=np.zeros(0), success=False, wall_time_s=time.perf_counter() - t0,
                           status=NOT_CERTIFIED, reason=why, **common), math.nan)
    cells, multiplier = found[0]
    positions = lat.xy[lat.index[cells[:, 0], cells[:, 1]]]
    positions[0] = start
    plan_risks = predicted_risks(walls, positions[1:], movers, sigma=sigma, radius=radius) \
        if len(positions) > 1 else np.zeros(0)
    risk = execution_risk(plan_risks)
    status, why = _check(maze, positions, risk, delta, goal, float(goal_radius), radius)
    return result(Plan(positions=positions, actions=np.diff(positions, axis=0), risks=plan_risks, success=True,
                       wall_time_s=time.perf_counter() - t0, risk=risk, risk_upper=risk, status=status, reason=why,
                       **common), multiplier)


def _node_risks(walls: ExactRisk, xy: np.ndarray, movers, horizon: int, sigma: float, radius: float) -> np.ndarray:
    """The union-bound risk ``(horizon, N)`` of every lattice state at each time ``1 .. horizon``."""
    specs = movers.specs
    if not specs or not len(xy):
        return np.tile(walls(xy) if len(xy) else np.zeros(0), (horizon, 1))
    risk = MoverRisk(walls.maze, [s.shape.kind for s in specs], [s.shape.dims for s in specs], sigma=sigma,
                     radius=radius, walls=walls)
    out = np.empty((horizon, len(xy)))
    for t in range(horizon):
        mean, std = movers.predict(t + 1)
        out[t] = risk(xy, mean[0], std[0])
    return out


def _check(maze, positions: np.ndarray, risk: float, delta: float, goal, goal_radius: float,
           radius: float) -> tuple[str, str]:
    """The plan checked apart from the search: in the goal at its end, no segment touching a wall (dense), and
    its re-scored risk (``risk``, [`predicted_risks`][mjrisk.risk.movers.predicted_risks]) within ``delta``."""
    seg = np.diff(positions, axis=0)
    if len(seg):
        dense = (positions[:-1, None, :] + np.linspace(0.0, 1.0, 51)[None, :, None] * seg[:, None, :]).reshape(-1, 2)
        if maze.disc_collides(dense, radius).any():
            return NOT_CERTIFIED, "the re-check found a segment that touches a wall"
    if math.hypot(positions[-1, 0] - goal[0], positions[-1, 1] - goal[1]) >= goal_radius:
        return NOT_CERTIFIED, "the re-check found that the path does not end in the goal circle"
    if risk > delta:
        return NOT_CERTIFIED, f"the re-scored state risk among the movers {risk:.4g} is over Delta {delta:g}"
    return CERTIFIED, ""


#: ``plan_spacetime``'s options that [`receding_horizon_spacetime`][mjrisk.plan.spacetime.receding_horizon_spacetime]
#: passes on to every re-plan.
RECEDING_OPTIONS = ("goal_radius", "sigma", "radius", "cells_per_step", "horizon")


def receding_horizon_spacetime(maze, delta: float, movers, *, replan_every: int = 5, goal=None,
                               budget: str = "remaining", **options):
    """The space-time lattice in closed loop: a point-mass [`simulate`][mjrisk.plan.closed_loop.simulate]
    controller that, for each execution, re-plans [`plan_spacetime`][mjrisk.plan.spacetime.plan_spacetime] every
    ``replan_every`` steps from the execution's observed position and movers and tracks the plan's next state
    ([`mjrisk.plan.receding`][]: the budget, what a failed re-plan does). A plan's shares of the budget are its
    states' predicted risks. ``options``: ``plan_spacetime``'s `RECEDING_OPTIONS`, the same for every re-plan
    (``horizon`` by default from each re-plan's route, to the goal: the lattice plans whole paths, so a horizon
    too short for the route plans nothing). ``movers``: the scene's (placed, one copy), for their specs and map;
    run ``simulate`` with the same ``goal_radius`` (1.2 by default).

    Cost: one ``plan_spacetime`` per live execution per decision, about ``R T / replan_every`` for ``R``
    executions of ``T`` steps; each one's wall time is logged (``solve_times``; ``decisions``)."""
    from mjrisk.plan.receding import Replan, receding_controller
    from mjrisk.sim.movers import Movers

    unknown = sorted(set(options) - set(RECEDING_OPTIONS))
    if unknown:
        raise ValueError(f"{unknown[0]} is not an option of receding_horizon_spacetime (options: "
                         f"{', '.join(RECEDING_OPTIONS)})")
    if not isinstance(movers, Movers):
        raise TypeError(f"movers must be a placed mjrisk.sim.movers.Movers, got {type(movers).__name__}")
    maze, delta, *_ = checked(maze, delta, None, goal, options.get("goal_radius"),
                              options.get("sigma", DEFAULT_SIGMA), options.get("radius", DEFAULT_RADIUS),
                              options.get("cells_per_step", DEFAULT_CELLS_PER_STEP))
    if movers.maze is None or not np.array_equal(movers.maze.walls, maze.walls):
        raise ValueError("movers: placed on another map than the one planned on")
    goal = maze.goal

    def replan(pos: np.ndarray, left: float, now) -> Replan:
        try:
            found = plan_spacetime(maze, left, now, start=pos, goal=goal, **options)
        except MazeError as err:  # the observed position, say, within the radius of a wall it has not touched
            return Replan(f"error: {err}")
        if not found.plan.certified:
            return Replan(f"no plan: {found.plan.reason}", result=found)
        return Replan("ok", found.plan.positions, found.plan.risks, found)

    name = "receding-horizon space-time lattice"
    return receding_controller(replan, delta, movers, replan_every=replan_every, budget=budget, name=name,
                               description=f"{name} (Delta = {delta:g}, {budget} budget, re-planned every "
                                           f"{replan_every} steps among {len(movers.specs)} movers)")
