"""Procedural maze maps, for training and testing a map-conditioned planner.

[`random_maze`][] draws a map of one family (``"rooms"`` with doors, scattered ``"blocks"``, ``"corridors"`` of
a perfect maze with loops), then a start and a goal on it ([`sample_start_goal`][]). Every map is one region,
its passages `DOOR_WIDTHS`, `CORRIDOR_WIDTH` and `BLOCK_GAP` cells wide (3 or more: a
narrower passage has too high a risk for a bound of a few per cent), and one seed gives the same map on every
run. The families, the passage rule and what a draw costs: ``docs/any-map.md`` ("How maps are drawn").
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import ndimage

from mjrisk.sim.maze import MAX_SIDE, MIN_SEPARATION, Maze, MazeError
from mjrisk.sim.scene import DEFAULT_RADIUS

FAMILIES = ("rooms", "blocks", "corridors")
#: The smallest side of a generated map, in cells (two 2-wide rooms and the wall between them).
MIN_SIDE = 5
#: Maps drawn before [`random_maze`][] gives up on finding one with a start and goal pair.
MAX_ATTEMPTS = 20

#: The widths of a door in a room wall (a wall line keeps 2 cells of wall beside its doors).
DOOR_WIDTHS = (3, 4)
#: The width of a corridor, and the fraction of the maze's nodes given an extra opening (a loop).
CORRIDOR_WIDTH = 3
LOOP_FRACTION = 0.15
#: The least number of free cells between two blocks, and between a block and the map edge it does not touch.
BLOCK_GAP = 3
BLOCK_SIZES = (1, 2, 3)
BLOCK_COVER = (0.10, 0.25)
#: Random positions tried for a block before the exact set of free positions is computed.
BLOCK_TRIES = 8

#: Candidate positions [`sample_start_goal`][] tries per start, and for its goal.
START_TRIES = 4096
GOAL_TRIES = 4096
#: Starts [`sample_start_goal`][] tries, by default, before it says no pair was found.
PAIR_TRIES = 20


# ---------------------------------------------------------------------- public API
def random_maze(shape: tuple[int, int] = (11, 11), family: str = "rooms",
                rng: np.random.Generator | int | None = None, *, radius: float = DEFAULT_RADIUS,
                min_separation: float = MIN_SEPARATION, name: str | None = None) -> Maze:
    """A random map of ``family`` (`FAMILIES`) with ``shape`` ``(n_rows, n_cols)`` cells, each side an int
    from `MIN_SIDE` to `MAX_SIDE`, and a start and goal drawn by [`sample_start_goal`][].

    The same ``rng`` seed gives the same map, start and goal. The map is drawn again (at most
    `MAX_ATTEMPTS` times) where it is not one region or has no start and goal pair.
    """
    rows, cols = _check_shape(shape)
    if family not in FAMILIES:
        raise MazeError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    _check_radius(radius)
    _check_separation(min_separation)
    rng = _as_rng(rng)
    name = name or f"{family}-{rows}x{cols}"
    for _ in range(MAX_ATTEMPTS):
        walls = _GENERATORS[family]((rows, cols), rng)
        if _n_regions(walls) != 1:
            continue
        anywhere = np.argwhere(~walls)[0] + 0.5  # a free cell, until the start and goal are drawn
        maze = Maze(name=name, walls=walls, start=anywhere, goal=anywhere)
        try:
            start, goal = _sample_start_goal(maze, rng, radius, min_separation, PAIR_TRIES, one_region=True)
        except MazeError:
            continue
        return maze.with_points(start, goal)
    raise MazeError(f"no {family!r} map of shape {rows}x{cols} with a start and goal more than {min_separation:g} "
                    f"apart (radius {radius:g}) in {MAX_ATTEMPTS} attempts")


def sample_start_goal(maze: Maze, rng: np.random.Generator | int | None, *, radius: float = DEFAULT_RADIUS,
                      min_separation: float = MIN_SEPARATION, max_tries: int = PAIR_TRIES,
                      ) -> tuple[tuple[float, float], tuple[float, float]]:
    """A start and a goal where a disc of ``radius`` fits ([`sample_free`][mjrisk.sim.maze.Maze.sample_free]), in one
    region of [`regions`][mjrisk.sim.maze.Maze.regions] (a disc of radius < 0.5 passes every edge two free cells share,
    so the goal is reachable from the start), more than ``min_separation`` apart.

    The start is drawn uniformly from the free space, the goal uniformly from the start's region outside the
    ``min_separation`` disc; ``max_tries`` starts are tried before a `MazeError` says no pair was found.
    Either may lie next to a wall, where the immediate risk is high (half or more where the disc just clears a
    wall): the pair is feasible for the vehicle, not for every risk bound.
    """
    _check_radius(radius)
    _check_separation(min_separation)
    if not _is_int(max_tries) or max_tries < 1:
        raise MazeError(f"max_tries must be a positive int, got {max_tries!r}")
    # one region: then every free position is connected to the start
    return _sample_start_goal(maze, _as_rng(rng), radius, min_separation, int(max_tries),
                              one_region=_n_regions(maze.walls) == 1)


def _sample_start_goal(maze: Maze, rng: np.random.Generator, radius: float, min_separation: float, max_tries: int,
                       *, one_region: bool) -> tuple[tuple[float, float], tuple[float, float]]:
    diagonal = math.hypot(*maze.shape)  # no two positions on the map are farther apart
    tries = max_tries if min_separation < diagonal else 0
    for _ in range(tries):
        try:
            start = maze.sample_free(rng, radius, max_tries=START_TRIES)
            goal = maze.sample_free(rng, radius, avoid=start, avoid_radius=min_separation,
                                    connected_to=None if one_region else start, max_tries=GOAL_TRIES)
        except MazeError:
            continue
        return start, goal
    raise MazeError(f"maze {maze.name!r}: no start and goal more than {min_separation:g} apart in one region "
                    f"for a vehicle of radius {radius:g} "
                    f"({f'{tries} starts tried' if tries else f'the map diagonal is {diagonal:.3g}'})")


def _n_regions(walls: np.ndarray) -> int:
    """The number of regions of [`regions`][mjrisk.sim.maze.Maze.regions] (free cells joined across shared edges),
    counted by [`scipy.ndimage.label`][] in a fraction of the time."""
    return int(ndimage.label(~walls, structure=_EDGES)[1])


_EDGES = ndimage.generate_binary_structure(2, 1)  # cells that share an edge


# ---------------------------------------------------------------------- arguments
def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _check_shape(shape: object) -> tuple[int, int]:
    ok = isinstance(shape, (tuple, list)) and len(shape) == 2
    if not (ok and all(_is_int(side) and MIN_SIDE <= side <= MAX_SIDE for side in shape)):
        raise MazeError(f"shape must be (n_rows, n_cols), each side an int from {MIN_SIDE} to {MAX_SIDE}, "
                        f"got {shape!r}")
    return int(shape[0]), int(shape[1])


def _check_radius(radius: object) -> None:
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0.0 <= radius < 0.5:
        raise MazeError(f"radius must be a number in [0, 0.5) (a disc that passes every edge two free cells share), "
                        f"got {radius!r}")


def _check_separation(min_separation: object) -> None:
    ok = isinstance(min_separation, (int, float)) and not isinstance(min_separation, bool)
    if not ok or not (math.isfinite(min_separation) and min_separation >= 0.0):
        raise MazeError(f"min_separation must be a finite number >= 0, got {min_separation!r}")


def _as_rng(rng: object) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (_is_int(rng) and rng >= 0):
        return np.random.default_rng(rng)
    raise MazeError(f"rng must be a numpy.random.Generator, an int seed >= 0 or None, got {rng!r}")


# ---------------------------------------------------------------------- rooms
def _rooms(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """The walls of [`_room_layout`][]."""
    return _room_layout(shape, rng)[0]


def _room_layout(shape: tuple[int, int], rng: np.random.Generator,
                 ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int, int]]]:
    """Split the map into 2 to 4 rooms: each split puts a wall line across one room, with 1 or 2 doors.
    Returns the walls, the door cells and the rooms (half-open ``(r0, r1, c0, c1)`` of free cells)."""
    walls = np.zeros(shape, dtype=bool)
    doors = np.zeros(shape, dtype=bool)
    rooms = [(0, shape[0], 0, shape[1])]  # half-open (r0, r1, c0, c1) of free cells
    for _ in range(int(rng.integers(1, 4))):
        options = [(k, axis, pos) for k, room in enumerate(rooms) for axis in (0, 1)
                   for pos in _wall_positions(room, axis, doors)]
        if not options:
            break
        k, axis, pos = options[rng.integers(len(options))]
        rooms[k:k + 1] = _split(rooms[k], axis, pos, walls, doors, rng)
    return walls, doors, rooms


def _wall_positions(room: tuple[int, int, int, int], axis: int, doors: np.ndarray) -> list[int]:
    """Where a wall across ``room`` may go: a row (``axis`` 0) or a column (1) that leaves each side 2 cells
    (3 where the room has 7), whose line is long enough for a door and whose ends do not meet a door."""
    r0, r1, c0, c1 = room
    lo, hi, a0, a1 = (r0, r1, c0, c1) if axis == 0 else (c0, c1, r0, r1)
    if a1 - a0 < min(DOOR_WIDTHS) + 2:
        return []
    margin = 3 if hi - lo >= 7 else 2
    out = []
    for pos in range(lo + margin, hi - margin):
        ends = [(pos, a0 - 1), (pos, a1)] if axis == 0 else [(a0 - 1, pos), (a1, pos)]
        if not any(0 <= i < doors.shape[0] and 0 <= j < doors.shape[1] and doors[i, j] for i, j in ends):
            out.append(pos)
    return out


def _split(room: tuple[int, int, int, int], axis: int, pos: int, walls: np.ndarray, doors: np.ndarray,
           rng: np.random.Generator) -> list[tuple[int, int, int, int]]:
    """Draw the wall line at row/column ``pos`` across ``room`` with its doors; return the two rooms."""
    r0, r1, c0, c1 = room
    a0, a1 = (c0, c1) if axis == 0 else (r0, r1)
    line = np.ones(a1 - a0, dtype=bool)
    for start, width in _doors(a1 - a0, rng):
        line[start:start + width] = False
    if axis == 0:
        walls[pos, c0:c1], doors[pos, c0:c1] = line, ~line
        return [(r0, pos, c0, c1), (pos + 1, r1, c0, c1)]
    walls[r0:r1, pos], doors[r0:r1, pos] = line, ~line
    return [(r0, r1, c0, pos), (r0, r1, pos + 1, c1)]


def _doors(length: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """One door ``(start, width)`` in a wall line of ``length`` cells (the narrowest door and 2 more or more), keeping
    2 cells of wall, and half the time a second one where it fits 2 wall cells away from the first."""
    width = int(rng.choice([w for w in DOOR_WIDTHS if w <= length - 2]))
    start = int(rng.integers(length - width + 1))
    spans = [(start, width)]
    if rng.random() < 0.5:
        other = int(rng.choice(DOOR_WIDTHS))
        fits = [s for s in range(length - other + 1) if s + other + 2 <= start or s >= start + width + 2]
        if fits:
            spans.append((fits[rng.integers(len(fits))], other))
    return spans


# ---------------------------------------------------------------------- blocks
def _blocks(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Place blocks one at a time, each of a drawn size at a position drawn among those its size may take, until
    they cover a drawn fraction of [`BLOCK_COVER`][] (or no size fits any more, or the next would pass the
    largest fraction)."""
    h, w = shape
    walls = np.zeros(shape, dtype=bool)
    margins = _Margins(shape)
    target, most = rng.uniform(*BLOCK_COVER) * h * w, BLOCK_COVER[1] * h * w
    edges = {(bh, bw): (_edge_ok(h, bh), _edge_ok(w, bw)) for bh in BLOCK_SIZES for bw in BLOCK_SIZES}
    sizes, covered = list(edges), 0
    while covered < target and sizes:
        bh, bw = sizes[rng.integers(len(sizes))]
        spot = margins.spot(bh, bw, *edges[bh, bw], rng) if covered + bh * bw <= most else None
        if spot is None:  # the free space only shrinks: this size never fits again
            sizes.remove((bh, bw))
            continue
        i, j = spot
        walls[i:i + bh, j:j + bw] = True
        margins.mark(i, j, bh, bw)
        covered += bh * bw
    return walls


