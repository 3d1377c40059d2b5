"""What a map-conditioned policy sees of a map it may never have met: range readings and a route.

- **Range readings** (a lidar): ``rays`` distances from the vehicle's centre to the nearest wall along directions
  ``2 pi k / rays`` in the world frame, cut at ``max_range``. The environment casts them with MuJoCo
  (``mujoco.mj_multiRay`` against the wall geoms, [`Lidar.mujoco`][]); the batched planners cast the same rays
  against the same wall boxes in numpy ([`Lidar.numpy`][], a slab test), and a test holds the two equal.
- **A route** ([`Route`][]): the shortest path over the map's free cells to the goal (8-connected, a diagonal
  only where both cells beside it are free, so it never cuts a wall's corner), computed once per map and goal.
  The policy sees the point ``lookahead`` cells ahead on it, relative to the vehicle; the environment's reward is
  the route's length from the vehicle (a geodesic distance), so reward and route agree where walls stand between
  the vehicle and the goal. A global route as an input is what lifted lidar navigation on unseen maps from
  91.5 % to 98.9 % success in "Beyond Specialization" (2026); the route knows nothing of risk: keeping the bound
  is the policy's (and the certificate's) part.

Both are computed from the wall boxes every other consumer shares ([`mjrisk.sim.maze.Maze.wall_boxes`][]).
"""

from __future__ import annotations

import functools
import heapq
import math

import mujoco
import numpy as np

from mjrisk.sim.maze import Maze

DEFAULT_RAYS = 16
DEFAULT_RANGE = 4.0
DEFAULT_LOOKAHEAD = 3
_DIAGONAL = math.sqrt(2.0)


def _boxes(maze: Maze) -> np.ndarray:
    """The wall boxes and the four boundary boxes ``(K, 4)``: ``x0, y0, x1, y1``."""
    boundary = np.array([tuple(b) for b in maze.boundary_boxes().values()], dtype=np.float64)
    return np.concatenate([maze.wall_array(), boundary])


