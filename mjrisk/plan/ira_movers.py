"""IRA among moving obstacles (issue 33, item 6): [`plan_ira`][mjrisk.plan.ira.plan_ira]'s chance-constrained MILP
with each mover a box indexed by time, solved once from the movers' state now
([`plan_ira_movers`][mjrisk.plan.ira_movers.plan_ira_movers]) or again and again in closed loop from what each
execution observes ([`receding_horizon_ira`][mjrisk.plan.ira_movers.receding_horizon_ira]).

Waypoint ``t`` (reached ``t`` steps from now) keeps, beside the walls and the boundary of
[`mjrisk.plan.ira`][mjrisk.plan.ira], outside every mover's box at time ``t``: the mover's predicted mean
([`Movers.predict`][mjrisk.sim.movers.Movers.predict]) and its shape's bounding box (a disc's is the square about
it), grown by the vehicle radius plus the margin ``sqrt(sigma^2 + s_m(t)^2) * Phi^-1(1 - delta_{t,m})``. The
relative position of the vehicle's noisy centre and the mover's, ``N(x_t - mu_m(t), (sigma^2 + s_m(t)^2) I)``,
must cross the face that ``x_t`` clears by the margin to touch, so the pair ``(t, m)`` takes at most
``delta_{t,m}`` (a disc's part is smaller still: its square holds it). Each pair is one more constraint of the
allocation beside the walls' ``(t, j)``: the same uniform start, the same re-allocation (``plan_ira``'s upper
stage), Boole's bound over every share, walls and movers, all waypoints: ``sum delta <= Delta``.

A mover's constraint is a disjunction over its box's four faces (four big-M binaries per waypoint and mover; the
big-M from the box every feasible waypoint lies in, and no rows where that box misses the mover's), on the waypoint
alone: the segment between two waypoints is not kept clear of the mover's motion in between (a closed-loop test,
which sweeps both, measures that). As the risk of [`predicted_risks`][mjrisk.risk.movers.predicted_risks], the
margins are as good as the motion model's forecast, which ignores walls: a certificate that holds without that
approximation is a closed-loop one.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint

from mjrisk.plan.ira import (
    IRAResult,
    _check_arguments,
    _faces,
    _Problem,
    _why_infeasible,
    allocate_risk,
    problem_of,
    solve_milp,
)
from mjrisk.plan.receding import BUDGETS, RecedingHorizonController, Replan, receding_controller, whole
from mjrisk.sim.maze import Box, Maze, MazeError, as_maze
from mjrisk.sim.movers import Movers

#: The ``hurry`` of [`receding_horizon_ira`][mjrisk.plan.ira_movers.receding_horizon_ira]'s re-solves: path length
#: alone leaves waiting free, and a plan re-solved each step that waits first may never set off.
RECEDING_HURRY = 1e-3


class _MoverProblem:
    """ira's ``_Problem`` (walls, boundary, goal, length) and each mover's box at each waypoint's time: constraints
    ``0 .. J-1`` are the walls' and the boundary's (``prob.names``), ``J .. J+M-1`` the movers'."""

    def __init__(self, prob: _Problem, movers: Movers | None, sigma: float, hurry: float = 0.0):
        self.prob, n, self.hurry = prob, prob.n, hurry
        self.n, self.id = n, prob.id  # what allocate_risk reads: the waypoints, where the steps' lengths start
        specs = () if movers is None else movers.specs
        self.n_movers = m = len(specs)
        self.half = np.array([s.shape.half_extent for s in specs], dtype=np.float64).reshape(m, 2) + prob.r
        self.means, self.stds = np.zeros((n, m, 2)), np.zeros((n, m))
        for t in range(1, n + 1) if m else ():
            mean, std = movers.predict(t)  # type: ignore[union-attr]
            self.means[t - 1], self.stds[t - 1] = mean[0], std[0]
        self.names = list(prob.names) + [f"mover_{k}" for k in range(m)]
        self.n_con = prob.n_con + m
        # The std of each constraint's margin: the vehicle's noise, and for a mover its prediction's too.
        self.scale = np.concatenate([np.full((n, prob.n_con), sigma), np.sqrt(sigma**2 + self.stds**2)], axis=1)
        self.nvar = prob.nvar + 4 * n * m  # y[t, m, f] after ira's variables: waypoints 1..N x movers x faces

    def yvar(self, t: int, k: int, f: int) -> int:
        return self.prob.nvar + 4 * (self.n_movers * (t - 1) + k) + f  # t >= 1

    def box(self, t: int, k: int, margin: float) -> Box:
        """Mover ``k``'s box at time ``t``, grown by the vehicle radius and ``margin``."""
        (cx, cy), (hx, hy) = self.means[t - 1, k], self.half[k] + margin
        return Box(cx - hx, cy - hy, cx + hx, cy + hy)

    def build(self, margins: np.ndarray) -> tuple[np.ndarray, list[LinearConstraint], Bounds, np.ndarray]:
        """The MILP for margins ``(N, n_con)``: ira's, with the movers' binaries and rows appended."""
        j = self.prob.n_con
        cost, (walls,), bounds, integrality = self.prob.build(margins[:, :j])
        n = self.prob.n
        if self.hurry:  # step t's length weighs 1 + hurry t / N: of paths as short, the one that sets off first
            cost[self.prob.id:self.prob.id + n] *= 1.0 + self.hurry * np.arange(n) / n
        if not self.n_movers:
            return cost, [walls], bounds, integrality
        extra = self.nvar - self.prob.nvar
        rows, lower = self._mover_rows(margins[:, j:])
        matrix = sparse.vstack([sparse.hstack([walls.A, sparse.csr_array((walls.A.shape[0], extra))]), rows],
                               format="csr")
        matrix.indices = matrix.indices.astype(np.int32)  # as ira: scipy < 1.15's HiGHS wrapper takes int32 only
        matrix.indptr = matrix.indptr.astype(np.int32)
        lb = np.concatenate([walls.lb, lower])
        ub = np.concatenate([walls.ub, np.full(len(lower), np.inf)])
        binaries = Bounds(np.concatenate([bounds.lb, np.zeros(extra)]), np.concatenate([bounds.ub, np.ones(extra)]))
        return (np.concatenate([cost, np.zeros(extra)]), [LinearConstraint(matrix, lb, ub)], binaries,
                np.concatenate([integrality, np.ones(extra)]))

    def reach(self, t: int) -> Box:
        """A box that holds every feasible ``x_t``: within ``t`` steps of the start, ``N - t`` of the goal region,
        inside the map (the big-M of the movers' rows, and which (waypoint, mover) pairs need none)."""
        p = self.prob
        to_start, to_goal = t * p.v_max, (p.n - t) * p.v_max + p.goal_radius
        lo = np.maximum.reduce([p.start - to_start, p.goal - to_goal, np.full(2, p.r)])
        hi = np.minimum.reduce([p.start + to_start, p.goal + to_goal, np.array([p.h, p.w]) - p.r])
        if (lo > hi).any():  # no feasible x_t at all (the MILP is infeasible): the map's corners
            lo, hi = np.zeros(2), np.array([p.h, p.w])
        return Box(lo[0], lo[1], hi[0], hi[1])

    def _mover_rows(self, margins: np.ndarray) -> tuple[sparse.csr_array, np.ndarray]:
        """Rows ``a . x_t - M y_f >= b + margin - M`` per face, and ``sum_f y_f >= 1``, per waypoint and mover whose
        grown box ``x_t`` can reach (the others hold anyway: no rows, and their binaries are left free)."""
        prob = self.prob
        r_idx, c_idx, vals, lower = [], [], [], []
        for t in range(1, prob.n + 1):
            reach = self.reach(t)
            corners = np.array([[reach.x0, reach.y0], [reach.x1, reach.y0], [reach.x0, reach.y1],
                                [reach.x1, reach.y1]])
            for k in range(self.n_movers):
                box = self.box(t, k, float(margins[t - 1, k]))
                if box.x1 <= reach.x0 or reach.x1 <= box.x0 or box.y1 <= reach.y0 or reach.y1 <= box.y0:
                    continue
                ys = [self.yvar(t, k, f) for f in range(4)]
                r_idx += [len(lower)] * 4
                c_idx += ys
                vals += [1.0] * 4
                lower.append(1.0)
                for f, (a, b) in enumerate(_faces(box)):
                    low = float(np.min(corners @ a))  # a . x over the reach: the row is vacuous where y_f = 0
                    r_idx += [len(lower)] * 3
                    c_idx += [prob.xvar(t, 0), prob.xvar(t, 1), ys[f]]
                    vals += [a[0], a[1], -(b - low)]
                    lower.append(low)
        return sparse.csr_array((vals, (r_idx, c_idx)), shape=(len(lower), self.nvar)), np.array(lower)

    def slacks(self, x: np.ndarray) -> np.ndarray:
        """Each waypoint's ``(N, 2)`` clearance ``(N, n_con)``: ira's, then each mover's grown box's (best face)."""
        movers = (np.abs(x[:, None, :] - self.means) - self.half).max(axis=2)
        return np.concatenate([self.prob.slacks(x), movers], axis=1)