class _Margins:
    """The cells within `BLOCK_GAP` (Chebyshev) of a placed block, where no other block may go."""

    def __init__(self, shape: tuple[int, int]):
        self.near = np.zeros(shape, dtype=bool)
        self.rows = self.near.tolist()  # the same as Python lists: the random tries read it cell by cell
        self._integral: np.ndarray | None = None  # of `near`, computed when first needed after a change

    def mark(self, i: int, j: int, bh: int, bw: int) -> None:
        g = BLOCK_GAP
        r0, c0 = max(i - g, 0), max(j - g, 0)
        self.near[r0:i + bh + g, c0:j + bw + g] = True
        for row in self.rows[r0:i + bh + g]:
            row[c0:j + bw + g] = [True] * len(row[c0:j + bw + g])
        self._integral = None

    def spot(self, bh: int, bw: int, rows: np.ndarray, cols: np.ndarray,
             rng: np.random.Generator) -> tuple[int, int] | None:
        """A top-left cell for a ``bh x bw`` block, drawn uniformly among those clear of the margins whose row
        and column the edge rule allows (``rows``, ``cols``: [`_edge_ok`][]); ``None`` where there is none. A
        few random tries first (cheap while the map is sparse), then the exact set."""
        n_rows, n_cols = len(rows), len(cols)
        for u, v in rng.random((BLOCK_TRIES, 2)).tolist():
            i, j = int(u * n_rows), int(v * n_cols)
            if rows[i] and cols[j] and not any(any(row[j:j + bw]) for row in self.rows[i:i + bh]):
                return i, j
        if self._integral is None:
            s = self._integral = np.zeros((self.near.shape[0] + 1, self.near.shape[1] + 1), dtype=np.int32)
            s[1:, 1:] = self.near.cumsum(0).cumsum(1)
        s = self._integral
        clear = (s[bh:, bw:] - s[:-bh, bw:] - s[bh:, :-bw] + s[:-bh, :-bw]) == 0
        spots = np.flatnonzero(clear & rows[:, None] & cols[None, :])
        if len(spots) == 0:
            return None
        i, j = divmod(int(spots[rng.integers(len(spots))]), n_cols)
        return i, j