class Lidar:
    """``rays`` range readings in the world frame, cut at ``max_range``, against the walls of ``maze``."""

    def __init__(self, maze: Maze, *, rays: int = DEFAULT_RAYS, max_range: float = DEFAULT_RANGE):
        if isinstance(rays, bool) or not isinstance(rays, (int, np.integer)) or not 3 <= rays <= 256:
            raise ValueError(f"rays must be an integer in [3, 256], got {rays!r}")
        if not (isinstance(max_range, (int, float)) and math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"ray_range must be a finite number > 0, got {max_range!r}")
        self.rays, self.max_range = int(rays), float(max_range)
        angles = 2.0 * np.pi * np.arange(self.rays) / self.rays
        self.directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (R, 2)
        self._boxes = _boxes(maze)
        with np.errstate(divide="ignore"):
            self._inv = 1.0 / self.directions  # +-inf along an axis: the slab test handles it
        self._vec3 = np.concatenate([self.directions, np.zeros((self.rays, 1))], axis=1).ravel()
        self._geomid = np.zeros(self.rays, dtype=np.int32)
        self._dist = np.zeros(self.rays, dtype=np.float64)

    def on(self, maze: Maze) -> Lidar:
        """The same rays against the walls of another map (what a new map per episode needs)."""
        other = object.__new__(Lidar)
        other.__dict__.update(self.__dict__)
        other._boxes = _boxes(maze)
        other._geomid, other._dist = np.zeros_like(self._geomid), np.zeros_like(self._dist)
        return other

    def numpy(self, positions: np.ndarray, *, movers=None) -> np.ndarray:
        """Readings ``(B, R)`` from positions ``(B, 2)``: the nearest entry of each ray into a wall box, or into a
        mover where ``movers = (centres (B, M, 2), disc (M,), sizes (M, 2))`` gives each vehicle's (a disc's radius
        in ``sizes[:, 0]``, a box's half sizes), as MuJoCo's rays meet the movers' bodies."""
        t = self._walls(np.asarray(positions, dtype=np.float64).reshape(-1, 2))
        if movers is not None:
            t = np.minimum(t, self._movers(np.asarray(positions, dtype=np.float64).reshape(-1, 2), *movers))
        return np.minimum(t, self.max_range)

    def _movers(self, p: np.ndarray, centres: np.ndarray, disc, sizes) -> np.ndarray:
        """The distance along each ray ``(B, R)`` to the nearest mover (``inf`` where it meets none)."""
        disc, sizes = np.asarray(disc, dtype=bool), np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        rel = np.asarray(centres, dtype=np.float64) - p[:, None, :]  # (B, M, 2) from the vehicle
        u = self.directions  # (R, 2)
        t = np.full((len(p), self.rays), np.inf)
        if disc.any():  # |t u - c|^2 = R^2: t = u.c - sqrt((u.c)^2 - |c|^2 + R^2), the nearer root ahead
            c = rel[:, disc]
            along = np.einsum("rk,bmk->brm", u, c)
            gap = along ** 2 - np.einsum("bmk,bmk->bm", c, c)[:, None, :] + sizes[disc, 0][None, None, :] ** 2
            with np.errstate(invalid="ignore"):
                root = np.sqrt(gap)
            near, far = along - root, along + root
            hit = (gap >= 0.0) & (far >= 0.0)  # from inside a mover a ray meets its far side, as MuJoCo's do
            t = np.minimum(t, np.where(hit, np.where(near >= 0.0, near, far), np.inf).min(axis=2))
        if (~disc).any():  # the slab test against each vehicle's boxes, from inside one to its far side
            c, half = rel[:, ~disc], sizes[~disc][None]
            near, far, hit = self._slabs(c - half, c + half)
            t = np.minimum(t, np.where(hit, np.where(near >= 0.0, near, far), np.inf).min(axis=2))
        return t

    def _walls(self, p: np.ndarray) -> np.ndarray:
        """The distance along each ray ``(B, R)`` to the nearest wall box (``inf`` where it meets none)."""
        b = self._boxes
        near, _, hit = self._slabs(b[None, :, :2] - p[:, None, :], b[None, :, 2:] - p[:, None, :])
        return np.where(hit, np.maximum(near, 0.0), np.inf).min(axis=2)

    def _slabs(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each ray against boxes ``[lo, hi]`` given relative to each vehicle (``(B, K, 2)`` or broadcasting to it):
        the entry and exit distances and whether the ray meets the box ahead, ``(B, R, K)`` each."""
        inv = self._inv[None, :, None, :]  # (1, R, 1, 2): +-inf along an axis
        with np.errstate(invalid="ignore"):  # 0 * inf where a ray runs along a box's face: treated as a miss
            tx0, tx1 = lo[:, None, :, 0] * inv[..., 0], hi[:, None, :, 0] * inv[..., 0]
            ty0, ty1 = lo[:, None, :, 1] * inv[..., 1], hi[:, None, :, 1] * inv[..., 1]
            near = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            hit = (far >= np.maximum(near, 0.0)) & np.isfinite(near)
        return near, far, hit

    def mujoco(self, model: mujoco.MjModel, data: mujoco.MjData, position, height: float, exclude_body: int
               ) -> np.ndarray:
        """Readings ``(R,)`` cast by MuJoCo from ``position`` at ``height`` (above the floor, below the walls' tops),
        ignoring the vehicle's body ``exclude_body``."""
        pnt = np.array([position[0], position[1], height], dtype=np.float64)
        try:  # mujoco >= 3.4 takes the normals' buffer
            mujoco.mj_multiRay(model, data, pnt, self._vec3, None, 1, exclude_body, self._geomid, self._dist, None,
                               self.rays, self.max_range)
        except TypeError:
            mujoco.mj_multiRay(model, data, pnt, self._vec3, None, 1, exclude_body, self._geomid, self._dist,
                               self.rays, self.max_range)
        return np.where(self._geomid >= 0, np.minimum(self._dist, self.max_range), self.max_range)


@functools.lru_cache(maxsize=64)
def _centres(h: int, w: int) -> np.ndarray:
    """The centres of the cells of an ``h x w`` map, row-major ``(h * w, 2)``, read-only (shared by its routes)."""
    centre = np.stack(np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij"), axis=-1).reshape(-1, 2)
    centre.setflags(write=False)
    return centre


class Route:
    """The shortest routes over the free cells of ``maze`` to ``goal``, with the point ``lookahead`` cells ahead.

    ``distance[i, j]`` is the route's length from the centre of cell ``(i, j)`` to the goal (``inf`` where no
    route is: a wall cell, or another region); [`waypoints`][] and [`geodesic`][] read tables made here, so
    a step costs a lookup."""

    def __init__(self, maze: Maze, goal, *, lookahead: int = DEFAULT_LOOKAHEAD):
        self.maze, self.goal = maze, np.asarray(goal, dtype=np.float64)
        h, w = maze.shape
        self.shape = (h, w)
        gi, gj = maze.cell_of(tuple(self.goal))
        gi, gj = min(max(gi, 0), h - 1), min(max(gj, 0), w - 1)
        self.goal_cell = (gi, gj)
        self.centres = _centres(h, w)
        offset = float(np.hypot(gi + 0.5 - self.goal[0], gj + 0.5 - self.goal[1]))
        dist, succ = self._dijkstra(maze.walls, (gi, gj), offset)
        self.distance = dist.reshape(h, w)
        self._succ = succ
        # The point `lookahead` steps along the route from each cell (the goal itself once the route reaches it).
        cell = np.arange(h * w)
        for _ in range(int(lookahead)):
            cell = succ[cell]
        ahead = self.centres[cell].copy()
        goal_idx = gi * w + gj
        reached = np.zeros(h * w, dtype=bool)
        c = np.arange(h * w)
        for _ in range(int(lookahead) + 1):
            reached |= c == goal_idx
            c = succ[c]
        ahead[reached] = self.goal
        self._ahead = ahead
        # The same tables as Python lists: one vehicle's step reads them without numpy's per-call cost.
        self._ahead_list = ahead.tolist()
        self._distance_list = self.distance.tolist()
        self._free_list = (~maze.walls).tolist()

    @staticmethod
    def _dijkstra(walls: np.ndarray, goal_cell: tuple[int, int], goal_offset: float):
        """Distances to the goal over the cells (8-connected, no corner cut) and each cell's next cell toward it,
        on Python lists (a numpy scalar read costs more than the arithmetic of a step here), over the grid padded
        with a ring of wall so that no move needs a bounds check."""
        h, w = walls.shape
        pw = w + 2  # the padded row length; padded index (i + 1) * pw + j + 1 orders cells as i * w + j does
        blocked = [True] * (pw * (h + 2))
        for i, row in enumerate(walls.tolist()):
            blocked[(i + 1) * pw + 1:(i + 1) * pw + 1 + w] = row
        inf = math.inf
        dist = [inf] * len(blocked)
        succ = list(range(len(blocked)))  # a cell with no route points to itself
        start = (goal_cell[0] + 1) * pw + goal_cell[1] + 1
        dist[start] = goal_offset
        heap = [(goal_offset, start)]
        straight = (pw, -pw, 1, -1)
        # (move, and the two cells beside a diagonal that must be free): (1, 1), (1, -1), (-1, 1), (-1, -1)
        diagonal = ((pw + 1, pw, 1), (pw - 1, pw, -1), (-pw + 1, -pw, 1), (-pw - 1, -pw, -1))
        pop, push = heapq.heappop, heapq.heappush
        while heap:
            d, k = pop(heap)
            if d > dist[k]:
                continue
            nd = d + 1.0
            for move in straight:
                n = k + move
                if nd < dist[n] and not blocked[n]:
                    dist[n] = nd
                    succ[n] = k
                    push(heap, (nd, n))
            nd = d + _DIAGONAL
            for move, side_a, side_b in diagonal:
                n = k + move
                if nd < dist[n] and not (blocked[n] or blocked[k + side_a] or blocked[k + side_b]):
                    dist[n] = nd  # (a diagonal past a wall's corner is no move)
                    succ[n] = k
                    push(heap, (nd, n))
        inner = np.arange(h)[:, None] * pw + np.arange(w)[None, :] + pw + 1  # padded index of each cell
        dist_a, succ_a = np.array(dist)[inner].ravel(), np.array(succ)[inner].ravel()
        succ_a = (succ_a // pw - 1) * w + succ_a % pw - 1  # back to unpadded indices
        return dist_a, succ_a

    def _cells(self, positions: np.ndarray) -> np.ndarray:
        h, w = self.shape
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        i = np.clip(np.floor(p[:, 0]).astype(np.int64), 0, h - 1)
        j = np.clip(np.floor(p[:, 1]).astype(np.int64), 0, w - 1)
        return i * w + j

    def waypoints(self, positions: np.ndarray) -> np.ndarray:
        """The point ``lookahead`` cells ahead on the route from each position's cell ``(B, 2)``."""
        return self._ahead[self._cells(positions)]

    def waypoint(self, x: float, y: float) -> tuple[float, float]:
        """[`waypoints`][] of one position."""
        h, w = self.shape
        i, j = min(max(int(math.floor(x)), 0), h - 1), min(max(int(math.floor(y)), 0), w - 1)
        wx, wy = self._ahead_list[i * w + j]
        return wx, wy

    def geodesic_one(self, x: float, y: float) -> float:
        """[`geodesic`][] of one position (the same rule, in Python)."""
        h, w = self.shape
        i, j = min(max(int(math.floor(x)), 0), h - 1), min(max(int(math.floor(y)), 0), w - 1)
        free, dist = self._free_list, self._distance_list
        gi, gj = self.goal_cell
        best = math.inf
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if not (0 <= a < h and 0 <= b < w) or not free[a][b]:
                    continue
                if di and dj and not (free[i + di][j] and free[i][j + dj]):
                    continue
                if a == gi and b == gj:
                    via = math.hypot(x - self.goal[0], y - self.goal[1])
                else:
                    via = math.hypot(x - a - 0.5, y - b - 0.5) + dist[a][b]
                best = min(best, via)
        return best

    def geodesic(self, positions: np.ndarray) -> np.ndarray:
        """The route's length from each position ``(B,)``: straight to the goal where the goal's cell is the
        position's or one beside it, else to the centre of the best cell in view (the position's, or one beside
        it that no wall corner hides) and on along its route. ``inf`` where the goal's region is not the
        position's."""
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        h, w = self.shape
        k = self._cells(p)
        i, j = np.divmod(k, w)
        walls = self.maze.walls
        best = np.full(len(p), np.inf)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                ok = (a >= 0) & (a < h) & (b >= 0) & (b < w)
                a, b = np.clip(a, 0, h - 1), np.clip(b, 0, w - 1)
                ok &= ~walls[a, b]
                if di and dj:
                    ok &= ~walls[np.clip(i + di, 0, h - 1), j] & ~walls[i, np.clip(j + dj, 0, w - 1)]
                via = np.where((a == self.goal_cell[0]) & (b == self.goal_cell[1]),
                               np.hypot(p[:, 0] - self.goal[0], p[:, 1] - self.goal[1]),  # the goal in view
                               np.hypot(p[:, 0] - (a + 0.5), p[:, 1] - (b + 0.5)) + self.distance[a, b])
                best = np.where(ok, np.minimum(best, via), best)
        return best