def _why_infeasible_movers(mp: _MoverProblem, margins: np.ndarray, time_limit: float) -> str:
    """Why the first allocation's MILP is infeasible: the walls' reason where the walls alone refuse it (one more
    MILP, without the movers), else which movers stand in the way of the walls-alone path."""
    prob, j = mp.prob, mp.prob.n_con
    alone = solve_milp(*prob.build(margins[:, :j]), time_limit)
    if alone.status != 0 or alone.x is None or not mp.n_movers:
        return _why_infeasible(prob, margins[:, :j])
    n, m, reach = prob.n, mp.n_movers, prob.v_max
    for k in range(m):
        goal = mp.box(n, k, margins[n - 1, j + k])
        if (goal.x0 <= prob.goal[0] - prob.goal_radius and prob.goal[0] + prob.goal_radius <= goal.x1
                and goal.y0 <= prob.goal[1] - prob.goal_radius and prob.goal[1] + prob.goal_radius <= goal.y1):
            return (f"movers[{k}] is predicted to cover the whole goal region at step {n}, the last waypoint's "
                    "(its box grown by the radius and margin): change n_waypoints")
        first = mp.box(1, k, margins[0, j + k])
        if (first.x0 <= prob.start[0] - reach and prob.start[0] + reach <= first.x1
                and first.y0 <= prob.start[1] - reach and prob.start[1] + reach <= first.y1):
            return (f"movers[{k}] is predicted to cover every point the first step can reach (its box grown by "
                    "the radius and margin)")
    x = alone.x[: 2 * n].reshape(n, 2)
    margin_of = margins[:, j:]
    blocking = sorted({k for t in range(n) for k in range(m)
                       if (np.abs(x[t] - mp.means[t, k]) < mp.half[k] + margin_of[t, k]).all()})
    named = ", ".join(f"movers[{k}]" for k in blocking) or "the movers"
    return (f"the walls alone leave a path, but {named} (predicted boxes grown by the radius and the margins of the "
            f"first risk allocation) block every path of {n} waypoints: Delta is too small for the movers' spread, "
            "or the waypoints too few to wait or detour")