@functools.lru_cache(maxsize=1024)
def _edge_ok(side: int, size: int) -> np.ndarray:
    """For each start of a block of ``size`` along a side: whether its gap to each end is 0 or >= BLOCK_GAP
    (it touches the map edge or leaves a passage 2 cells wide)."""
    before = np.arange(side - size + 1)
    after = side - size - before
    ok = ((before == 0) | (before >= BLOCK_GAP)) & ((after == 0) | (after >= BLOCK_GAP))
    ok.setflags(write=False)  # cached: shared by every map of this side
    return ok


# ---------------------------------------------------------------------- corridors
def _corridors(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A recursive-backtracker maze on a grid of nodes (corridor crossings), walls 1 cell thick, plus loops."""
    row_spans, col_spans = _lattice(shape[0], rng), _lattice(shape[1], rng)
    n_r, n_c = len(row_spans), len(col_spans)
    walls = np.ones(shape, dtype=bool)
    for r0, r1 in row_spans:
        for c0, c1 in col_spans:
            walls[r0:r1, c0:c1] = False
    opened = _spanning_tree(n_r, n_c, rng)
    closed = [e for e in _grid_edges(n_r, n_c) if e not in opened]
    n_loops = min(len(closed), max(1, round(LOOP_FRACTION * n_r * n_c)))
    opened.update(closed[k] for k in rng.permutation(len(closed))[:n_loops])
    for (a, b), (c, _) in opened:
        if a == c:  # same node row: open the wall column between node columns b and b + 1
            walls[row_spans[a][0]:row_spans[a][1], col_spans[b][1]] = False
        else:  # same node column: open the wall row between node rows a and a + 1
            walls[row_spans[a][1], col_spans[b][0]:col_spans[b][1]] = False
    return walls


def _lattice(side: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """The half-open spans of the corridors along one side: `CORRIDOR_WIDTH` cells each, 1-cell walls
    between them, and the cells the side has left over spread over the corridors, one more cell on each of as
    many as there are (drawn)."""
    n = max((side + 1) // (CORRIDOR_WIDTH + 1), 1)
    extra = side - (n * (CORRIDOR_WIDTH + 1) - 1)
    widths = np.full(n, CORRIDOR_WIDTH + extra // n)
    widths[rng.choice(n, size=extra % n, replace=False)] += 1
    ends = np.cumsum(widths + 1) - 1
    return [(int(e - wd), int(e)) for e, wd in zip(ends, widths)]


def _grid_edges(n_r: int, n_c: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Every edge between neighbouring nodes, each as ``(node, the node right of or below it)``."""
    right = [((a, b), (a, b + 1)) for a in range(n_r) for b in range(n_c - 1)]
    down = [((a, b), (a + 1, b)) for a in range(n_r - 1) for b in range(n_c)]
    return right + down


def _spanning_tree(n_r: int, n_c: int, rng: np.random.Generator) -> set[tuple[tuple[int, int], tuple[int, int]]]:
    """A random spanning tree of the node grid by the recursive backtracker (depth first, explicit stack)."""
    seen = np.zeros((n_r, n_c), dtype=bool)
    node = (int(rng.integers(n_r)), int(rng.integers(n_c)))
    seen[node], stack, tree = True, [node], set()
    while stack:
        a, b = stack[-1]
        nxt = [(x, y) for x, y in ((a + 1, b), (a - 1, b), (a, b + 1), (a, b - 1))
               if 0 <= x < n_r and 0 <= y < n_c and not seen[x, y]]
        if not nxt:
            stack.pop()
            continue
        node = nxt[rng.integers(len(nxt))]
        seen[node] = True
        tree.add((min((a, b), node), max((a, b), node)))
        stack.append(node)
    return tree


_GENERATORS = {"rooms": _rooms, "blocks": _blocks, "corridors": _corridors}
