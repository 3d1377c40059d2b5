"""A classical risk-bounded planner: the shortest lattice path whose exact paper-way state risk keeps the bound.

No training, any map the point mass can drive: [`plan_lattice`][] searches a lattice of states anchored at the
start (spacing ``1 / cells_per_step`` of the point mass's top speed per step, so each lattice move is one
environment step: a move of at most ``cells_per_step`` nodes along each axis, ``|u|_inf <= 1``), where

- a node is a state the vehicle's disc fits at; its risk is the exact immediate risk ``r_b`` of
  [`mjrisk.risk.state.ExactRisk`][] (the scorer every planner is scored with), counted once per visit as the
  paper's execution risk ``1 - prod(1 - r_b)`` counts every state of a path;
- a move is kept only where the vehicle's disc swept along it clears every wall cell grown by the radius with
  square corners (a slab test: never accepts a move that touches a wall, rejects a few that pass a corner
  closely);
- a path ends at its first state inside the goal circle, and its length counts to where it enters the circle
  ([`mjrisk.plan.paths.distance_to_goal`][]).

The bound ``1 - prod(1 - r_b) <= Delta`` is additive in ``w = -log(1 - r_b)``: ``sum w <= -log(1 - Delta)``. The
search is a Lagrangian relaxation: Dijkstra on ``length + lambda * w``, ``lambda`` found by bisection, the
shortest feasible path of all it drew returned. Every ``lambda`` gives a lower bound on the shortest feasible
lattice path (weak duality), so the result carries its *dual gap*: how much shorter than the returned path the
best lattice path that keeps the bound could be, at most. Where even the least-risk lattice path is over the
bound, the answer is "no certified plan" with that path's risk.

Every returned path is checked by code apart from the search before it is presented as certified: its states
re-scored as [`mjrisk.experiments.evaluation.score_path`][] scores every planner's path (exact state risk <= Delta,
by the shared `immediate_risk`), and its segments sampled densely against the map with
[`Maze.disc_collides`][mjrisk.sim.maze.Maze.disc_collides] (no touch).
The plan is a [`Plan`][mjrisk.plan.planner.Plan] with ``measure="state"``, executed open loop (``actions``:
the velocity of each step) or tracked, as IRA's waypoints are.

Cost as the map grows (nodes ``~ (side * cells_per_step)^2``, moves ``(2 cells_per_step + 1)^2 - 1`` per node,
one Dijkstra per multiplier tried, about 30): ``benchmarks/bench_lattice.py``.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import dijkstra

from mjrisk._io import check_unit
from mjrisk.plan.certify import CERTIFIED, NOT_CERTIFIED
from mjrisk.plan.paths import distance_to_goal
from mjrisk.plan.planner import Plan
from mjrisk.risk.state import DEFAULT_SIGMA, ExactRisk, check_radius, check_sigma, execution_risk
from mjrisk.sim.maze import Maze, as_maze, as_point
from mjrisk.sim.scene import DEFAULT_RADIUS
from mjrisk.sim.vehicles import PointMass

#: Lattice nodes per unit of the point mass's top speed per step (per axis), by default: spacing 0.5.
DEFAULT_CELLS_PER_STEP = 2
#: The most lattice nodes a search may build (a 128 x 128 map at the default spacing is 65,536).
MAX_NODES = 400_000
#: Bisection steps on the multiplier once a feasible and an infeasible one are known.
BISECTIONS = 30
#: The multiplier that stands for "risk only" (length a tie-break): the least-risk path.
LAMBDA_MAX = 1e9
#: The shortest feasible paths of the search that are smoothed ([`_shortcut`][]); the shortest result is returned.
SMOOTHED = 4
#: Points per unit length along each segment for the independent touch check.
CHECK_DENSITY = 50


@dataclasses.dataclass(frozen=True)
class LatticePlan:
    """What [`plan_lattice`][] found: the plan (certified, or "no certified plan" with its reason) and how."""

    plan: Plan
    multiplier: float  # lambda of the returned path (0: the shortest path kept the bound); nan where none
    lower_bound: float  # the best Lagrangian lower bound on the shortest lattice path that keeps the bound
    nodes: int  # lattice states the disc fits at
    edges: int  # moves kept
    searches: int  # Dijkstra runs
    build_time_s: float  # the lattice, its risks and moves
    search_time_s: float  # the multiplier search (its Dijkstra runs), before smoothing and the re-check

    @property
    def dual_gap(self) -> float:
        """Returned length minus the lower bound (>= 0; 0: no lattice path that keeps the bound is shorter).
        ``nan`` without a certified state plan (a closed-loop plan's bound is another measure's)."""
        if not (self.plan.certified and self.plan.measure == "state" and math.isfinite(self.lower_bound)):
            return math.nan
        return max(self.plan.distance - self.lower_bound, 0.0)

    def __str__(self) -> str:
        gap = f", dual gap {self.dual_gap:.3f}" if math.isfinite(self.dual_gap) else ""
        return (f"lattice: {self.plan}{gap} ({self.nodes:,} nodes, {self.edges:,} moves, {self.searches} searches, "
                f"{self.plan.wall_time_s * 1e3:.0f} ms)")


class _Lattice:
    """The states, their risks and the kept moves of one (map, start, spacing, radius, sigma)."""

    def __init__(self, maze: Maze, start: tuple[float, float], *, spacing: float, reach: int, radius: float,
                 sigma: float):
        h, w = (float(s) for s in maze.shape)
        sx, sy = start
        i = np.arange(math.ceil(-sx / spacing), math.floor((h - sx) / spacing) + 1)
        j = np.arange(math.ceil(-sy / spacing), math.floor((w - sy) / spacing) + 1)
        if len(i) * len(j) > MAX_NODES:
            raise ValueError(f"the lattice would have {len(i) * len(j):,} nodes, more than {MAX_NODES:,}: use fewer "
                             f"cells_per_step (spacing {spacing:g} on a {maze.shape[0]} x {maze.shape[1]} map)")
        gi, gj = np.meshgrid(i, j, indexing="ij")
        xy = np.stack([sx + gi.ravel() * spacing, sy + gj.ravel() * spacing], axis=1)
        xy[gi.ravel() == 0, 0], xy[gj.ravel() == 0, 1] = sx, sy  # the start exactly, not start + 0 * spacing
        fits = ~maze.disc_collides(xy, radius)
        self.shape, self.spacing = (len(i), len(j)), spacing
        self.index = -np.ones(self.shape, dtype=np.int64)  # grid cell -> node id, -1 where the disc does not fit
        self.index.ravel()[np.nonzero(fits)[0]] = np.arange(int(fits.sum()))
        self.xy = xy[fits]
        self.start = int(self.index[-i[0], -j[0]])
        self._risk_fn = ExactRisk(maze, radius=radius, sigma=sigma)
        self.weight = self.weights_at(self.xy)  # inf where the risk is 1
        cells = np.argwhere(maze.walls).astype(np.float64)  # (C, 2): wall cell corners (x0, y0), unit size
        self.grown = np.concatenate([cells - radius, cells + 1.0 + radius], axis=1)  # (C, 4) x0, y0, x1, y1
        self.src, self.dst = self._moves(reach)

    def weights_at(self, positions: np.ndarray) -> np.ndarray:
        """``-log(1 - r_b)`` at any positions ``(B, 2)`` (inf where the risk is 1)."""
        with np.errstate(divide="ignore"):
            return -np.log1p(-np.clip(self._risk_fn(positions), 0.0, 1.0))

    def _moves(self, reach: int) -> tuple[np.ndarray, np.ndarray]:
        """Every move of at most ``reach`` nodes per axis between two nodes whose swept disc clears the walls."""
        grown = self.grown
        ni, nj = self.shape
        src_all, dst_all = [], []
        for di in range(-reach, reach + 1):
            for dj in range(-reach, reach + 1):
                if di == 0 and dj == 0:
                    continue
                i0, i1, j0, j1 = max(0, -di), ni - max(0, di), max(0, -dj), nj - max(0, dj)
                if i1 <= i0 or j1 <= j0:
                    continue
                a = self.index[i0:i1, j0:j1].ravel()
                b = self.index[i0 + di:i1 + di, j0 + dj:j1 + dj].ravel()
                keep = (a >= 0) & (b >= 0)
                a, b = a[keep], b[keep]
                if len(a) and len(grown):
                    clear = ~_segments_hit_boxes(self.xy[a], self.xy[b], grown)
                    a, b = a[clear], b[clear]
                src_all.append(a)
                dst_all.append(b)
        return np.concatenate(src_all), np.concatenate(dst_all)


def _segments_hit_boxes(p: np.ndarray, q: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Whether each segment ``p[k] -> q[k]`` meets any box ``(x0, y0, x1, y1)`` (closed; slab clipping).
    Only boxes that overlap the segment's bounding box are tested, a block of segments at a time."""
    hit = np.zeros(len(p), dtype=bool)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    block = max(1, 4_000_000 // max(len(boxes), 1))
    for s in range(0, len(p), block):
        e = slice(s, s + block)
        near = ((boxes[None, :, 0] <= hi[e, None, 0]) & (boxes[None, :, 2] >= lo[e, None, 0])
                & (boxes[None, :, 1] <= hi[e, None, 1]) & (boxes[None, :, 3] >= lo[e, None, 1]))
        k, c = np.nonzero(near)
        if not len(k):
            continue
        k = k + s
        d = q[k] - p[k]
        t0, t1 = np.zeros(len(k)), np.ones(len(k))
        for axis in (0, 1):
            lo_b, hi_b = boxes[c, axis], boxes[c, axis + 2]
            da, pa = d[:, axis], p[k, axis]
            moving = da != 0.0
            with np.errstate(divide="ignore", invalid="ignore"):
                ta, tb = (lo_b - pa) / da, (hi_b - pa) / da
            enter = np.where(moving, np.minimum(ta, tb), np.where((pa >= lo_b) & (pa <= hi_b), -np.inf, np.inf))
            leave = np.where(moving, np.maximum(ta, tb), np.where((pa >= lo_b) & (pa <= hi_b), np.inf, -np.inf))
            t0, t1 = np.maximum(t0, enter), np.minimum(t1, leave)
        hit[k[t0 <= t1]] = True
    return hit


def checked(maze, delta, start, goal, goal_radius, sigma, radius, cells_per_step) -> tuple:
    """A lattice planner's arguments, each checked (a ``ValueError`` or ``MazeError`` naming it): ``(maze with its
    start and goal, delta, goal_radius, sigma, radius)``."""
    maze = as_maze(maze, "maze", start=start, goal=goal)
    delta = check_unit(delta, "delta", "the risk bound")
    goal_radius = PointMass.default_goal_radius if goal_radius is None else goal_radius
    if not (isinstance(goal_radius, (int, float)) and not isinstance(goal_radius, bool)
            and math.isfinite(goal_radius) and goal_radius > 0.0):
        raise ValueError(f"goal_radius must be a positive finite number, got {goal_radius!r}")
    sigma, radius = check_sigma(sigma), check_radius(radius)
    if isinstance(cells_per_step, bool) or not isinstance(cells_per_step, (int, np.integer)) \
            or not 1 <= cells_per_step <= 8:
        raise ValueError(f"cells_per_step must be an integer in [1, 8], got {cells_per_step!r}")
    maze.check_point(as_point(maze.start, "start"), what="start", radius=radius)
    return maze, delta, float(goal_radius), sigma, radius


def plan_lattice(maze: Maze | str, delta: float, *, start=None, goal=None, goal_radius: float | None = None,
                 sigma: float = DEFAULT_SIGMA, radius: float = DEFAULT_RADIUS,
                 cells_per_step: int = DEFAULT_CELLS_PER_STEP, smooth: bool = True,
                 least_risk: bool = False) -> LatticePlan:
    """The shortest lattice path from ``start`` to the goal circle whose exact state risk is at most ``delta``
    (module docstring), for the point mass; ``maze`` a [`Maze`][mjrisk.sim.maze.Maze], a shipped map's name or
    ASCII text, with its own start and goal unless given. ``goal_radius`` defaults to the point mass's 1.2,
    ``sigma`` and ``radius`` to the environments' risk noise and vehicle. ``cells_per_step`` sets the spacing
    (``1 / cells_per_step``): finer finds shorter paths at ``~ cells_per_step^4`` the cost.

    Returns a [`LatticePlan`][]: its ``plan`` is certified (its states re-scored and its segments re-checked
    apart from the search), or ``"no certified plan"`` with the reason (no lattice state in the goal circle
    reachable from the start, or the least-risk path over ``delta``). ``least_risk``: the least-risk lattice path
    instead of the shortest within ``delta`` (still certified only where it keeps ``delta``; the most careful try
    of a closed-loop search, [`mjrisk.plan.tracked`][])."""
    t0 = time.perf_counter()
    maze, delta, goal_radius, sigma, radius = checked(maze, delta, start, goal, goal_radius, sigma, radius,
                                                      cells_per_step)
    start, goal = maze.start, maze.goal
    lat = _Lattice(maze, start, spacing=1.0 / int(cells_per_step), reach=int(cells_per_step), radius=radius,
                   sigma=sigma)
    built = time.perf_counter()
    search = _Search(lat, goal, float(goal_radius), budget=-math.log1p(-delta) if delta < 1.0 else math.inf)
    found, why = search.run(least_risk)
    searched = time.perf_counter()

    def result(plan: Plan, multiplier: float) -> LatticePlan:
        return LatticePlan(plan, multiplier, search.multipliers.lower_bound, len(lat.xy), len(lat.src),
                           search.multipliers.runs,
                           built - t0, searched - built)

    common = dict(delta=delta, goal=goal, goal_radius=float(goal_radius), measure="state", maze=maze)
    if not found:
        empty = np.array([start], dtype=np.float64)
        return result(Plan(positions=empty, actions=np.zeros((0, 2)), risks=np.zeros(0), success=False,
                           wall_time_s=time.perf_counter() - t0, status=NOT_CERTIFIED, reason=why, **common),
                      math.nan)
    best = None  # (distance, positions, multiplier): the shortest of the smoothed candidates
    smooth = smooth and not least_risk  # pulled tight, the least-risk path would spend the whole budget
    for nodes, multiplier in found[:SMOOTHED if smooth else 1]:
        positions = lat.xy[nodes]
        positions[0] = start
        if smooth:
            positions = _shortcut(positions, lat, search.budget, search.in_goal_of)
        d = distance_to_goal(positions, goal, goal_radius)
        if best is None or d < best[0]:
            best = (d, positions, multiplier)
    _, positions, multiplier = best
    plan_risks, status, why = _check(maze, positions, delta, goal, float(goal_radius), sigma, radius)
    risk = execution_risk(plan_risks)
    return result(Plan(positions=positions, actions=np.diff(positions, axis=0), risks=plan_risks, success=True,
                       wall_time_s=time.perf_counter() - t0, risk=risk, risk_upper=risk, status=status, reason=why,
                       **common), multiplier)


#: The most states a shortcut replaces at once ([`_shortcut`][]).
SHORTCUT_WINDOW = 24


def _shortcut(positions: np.ndarray, lat: _Lattice, budget: float, in_goal) -> np.ndarray:
    """The path pulled tight within the budget: states ``i+1 .. j-1`` replaced by the straight line from state
    ``i`` to ``j`` in as few steps as the speed allows, where its swept disc clears the walls, it is shorter,
    and the path's ``sum w`` stays within ``budget``; the farthest ``j`` first, passes until none is taken.
    The lattice's search leaves slack under the bound that this spends on a shorter path."""
    p = [tuple(x) for x in positions]
    w = lat.weights_at(np.array(p[1:])).tolist() if len(p) > 1 else []
    total = sum(w)
    changed = True
    while changed:
        changed = False
        i = 0
        while i < len(p) - 2:
            for j in range(min(len(p) - 1, i + SHORTCUT_WINDOW), i + 1, -1):
                a, b = np.array(p[i]), np.array(p[j])
                n = max(1, math.ceil(float(np.abs(b - a).max()) - 1e-9))
                old = float(np.hypot(*np.diff(np.array(p[i:j + 1]), axis=0).T).sum())
                if float(np.hypot(*(b - a))) >= old - 1e-9:
                    continue
                if _segments_hit_boxes(a[None], b[None], lat.grown)[0]:
                    continue
                q = a + np.arange(1, n + 1)[:, None] / n * (b - a)
                q[-1] = b
                if in_goal(q[:-1]).any():
                    continue  # the path would end on the way: kept simple, every state before the last outside
                wq = lat.weights_at(q).tolist()
                new_total = total - sum(w[i:j]) + sum(wq)
                if new_total <= budget:
                    p[i + 1:j] = [tuple(x) for x in q[:-1]]
                    w[i:j] = wq
                    total = new_total
                    changed = True
                    break
            i += 1
    return np.array(p)


def _check(maze: Maze, positions: np.ndarray, delta: float, goal, goal_radius: float, sigma: float,
           radius: float) -> tuple[np.ndarray, str, str]:
    """The path re-scored apart from the search, the way `score_path` scores every planner's path: the states up
    to the first inside the goal circle, their exact risk by the shared scorer (`immediate_risk`), and a dense
    touch check of every segment."""
    from mjrisk.plan.paths import goal_entry
    from mjrisk.risk.state import immediate_risk

    entry = goal_entry(positions, goal, goal_radius)
    end = entry[0] if entry is not None else len(positions) - 1
    risks = immediate_risk(maze, positions[1:end + 1], sigma=sigma, radius=radius) if end > 0 else np.zeros(0)
    seg = np.diff(positions, axis=0)
    n = max(2, int(math.ceil(CHECK_DENSITY * float(np.abs(seg).max(initial=0.0)))) + 1)
    dense = (positions[:-1, None, :] + np.linspace(0.0, 1.0, n)[None, :, None] * seg[:, None, :]).reshape(-1, 2)
    if maze.disc_collides(dense, radius).any():
        return risks, NOT_CERTIFIED, "the re-check found a segment that touches a wall"
    if entry is None:
        return risks, NOT_CERTIFIED, "the re-check found that the path does not enter the goal circle"
    risk = execution_risk(risks)
    if risk > delta:
        return risks, NOT_CERTIFIED, f"the re-scored state risk {risk:.4g} is over Delta {delta:g}"
    return risks, CERTIFIED, ""


class _Search:
    """Dijkstra on ``length + lambda * w`` over the lattice, the multiplier searched (module docstring)."""

    def __init__(self, lat: _Lattice, goal, goal_radius: float, budget: float):
        self.lat, self.budget = lat, budget
        self.multipliers = MultiplierSearch(self._shortest, budget)
        g = np.asarray(goal, dtype=np.float64)
        self.in_goal = np.hypot(lat.xy[:, 0] - g[0], lat.xy[:, 1] - g[1]) < goal_radius
        src, dst = lat.src, lat.dst
        finite = np.isfinite(lat.weight[dst]) & ~self.in_goal[src]  # a path ends at its first state in the goal
        self.src, self.dst = src[finite], dst[finite]
        length = np.hypot(*(lat.xy[self.dst] - lat.xy[self.src]).T)
        into = self.in_goal[self.dst]  # the move that enters: its length up to the circle
        if into.any():
            a, d = lat.xy[self.src[into]] - g, lat.xy[self.dst[into]] - lat.xy[self.src[into]]
            qa, qb, qc = (d * d).sum(1), 2.0 * (a * d).sum(1), (a * a).sum(1) - goal_radius**2
            t = (-qb - np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
            length[into] = np.clip(t, 0.0, 1.0) * np.sqrt(qa)
        self.length, self.w = length, lat.weight[self.dst]
        self.goals = np.nonzero(self.in_goal)[0]
        self._goal, self._goal_radius = g, goal_radius

    def in_goal_of(self, positions: np.ndarray) -> np.ndarray:
        """Whether each position ``(B, 2)`` is inside the goal circle."""
        return np.hypot(positions[:, 0] - self._goal[0], positions[:, 1] - self._goal[1]) < self._goal_radius

    def _shortest(self, lam: float, length_scale: float = 1.0):
        """The path minimising ``length_scale * length + lam * w``: ``(nodes, length, sum w)`` or ``None``."""
        n = len(self.lat.xy)
        cost = length_scale * self.length + lam * self.w
        cost = np.maximum(cost, 1e-12)  # csgraph drops explicit zeros; every move has a cost above 0
        graph = sparse.csr_matrix((cost, (self.src, self.dst)), shape=(n, n))
        dist, pred = dijkstra(graph, indices=self.lat.start, return_predecessors=True)
        reached = self.goals[np.isfinite(dist[self.goals])]
        if not len(reached):
            return None
        end = int(reached[np.argmin(dist[reached])])
        nodes = [end]
        while nodes[-1] != self.lat.start:
            nodes.append(int(pred[nodes[-1]]))
        nodes = np.array(nodes[::-1])
        moves = self._moves_of(nodes)
        return nodes, float(self.length[moves].sum()), float(self.w[moves].sum())

    def _moves_of(self, nodes: np.ndarray) -> np.ndarray:
        key = self.src.astype(np.int64) * len(self.lat.xy) + self.dst
        order = np.argsort(key)
        want = nodes[:-1].astype(np.int64) * len(self.lat.xy) + nodes[1:]
        return order[np.searchsorted(key[order], want)]

    def run(self, least_risk: bool = False) -> tuple[list[tuple[np.ndarray, float]], str]:
        """The feasible paths the search drew, shortest first, each with its multiplier; or ``[]`` and why."""
        if self.lat.start in set(self.goals.tolist()):
            return [(np.array([self.lat.start]), 0.0)], ""
        if not len(self.goals):
            return [], "no lattice state fits in the goal circle (a finer cells_per_step may)"
        return self.multipliers.run(least_risk)


class MultiplierSearch:
    """The Lagrangian relaxation of ``min length s.t. sum w <= budget`` over any path family with a solver
    ``shortest(lam, length_scale) -> (path, length, sum w)`` of ``length_scale * length + lam * w`` (or ``None``
    where no path reaches the goal): ``lam = 0`` first (optimal where it keeps the budget), the least-risk path
    (``lam = 1``, ``length_scale = 1 / LAMBDA_MAX``) to know whether any path keeps it, then ``lam`` grown by 4
    until a path keeps it and bisected `BISECTIONS` times. ``lower_bound``: the best of ``length + lam (w -
    budget)`` over the multipliers tried (weak duality: no path that keeps the budget is shorter)."""

    def __init__(self, shortest, budget: float):
        self.shortest, self.budget, self.runs = shortest, budget, 0
        self.lower_bound = -math.inf

    def _solve(self, lam: float, length_scale: float = 1.0):
        self.runs += 1
        return self.shortest(lam, length_scale)

    def _bound(self, lam: float, length: float, w: float) -> None:
        if lam == 0.0 or math.isfinite(self.budget):  # lambda = 0: the shortest path of all bounds every one
            self.lower_bound = max(self.lower_bound, length + (lam * (w - self.budget) if lam else 0.0))

    def run(self, least_risk: bool = False) -> tuple[list[tuple[object, float]], str]:
        """The paths that keep the budget the search drew, shortest first, each with its multiplier; or ``[]`` and
        why none does. ``least_risk``: the least-risk path alone, whatever the budget."""
        if least_risk:
            safest = self._solve(1.0, 1.0 / LAMBDA_MAX)
            if safest is None:
                return [], "no lattice path from the start reaches the goal circle"
            return [(safest[0], LAMBDA_MAX)], ""
        first = self._solve(0.0)
        if first is None:
            return [], "no lattice path from the start reaches the goal circle"
        self._bound(0.0, first[1], first[2])
        if first[2] <= self.budget:
            return [(first[0], 0.0)], ""
        safest = self._solve(1.0, 1.0 / LAMBDA_MAX)
        if safest[2] > self.budget:
            return [], (f"the least-risk lattice path has state risk {-math.expm1(-safest[2]):.4g}, over Delta "
                        f"{-math.expm1(-self.budget):g}")
        feasible = {_key(safest[0]): (safest[1], LAMBDA_MAX, safest[0])}
        lo, hi = 0.0, LAMBDA_MAX  # lo infeasible, hi feasible
        lam = max(first[1], 1.0) / max(first[2], 1e-12)  # where risk and length trade at the same scale
        for _ in range(BISECTIONS + 20):
            if hi - lo <= 1e-9 * hi:
                break
            found = self._solve(lam)
            self._bound(lam, found[1], found[2])
            if found[2] <= self.budget:
                hi = lam
                feasible.setdefault(_key(found[0]), (found[1], lam, found[0]))
            else:
                lo = lam
            lam = 0.5 * (lo + hi) if hi < LAMBDA_MAX else 4.0 * lo  # grow until feasible, then bisect
        ranked = sorted(feasible.values(), key=lambda v: v[0])
        return [(path, lam) for _, lam, path in ranked], ""


def _key(path) -> bytes:
    return np.asarray(path).tobytes()
