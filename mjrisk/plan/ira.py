"""IRA: Iterative Risk Allocation (Ono & Williams 2008) over a chance-constrained MILP path planner
(Blackmore, Ono & Williams 2011), solved with HiGHS through ``scipy.optimize.milp``. The paper's baseline.

Lower stage, one MILP for a fixed risk allocation ``delta_{t,j}`` (waypoint ``t``, constraint ``j``):

- waypoints ``x_0 .. x_N`` (``x_0`` the start), steps ``u_t = x_{t+1} - x_t`` with ``|u_t|_inf <= v_max``
  (the point mass's per-step velocity bound);
- objective: the L2 path length through a polygonal bound ``d_t >= cos(2 pi k / n) u_x + sin(2 pi k / n) u_y``;
- the last waypoint inside the goal region (an inscribed polygon of the goal circle);
- each wall box, grown by the vehicle radius, is avoided per *segment*: binaries pick a face that both of the
  segment's waypoints clear by their margins, so a segment cannot cut a corner; big-M per face from the map;
- the map boundary: each waypoint clears each side by its margin;
- margins ``sigma * Phi^-1(1 - delta_{t,j})`` (position noise that does not accumulate, as the environments'
  risk); Boole's bound: ``sum delta <= Delta``.

Upper stage: start from a uniform allocation; after each MILP, constraints that are not tight give back
risk (``delta <- alpha delta + (1 - alpha) * risk actually used``) and the tight ones share the residual;
stop when the cost changes by less than ``tol``, when no (or every) constraint is tight, or at ``max_iter``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time

import numpy as np
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.stats import norm

from mjrisk.sim.maze import Box, Maze, as_maze

TIE_BREAK = 1e-4


@dataclasses.dataclass(frozen=True)
class IRAResult:
    """The outcome of [`plan_ira`][]. ``waypoints`` is ``None`` unless ``status == "optimal"``."""

    status: str  # "optimal", "infeasible: <why>", "time_limit", or "error: ..."
    waypoints: np.ndarray | None  # (N + 1, 2), from the start
    allocation: np.ndarray | None  # (N, J) risk allocated to each waypoint (1..N) and constraint
    constraint_names: list[str]
    cost: float  # the MILP's (polygonal) path length
    iterations: int
    solve_time_s: float  # total wall time of all MILP solves
    wall_time_s: float  # total planning time
    delta: float

    @property
    def success(self) -> bool:
        return self.status == "optimal"


def _faces(box: Box) -> list[tuple[np.ndarray, float]]:
    """Outward faces of a box as ``(a, b)``: the outside of face ``f`` is ``a . x >= b``."""
    return [(np.array([-1.0, 0.0]), -box.x0), (np.array([1.0, 0.0]), box.x1),
            (np.array([0.0, -1.0]), -box.y0), (np.array([0.0, 1.0]), box.y1)]


class _Problem:
    """Index bookkeeping and the constraint matrices that do not depend on the allocation."""

    def __init__(self, maze: Maze, start, goal, *, n_waypoints: int, radius: float, v_max: float,
                 goal_radius: float, n_polygon: int):
        self.maze, self.n, self.r, self.v_max = maze, n_waypoints, radius, v_max
        self.start, self.goal = np.asarray(start, float), np.asarray(goal, float)
        self.h, self.w = (float(s) for s in maze.shape)
        self.boxes = [Box(b.x0 - radius, b.y0 - radius, b.x1 + radius, b.y1 + radius) for b in maze.wall_boxes()]
        self.faces = [_faces(b) for b in self.boxes]
        self.sides = ["xlo", "xhi", "ylo", "yhi"]
        self.names = [f"wall_{j}" for j in range(len(self.boxes))] + [f"boundary_{s}" for s in self.sides]
        self.n_con = len(self.names)  # constraints per waypoint
        n, nb = self.n, len(self.boxes)
        self.ix = 0  # x_1..x_N: 2N variables
        self.id = 2 * n  # d_0..d_{N-1}
        self.ia = 3 * n  # a_t >= |u_t| per axis (2N): a tiny L1 tie-break, see build()
        self.iz = 5 * n  # z[t, j, f]: N segments x nb boxes x 4 faces
        self.nvar = 5 * n + 4 * n * nb
        self.angles = 2 * math.pi * np.arange(n_polygon) / n_polygon
        self.goal_radius = goal_radius

    def xvar(self, t: int, k: int) -> int:
        return self.ix + 2 * (t - 1) + k  # t >= 1

    def zvar(self, t: int, j: int, f: int) -> int:
        return self.iz + 4 * (len(self.boxes) * t + j) + f

    def build(self, margins: np.ndarray) -> tuple[np.ndarray, list[LinearConstraint], Bounds, np.ndarray]:
        """The MILP for per-waypoint margins ``(N, n_con)`` (rows: waypoints 1..N)."""
        n, nv = self.n, self.nvar
        # The matrix is sparse (a few entries per row), so it is built from triplets: memory grows with the
        # number of rows, not with rows x variables.
        r_idx, c_idx, vals, lo, hi = [], [], [], [], []

        def add(coeffs: dict[int, float], lower: float, upper: float) -> None:
            row = len(lo)
            for i, c in coeffs.items():
                r_idx.append(row)
                c_idx.append(i)
                vals.append(c)
            lo.append(lower)
            hi.append(upper)

        def point(t: int, k: int) -> tuple[dict[int, float], float]:
            """x_t[k] as (coefficients, constant)."""
            return ({}, float(self.start[k])) if t == 0 else ({self.xvar(t, k): 1.0}, 0.0)

        for t in range(n):  # steps: velocity bound and polygonal length
            (c1x, k1x), (c0x, k0x) = point(t + 1, 0), point(t, 0)
            (c1y, k1y), (c0y, k0y) = point(t + 1, 1), point(t, 1)
            for (c1, k1), (c0, k0) in (((c1x, k1x), (c0x, k0x)), ((c1y, k1y), (c0y, k0y))):
                coeffs = dict(c1)
                for i, c in c0.items():
                    coeffs[i] = coeffs.get(i, 0.0) - c
                add(coeffs, -self.v_max - (k1 - k0), self.v_max - (k1 - k0))
                axis = 0 if c1 is c1x else 1
                for sign in (1.0, -1.0):  # a_t >= +-(x_{t+1} - x_t) on this axis
                    row = {self.ia + 2 * t + axis: 1.0}
                    for i, c in coeffs.items():
                        row[i] = row.get(i, 0.0) - sign * c
                    add(row, sign * (k1 - k0), np.inf)
            for th in self.angles:
                cx, sy = math.cos(th), math.sin(th)
                coeffs = {self.id + t: 1.0}
                for i, c in c1x.items():
                    coeffs[i] = coeffs.get(i, 0.0) - cx * c
                for i, c in c0x.items():
                    coeffs[i] = coeffs.get(i, 0.0) + cx * c
                for i, c in c1y.items():
                    coeffs[i] = coeffs.get(i, 0.0) - sy * c
                for i, c in c0y.items():
                    coeffs[i] = coeffs.get(i, 0.0) + sy * c
                add(coeffs, cx * (k1x - k0x) + sy * (k1y - k0y), np.inf)
        # Inscribed in a circle a hair inside the goal radius, so the last waypoint is strictly inside it.
        inscribed = (self.goal_radius - 1e-6) * math.cos(math.pi / len(self.angles))
        for th in self.angles:  # the last waypoint inside the goal region
            cx, sy = math.cos(th), math.sin(th)
            add({self.xvar(n, 0): cx, self.xvar(n, 1): sy}, -np.inf, inscribed + cx * self.goal[0] + sy * self.goal[1])

        corners = np.array([[0, 0], [self.h, 0], [0, self.w], [self.h, self.w]], float)
        for j, faces in enumerate(self.faces):
            for t in range(n):  # segment t: x_t -> x_{t+1}
                add({self.zvar(t, j, f): 1.0 for f in range(4)}, 1.0, np.inf)
                for f, (a, b) in enumerate(faces):
                    for end in (t, t + 1):
                        m = 0.0 if end == 0 else float(margins[end - 1, j])
                        big_m = b + m - float(np.min(corners @ a))  # makes the row vacuous when z = 0
                        if end == 0:  # the start is fixed: the face either holds there or cannot be chosen
                            if a @ self.start < b + m:
                                add({self.zvar(t, j, f): 1.0}, 0.0, 0.0)
                            continue
                        coeffs = {self.xvar(end, 0): a[0], self.xvar(end, 1): a[1], self.zvar(t, j, f): -big_m}
                        add(coeffs, b + m - big_m, np.inf)

        lb, ub = np.full(nv, -np.inf), np.full(nv, np.inf)
        nb = len(self.boxes)
        for t in range(1, n + 1):  # the boundary, as bounds
            m = margins[t - 1, nb:]
            lb[self.xvar(t, 0)], ub[self.xvar(t, 0)] = self.r + m[0], self.h - self.r - m[1]
            lb[self.xvar(t, 1)], ub[self.xvar(t, 1)] = self.r + m[2], self.w - self.r - m[3]
        lb[self.id:self.id + n] = 0.0
        lb[self.ia:self.ia + 2 * n] = 0.0
        lb[self.iz:], ub[self.iz:] = 0.0, 1.0
        integrality = np.zeros(nv)
        integrality[self.iz:] = 1
        cost = np.zeros(nv)
        cost[self.id:self.id + n] = 1.0
        # The polygonal length is flat across each facet, so sideways wiggles can cost nothing; a 1e-4 weight on
        # the L1 length picks the straightest of the equally short paths without changing which is shortest.
        cost[self.ia:self.ia + 2 * n] = TIE_BREAK
        matrix = sparse.csr_array((vals, (r_idx, c_idx)), shape=(len(lo), nv))  # duplicates are summed
        matrix.indices = matrix.indices.astype(np.int32)  # scipy < 1.15 milp: HiGHS wrapper takes int32 only
        matrix.indptr = matrix.indptr.astype(np.int32)
        return cost, [LinearConstraint(matrix, np.array(lo), np.array(hi))], Bounds(lb, ub), integrality

    def slacks(self, x: np.ndarray) -> np.ndarray:
        """For waypoints 1..N ``(N, 2)``: the clearance ``(N, n_con)`` of each constraint (best face per box)."""
        out = np.empty((self.n, self.n_con))
        for j, faces in enumerate(self.faces):
            out[:, j] = np.max(np.stack([x @ a - b for a, b in faces], axis=1), axis=1)
        nb = len(self.boxes)
        out[:, nb + 0] = x[:, 0] - self.r
        out[:, nb + 1] = self.h - self.r - x[:, 0]
        out[:, nb + 2] = x[:, 1] - self.r
        out[:, nb + 3] = self.w - self.r - x[:, 1]
        return out


#: Spacing of the grid [`widest_passage`][] measures clearance on.
PASSAGE_GRID = 0.05


def widest_passage(maze: Maze, start, goal, goal_radius: float, reach: float = 1.0) -> float:
    """The largest clearance ``c`` (distance from a centre to the nearest wall or the map's edge) such that a
    path from a point within ``reach`` per axis of ``start`` (where a first waypoint may be) to a point of the goal
    circle keeps at least ``c`` everywhere: twice it is the width of the route's narrowest passage. Measured on a
    grid of spacing `PASSAGE_GRID` (bisection on ``c``, 4-connected components), 0 where no such path exists."""
    from scipy import ndimage

    h, w = (float(v) for v in maze.shape)
    xs, ys = np.arange(PASSAGE_GRID / 2, h, PASSAGE_GRID), np.arange(PASSAGE_GRID / 2, w, PASSAGE_GRID)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    clear = maze.clearance(np.stack([gx, gy], axis=-1))
    near_start = (np.abs(gx - start[0]) <= reach) & (np.abs(gy - start[1]) <= reach)
    in_goal = np.hypot(gx - goal[0], gy - goal[1]) < goal_radius
    lo, hi = 0.0, float(clear.max())
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        labels, _ = ndimage.label(clear >= mid)
        both = np.intersect1d(labels[near_start], labels[in_goal])
        lo, hi = (mid, hi) if (both > 0).any() else (lo, mid)
    return lo


def _why_infeasible(prob: _Problem, margins: np.ndarray | None = None) -> str:
    """Which cause makes the first MILP infeasible, where it is plain from the problem: walls that enclose the
    start or goal; a route that the waypoints cannot cover; a passage narrower than the first allocation's
    margins ask (``margins`` ``(N, J)``: each waypoint needs its margin plus the radius on both sides); else
    the usual two."""
    from mjrisk.sim.perception import Route

    # Are start and goal region in one free region (cells sharing edges; corners seal)?
    regions = prob.maze.regions()
    h, w = regions.shape
    mine = regions[min(int(prob.start[0]), h - 1), min(int(prob.start[1]), w - 1)]
    goal_regions = {regions[i, j] for i in range(h) for j in range(w) if regions[i, j] >= 0
                    and math.hypot(min(max(prob.goal[0], i), i + 1) - prob.goal[0],
                                   min(max(prob.goal[1], j), j + 1) - prob.goal[1]) < prob.goal_radius}
    if mine not in goal_regions:
        return "the goal region cannot be reached from the start: walls enclose one of them"
    reach = prob.n * prob.v_max  # per axis
    gap = np.abs(prob.goal - prob.start).max() - prob.goal_radius
    if gap > reach:
        return (f"the goal region is {gap:.2f} units away per axis, more than {prob.n} waypoints of at most "
                f"{prob.v_max:g} per axis can cover: raise n_waypoints")
    route = Route(prob.maze, tuple(prob.goal)).geodesic_one(*prob.start) - prob.goal_radius
    if route > math.sqrt(2.0) * reach:
        return (f"the route around the walls is {route:.2f} long to the goal region, more than {prob.n} waypoints "
                f"of at most {prob.v_max:g} per axis can cover: the waypoints cannot reach (raise n_waypoints)")
    if margins is not None:
        need = float(np.min(margins[:, :len(prob.boxes)])) + prob.r if len(prob.boxes) else 0.0
        c = widest_passage(prob.maze, prob.start, prob.goal, prob.goal_radius, prob.v_max)
        if c < need:
            return (f"the first risk allocation (Delta spread evenly over {prob.n} waypoints x {prob.n_con} "
                    f"constraints) asks every waypoint for a wall margin of {need - prob.r:.2f} beyond the radius "
                    f"{prob.r:g} (a passage {2 * need:.2f} wide), and the route's narrowest passage is {2 * c:.2f} "
                    "wide: Delta is too small for this map and noise (more waypoints ask for wider margins)")
    return ("no path of these waypoints meets the margins of the first risk allocation: Delta is too small for "
            "this map and noise, or the waypoints too few for a detour")


def _check_arguments(**kw) -> None:
    """Every argument of [`plan_ira`][] in its range, or a ``ValueError`` naming it."""
    def number(name: str, low: float, high: float = math.inf, *, open_low: bool = True, integer: bool = False):
        v = kw[name]
        ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (v > low if open_low else v >= low) and v < high and (not integer or float(v).is_integer())
        if not ok:
            kind = "an integer" if integer else "a finite number"
            bounds = f"{'>' if open_low else '>='} {low:g}" + (f" and < {high:g}" if high < math.inf else "")
            raise ValueError(f"{name} must be {kind} {bounds}, got {v!r}")

    number("delta", 0.0, 1.0)
    number("alpha", 0.0, 1.0)
    for name in ("sigma", "v_max", "goal_radius", "tol", "time_limit"):
        number(name, 0.0)
    for name in ("radius", "active_slack"):
        number(name, 0.0, open_low=False)
    number("n_polygon", 3, open_low=False, integer=True)  # fewer facets do not bound the goal region
    number("n_waypoints", 1, open_low=False, integer=True)
    number("max_iter", 1, open_low=False, integer=True)


def _interruptible(solve):
    """``solve()``, run where Ctrl-C (and SIGTERM, which the command line turns into it) stops the wait at once:
    HiGHS releases the GIL, so in the main thread the MILP runs in a daemon thread, joined a tenth of a second at a
    time (scipy's ``milp`` takes no interrupt callback; a solve left behind ends at its ``time_limit``, or with
    the process). Elsewhere it is called directly."""
    if threading.current_thread() is not threading.main_thread():
        return solve()
    out: dict = {}

    def run():
        try:
            out["result"] = solve()
        except BaseException as err:  # noqa: BLE001 (handed to the caller's thread)
            out["error"] = err

    worker = threading.Thread(target=run, name="mjrisk-ira-milp", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.1)
    if "error" in out:
        raise out["error"]
    return out["result"]


def plan_ira(maze: Maze | str, delta: float, *, start=None, goal=None, n_waypoints: int = 10, sigma: float = 0.5,
             radius: float = 0.1, v_max: float = 1.0, goal_radius: float = 1.2, n_polygon: int = 16,
             alpha: float = 0.5, tol: float = 1e-3, max_iter: int = 30, time_limit: float = 10.0,
             active_slack: float = 1e-3) -> IRAResult:
    """Plan a path of ``n_waypoints`` steps from ``start`` to ``goal`` whose risk is bounded by ``delta``.

    Defaults match the point mass and the shipped scenes: per-axis step bound 1, vehicle radius 0.1, position
    noise sigma 0.5, the point mass's goal radius 1.2. An infeasible MILP or a time limit is reported in
    ``status`` and never returned as a path.
    """
    maze = as_maze(maze, "maze", start=start, goal=goal)  # a Maze, a shipped maze's name or ASCII text
    _check_arguments(delta=delta, sigma=sigma, radius=radius, v_max=v_max, goal_radius=goal_radius,
                     n_polygon=n_polygon, alpha=alpha, tol=tol, max_iter=max_iter, time_limit=time_limit,
                     active_slack=active_slack, n_waypoints=n_waypoints)
    prob, start = problem_of(maze, start, goal, n_waypoints=n_waypoints, radius=radius, v_max=v_max,
                             goal_radius=goal_radius, n_polygon=n_polygon)
    return allocate_risk(prob, delta, start, scale=sigma, why_infeasible=lambda margins: _why_infeasible(prob, margins),
                         alpha=alpha, tol=tol, max_iter=max_iter, time_limit=time_limit, active_slack=active_slack)


def problem_of(maze: Maze, start, goal, **sizes) -> tuple[_Problem, tuple[float, float]]:
    """The MILP of a path from ``start`` to ``goal`` (default: the map's; both checked free) and the start."""
    start = maze.start if start is None else start
    goal = maze.goal if goal is None else goal
    maze.check_point(start, what="start", radius=sizes["radius"])
    maze.check_point(goal, what="goal")
    return _Problem(maze, start, goal, **sizes), start


def solve_milp(c, cons, bounds, integrality, time_limit: float):
    """One MILP by HiGHS (``scipy.optimize.milp``), interruptible (`_interruptible`)."""
    return _interruptible(functools.partial(milp, c, constraints=cons, bounds=bounds, integrality=integrality,
                                            options={"time_limit": time_limit, "disp": False}))


def allocate_risk(prob, delta: float, start, *, scale, why_infeasible, alpha: float, tol: float, max_iter: int,
                  time_limit: float, active_slack: float) -> IRAResult:
    """IRA's upper stage on ``prob`` (a `_Problem`, or one that adds constraints to it: ``n_waypoints``,
    ``n_con``, ``names``, ``build(margins)`` the MILP and ``slacks(x)`` ``(N, J)``, ``n`` the waypoints
    and ``id`` where the steps' lengths start among the variables): the risk ``delta``
    allocated over waypoints and constraints, each constraint's margin ``scale * Phi^-1(1 - delta_tj)`` (``scale`` a
    number or ``(N, J)``), re-allocated from the inactive constraints to the active ones until the cost settles.
    ``why_infeasible(margins)`` says why a first MILP is infeasible ("" for no reason given)."""
    n = prob.n
    t0 = time.perf_counter()
    alloc = np.full((n, prob.n_con), delta / (n * prob.n_con))
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    solve_time, cost_prev, status, iterations = 0.0, math.inf, "optimal", 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 (reported after the loop)
        margins = scale * norm.ppf(1.0 - np.clip(alloc, 1e-12, 0.5))
        s0 = time.perf_counter()
        res = solve_milp(*prob.build(margins), time_limit)
        solve_time += time.perf_counter() - s0
        if res.status == 2:
            why = why_infeasible(margins) if best is None else ""
            status = "infeasible" + (f": {why}" if why else "")
            break
        if res.status == 1:
            status = "time_limit"
            break
        if res.status != 0 or res.x is None:
            status = f"error: {res.message}"
            break
        x = res.x[: 2 * n].reshape(n, 2)
        cost = float(np.sum(res.x[prob.id:prob.id + n]))
        if best is None or cost <= best[0] + 1e-9:
            best = (cost, x, alloc.copy())
        slack = prob.slacks(x)
        used = norm.sf(slack / scale)  # risk actually taken by each constraint
        active = slack - margins < active_slack
        if abs(cost_prev - cost) < tol or not active.any() or active.all():
            break
        cost_prev = cost
        alloc = np.where(active, alloc, alpha * alloc + (1.0 - alpha) * used)
        alloc[active] += (delta - alloc.sum()) / active.sum()
    wall = time.perf_counter() - t0
    if best is None:  # the first MILP failed: nothing feasible to return
        return IRAResult(status, None, None, prob.names, math.nan, iterations, solve_time, wall, float(delta))
    # A later MILP that fails leaves the best earlier plan, which met its (feasible) allocation.
    cost, x, alloc = best
    waypoints = np.vstack([np.asarray(start, float)[None], x])
    return IRAResult("optimal", waypoints, alloc, prob.names, cost, iterations, solve_time, wall, float(delta))