def _check_movers(movers: object, maze: Maze, *, name: str = "movers") -> None:
    """``movers`` placed, one copy, on a map of ``maze``'s shape (or ``None``), else a ``ValueError`` naming it."""
    if movers is None:
        return
    if not isinstance(movers, Movers):
        raise ValueError(f"{name} must be a placed mjrisk.sim.movers.Movers (or None), got {type(movers).__name__}")
    if movers.maze is None:
        raise ValueError(f"{name} have not been placed: call {name}.reset(rng, maze) (or placed) first")
    if movers.state.n != 1:
        raise ValueError(f"{name} must hold one copy (the movers as they stand now), got {movers.state.n}; "
                         "take copies of one copy's state instead")
    if tuple(movers.maze.shape) != tuple(maze.shape):
        raise ValueError(f"{name} were placed on a map of shape {movers.maze.shape}, the maze's is {maze.shape}")


def _check_hurry(hurry: object) -> None:
    if not (isinstance(hurry, (int, float, np.integer, np.floating)) and not isinstance(hurry, bool)
            and 0.0 <= hurry < 1.0):
        raise ValueError(f"hurry must be a number >= 0 and < 1, got {hurry!r}")


def plan_ira_movers(maze: Maze | str, delta: float, movers: Movers | None, *, start=None, goal=None,
                    n_waypoints: int = 10, sigma: float = 0.5, radius: float = 0.1, v_max: float = 1.0,
                    goal_radius: float = 1.2, n_polygon: int = 16, alpha: float = 0.5, tol: float = 1e-3,
                    max_iter: int = 30, time_limit: float = 10.0, active_slack: float = 1e-3,
                    hurry: float = 0.0, explain: bool = True) -> IRAResult:
    """[`plan_ira`][mjrisk.plan.ira.plan_ira] with ``movers`` (placed, one copy: as they stand now; ``None`` or
    none for the static map) as time-indexed boxes: waypoint ``t`` keeps outside each mover's box at time ``t`` (see
    the module docstring). Solved once, from the movers' state now; the options are ``plan_ira``'s.

    ``allocation`` is ``(N, J + M)``: ``constraint_names`` are ``plan_ira``'s (walls, boundary), then ``mover_0 ..``;
    its sum, walls and movers, is at most ``delta``. Without movers the result is ``plan_ira``'s. ``hurry`` (default
    0, ``plan_ira``'s objective) weighs step ``t``'s length by ``1 + hurry * t / N``: of paths about as short, the one
    that moves first (``cost`` stays the unweighted length). An infeasible first MILP says which cause holds: the
    walls' (as ``plan_ira``), a mover predicted over the whole goal region at the last step or over every first
    step, or the movers that block the path the walls alone allow (``explain=False``: plain ``"infeasible"``,
    without the extra MILP of the walls alone that tells them apart)."""
    maze = as_maze(maze, "maze", start=start, goal=goal)
    _check_arguments(delta=delta, sigma=sigma, radius=radius, v_max=v_max, goal_radius=goal_radius,
                     n_polygon=n_polygon, alpha=alpha, tol=tol, max_iter=max_iter, time_limit=time_limit,
                     active_slack=active_slack, n_waypoints=n_waypoints)
    _check_hurry(hurry)
    _check_movers(movers, maze)
    prob, start = problem_of(maze, start, goal, n_waypoints=n_waypoints, radius=radius, v_max=v_max,
                             goal_radius=goal_radius, n_polygon=n_polygon)
    mp = _MoverProblem(prob, movers, sigma, hurry)

    def why(margins: np.ndarray) -> str:
        return _why_infeasible_movers(mp, margins, time_limit) if explain else ""

    return allocate_risk(mp, delta, start, scale=mp.scale, why_infeasible=why, alpha=alpha, tol=tol,
                         max_iter=max_iter, time_limit=time_limit, active_slack=active_slack)


# ---------------------------------------------------------------------- receding horizon
#: The options of ``plan_ira_movers`` that ``receding_horizon_ira`` passes on, with their defaults there.
_OPTIONS = {name: p.default for name, p in inspect.signature(plan_ira_movers).parameters.items()
            if p.kind is p.KEYWORD_ONLY and name not in ("start", "goal", "n_waypoints", "explain")}
_OPTIONS["hurry"] = RECEDING_HURRY


def receding_horizon_ira(maze: Maze | str, delta: float, movers: Movers | None, *, replan_every: int = 1,
                         horizon: int = 10, goal=None, budget: str = "remaining",
                         **options) -> RecedingHorizonController:
    """A point-mass [`simulate`][mjrisk.plan.closed_loop.simulate] controller that, for each execution, re-solves
    [`plan_ira_movers`][mjrisk.plan.ira_movers.plan_ira_movers] (``horizon`` waypoints, the last in the goal region)
    every ``replan_every`` steps (steps 0, k, 2k, ...) from the execution's observed position and its observed
    movers ([`observed_movers`][mjrisk.plan.receding.observed_movers]), and steers to the latest plan's next
    waypoint (as [`waypoint_tracker`][mjrisk.plan.closed_loop.waypoint_tracker]). A re-solve that fails
    (infeasible, time limit) keeps the previous plan; an execution with none yet stands still. ``options``:
    ``plan_ira_movers``'s (``sigma``, ``radius``, ``v_max``, ``max_iter``, ``time_limit``, ...), the same for every
    decision; ``hurry`` defaults to [`RECEDING_HURRY`][mjrisk.plan.ira_movers.RECEDING_HURRY] here. ``movers``: the
    scene's (placed, one copy), for their specs and map; ``goal``: the map's by default (run ``simulate`` with the
    ``goal_radius`` of the options, 1.2 by default, so that a plan's end is where an execution ends).

    ``budget="remaining"`` (default): each re-solve gets ``delta`` minus the risk the execution has spent, the
    allocation of every waypoint it has reached under the plan it tracked, so by Boole's bound the whole
    execution's allocated risk stays <= ``delta`` (what the closed-loop scorer measures, a union over the whole
    execution), conditional, as every plan, on the model's forecast and on touches at waypoints (not between);
    uncounted: standing still before a first plan, and a kept plan's last waypoint held beyond its horizon
    (counted at that waypoint's share). A budget spent to ``1e-9 delta`` or less keeps the plan without solving.
    ``budget="delta"``: ``delta`` every time: each plan is bounded, the execution is not.

    Cost: one IRA (up to ``max_iter`` MILPs) per live execution per decision, in Python, one after another: for
    ``R`` executions of ``T`` steps about ``R T / replan_every`` solves. Each solve's wall time is logged
    (``solve_times``; ``decisions``)."""
    maze = as_maze(maze, "maze", goal=goal)
    options = {"hurry": RECEDING_HURRY, **options}
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        hint = "; the waypoints are horizon=" if unknown[0] == "n_waypoints" else ""
        raise ValueError(f"{unknown[0]} is not an option of receding_horizon_ira (options: {', '.join(_OPTIONS)})"
                         + hint)
    _check_arguments(**{**_OPTIONS, **options, "delta": delta, "n_waypoints": whole(horizon, "horizon", 1)})
    _check_hurry(options["hurry"])
    replan_every = whole(replan_every, "replan_every", 1)
    if replan_every > horizon:
        raise ValueError(f"replan_every must be at most horizon ({horizon}), or plans run out; got {replan_every}")
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {', '.join(BUDGETS)}, got {budget!r}")
    _check_movers(movers, maze)
    goal = maze.goal if goal is None else goal
    maze.check_point(goal, what="goal")

    def replan(pos: np.ndarray, left: float, now: Movers | None) -> Replan:
        try:
            result = plan_ira_movers(maze, left, now, start=pos, goal=goal, n_waypoints=horizon, explain=False,
                                     **options)
        except MazeError as err:  # the observed position, say, within the radius of a wall it has not touched
            result = IRAResult(f"error: {err}", None, None, [], math.nan, 0, 0.0, 0.0, float(left))
        if not result.success:
            return Replan(result.status, result=result)
        return Replan(result.status, result.waypoints, result.allocation.sum(axis=1), result)

    n = 0 if movers is None else len(movers.specs)
    name = "receding-horizon IRA"
    return receding_controller(replan, delta, movers, replan_every=replan_every, budget=budget, name=name,
                               description=f"{name} (Delta = {delta:g}, {budget} budget, {horizon} waypoints, "
                                           f"re-solved every {replan_every} steps among {n} movers)")
