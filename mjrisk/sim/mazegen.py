"""Procedural maze maps, for training and testing a map-conditioned planner.

[`random_maze`][] draws a map of one family (``"rooms"`` with doors, scattered ``"blocks"``, ``"corridors"`` of
a perfect maze with loops: `FAMILIES`, what the shipped policies were trained on; and `NEW_FAMILIES`: a winding
``"spiral"``, a back-and-forth ``"serpentine"``, scattered thin ``"l_walls"``, a lattice of ``"pillars"``), then a
start and a goal on it ([`sample_start_goal`][]; on a spiral or a serpentine, one near each end of its corridor).
Every map is one region, its passages `DOOR_WIDTHS`, `CORRIDOR_WIDTH` and `BLOCK_GAP` cells wide (3 or more: a
narrower passage has too high a risk for a bound of a few per cent), and one seed gives the same map on every
run. The families, the passage rule and what a draw costs: ``docs/any-map.md`` ("How maps are drawn").
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from mjrisk.sim.maze import MAX_SIDE, MIN_SEPARATION, Maze, MazeError
from mjrisk.sim.scene import DEFAULT_RADIUS

#: The families the training environment draws by default (and the shipped policies were trained on).
FAMILIES = ("rooms", "blocks", "corridors")
#: Families added since: long winding routes (``"spiral"``, ``"serpentine"``), thin bent walls, a pillar lattice.
NEW_FAMILIES = ("spiral", "serpentine", "l_walls", "pillars")
ALL_FAMILIES = FAMILIES + NEW_FAMILIES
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

#: The widths of a serpentine's turn gaps (a wall line keeps 2 cells or more beside its gap).
TURN_WIDTHS = (3, 4)
#: The cells of an arm of an ``"l_walls"`` piece (the corner counted), and of a U's base (its inside 3 or more
#: wide); the fraction of the map the pieces cover, and the tries in a row that may fail before the map is done.
ARM_LENGTHS = (2, 8)
U_BASES = (5, 9)
L_WALL_COVER = (0.04, 0.12)
L_WALL_TRIES = 24
#: A pillar's side, the gaps of the pillar lattice (between pillars and to the map edge, before the leftover
#: cells widen them) and the fraction of its pillars removed, on the half of the maps that remove some.
PILLAR_SIZES = (1, 2)
PILLAR_GAPS = (3, 4)
PILLAR_REMOVED = (0.1, 0.5)

#: Tries for a start and goal near the two ends of a spiral's or serpentine's corridor, before
#: [`random_maze`][] draws them anywhere ([`sample_start_goal`][]).
END_TRIES = 8

#: Candidate positions [`sample_start_goal`][] tries per start, and for its goal.
START_TRIES = 4096
GOAL_TRIES = 4096
#: Starts [`sample_start_goal`][] tries, by default, before it says no pair was found.
PAIR_TRIES = 20


# ---------------------------------------------------------------------- public API
def random_maze(shape: tuple[int, int] = (11, 11), family: str = "rooms",
                rng: np.random.Generator | int | None = None, *, radius: float = DEFAULT_RADIUS,
                min_separation: float = MIN_SEPARATION, name: str | None = None) -> Maze:
    """A random map of ``family`` (`ALL_FAMILIES`) with ``shape`` ``(n_rows, n_cols)`` cells, each side an int
    from `MIN_SIDE` to `MAX_SIDE`, and a start and goal drawn by [`sample_start_goal`][] (on a ``"spiral"`` or a
    ``"serpentine"``: one in each end of its corridor, in a drawn order, where a pair more than ``min_separation``
    apart is found there in `END_TRIES` tries).

    The same ``rng`` seed gives the same map, start and goal. The map is drawn again (at most
    `MAX_ATTEMPTS` times) where it is not one region or has no start and goal pair.
    """
    rows, cols = _check_shape(shape)
    if family not in ALL_FAMILIES:
        raise MazeError(f"family must be one of {', '.join(ALL_FAMILIES)}, got {family!r}")
    _check_radius(radius)
    _check_separation(min_separation)
    rng = _as_rng(rng)
    name = name or f"{family}-{rows}x{cols}"
    layout = _LAYOUTS.get(family)  # a family with a corridor's two ends: the start and goal go there
    for _ in range(MAX_ATTEMPTS):
        walls, ends = layout((rows, cols), rng) if layout else (_GENERATORS[family]((rows, cols), rng), None)
        if _n_regions(walls) != 1:
            continue
        anywhere = np.argwhere(~walls)[0] + 0.5  # a free cell, until the start and goal are drawn
        maze = Maze(name=name, walls=walls, start=anywhere, goal=anywhere)
        pair = None if ends is None else _pair_at_ends(maze, ends, rng, radius, min_separation)
        if pair is None:
            try:
                pair = _sample_start_goal(maze, rng, radius, min_separation, PAIR_TRIES, one_region=True)
            except MazeError:
                continue
        return maze.with_points(*pair)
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


def _pair_at_ends(maze: Maze, ends: tuple[_Box, _Box], rng: np.random.Generator, radius: float,
                  min_separation: float) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """A start in one of the two boxes ``ends`` and a goal in the other (which first: drawn), each drawn
    uniformly where a disc of ``radius`` stays inside its box, and checked as [`sample_start_goal`][]'s are (the
    disc clear of the walls, more than ``min_separation`` apart; the map is one region); ``None`` where
    `END_TRIES` pairs fail."""
    first, last = ends if rng.random() < 0.5 else ends[::-1]
    lo = np.array([first[0], first[2], last[0], last[2]], dtype=float) + radius
    hi = np.array([first[1], first[3], last[1], last[3]], dtype=float) - radius
    for x0, y0, x1, y1 in rng.uniform(lo, hi, size=(END_TRIES, 4)).tolist():
        if math.hypot(x1 - x0, y1 - y0) > min_separation and not maze.disc_collides(
                np.array([[x0, y0], [x1, y1]]), radius).any():
            return (x0, y0), (x1, y1)
    return None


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


# ---------------------------------------------------------------------- spiral and serpentine
_Box = tuple[int, int, int, int]  # half-open (r0, r1, c0, c1) of free cells


def _spiral(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """The walls of [`_spiral_layout`][]."""
    return _spiral_layout(shape, rng)[0]


def _spiral_layout(shape: tuple[int, int], rng: np.random.Generator) -> tuple[np.ndarray, tuple[_Box, _Box]]:
    """One corridor winding in from a corner of the map to its middle: the nodes of the corridor lattice
    ([`_lattice`][]: `CORRIDOR_WIDTH` cells or more, walls 1 cell thick) joined in spiral order, clockwise or
    counter-clockwise from a corner (both drawn). Returns the walls and the boxes of the corridor's two end nodes.

    A side of 5 or 6 cells holds one corridor: a map of 5 to 6 cells one way is open (no turn fits), one of
    7 to 10 both ways a U (one wall, 2 turns); a 40 x 40 map winds 5 times round (18 turns)."""
    row_spans, col_spans = _lattice(shape[0], rng), _lattice(shape[1], rng)
    n_r, n_c = len(row_spans), len(col_spans)
    flip_r, flip_c, along_rows = (rng.random(3) < 0.5).tolist()
    path = (_spiral_order(n_r, n_c) if along_rows
            else [(a, b) for b, a in _spiral_order(n_c, n_r)])  # first along the first row, or down the column
    path = [(n_r - 1 - a if flip_r else a, n_c - 1 - b if flip_c else b) for a, b in path]
    return _open_path(shape, row_spans, col_spans, path), (_node_box(row_spans, col_spans, path[0]),
                                                           _node_box(row_spans, col_spans, path[-1]))


def _spiral_order(n_r: int, n_c: int) -> list[tuple[int, int]]:
    """The nodes of an ``n_r x n_c`` grid in spiral order from ``(0, 0)``: along row 0, down the last column,
    back along the last row, up column 0, then the same one ring in; each node beside the one before it."""
    out: list[tuple[int, int]] = []
    top, bottom, left, right = 0, n_r - 1, 0, n_c - 1
    while top <= bottom and left <= right:
        out += [(top, b) for b in range(left, right + 1)]
        out += [(a, right) for a in range(top + 1, bottom + 1)]
        if top < bottom:
            out += [(bottom, b) for b in range(right - 1, left - 1, -1)]
        if left < right:
            out += [(a, left) for a in range(bottom - 1, top, -1)]
        top, bottom, left, right = top + 1, bottom - 1, left + 1, right - 1
    return out


def _open_path(shape: tuple[int, int], row_spans: list[tuple[int, int]], col_spans: list[tuple[int, int]],
               path: list[tuple[int, int]]) -> np.ndarray:
    """All wall but the lattice's nodes, and the wall between each two nodes next in ``path`` opened."""
    walls = np.ones(shape, dtype=bool)
    for r0, r1 in row_spans:
        for c0, c1 in col_spans:
            walls[r0:r1, c0:c1] = False
    for (a, b), (c, d) in zip(path, path[1:]):
        if a == c:  # same node row: open the wall column between node columns b and d
            walls[row_spans[a][0]:row_spans[a][1], col_spans[min(b, d)][1]] = False
        else:  # same node column: open the wall row between node rows a and c
            walls[row_spans[min(a, c)][1], col_spans[b][0]:col_spans[b][1]] = False
    return walls


def _node_box(row_spans: list[tuple[int, int]], col_spans: list[tuple[int, int]], node: tuple[int, int]) -> _Box:
    return (*row_spans[node[0]], *col_spans[node[1]])


def _serpentine(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """The walls of [`_serpentine_layout`][]."""
    return _serpentine_layout(shape, rng)[0]


def _serpentine_layout(shape: tuple[int, int], rng: np.random.Generator,
                       ) -> tuple[np.ndarray, tuple[_Box, _Box]]:
    """One corridor back and forth across the map: corridors along the rows or the columns (drawn), `_lattice`
    spans of `CORRIDOR_WIDTH` cells or more, between them wall lines 1 cell thick, each from the map edge to a
    turn gap of `TURN_WIDTHS` cells at the other edge, the gaps at alternate ends (the first one's end drawn).
    Returns the walls and the boxes of the corridor's two ends (the last `CORRIDOR_WIDTH` cells of the first and
    the last corridor; of the one corridor, both ends, where the map is 5 to 6 cells across)."""
    along_cols = bool(rng.random() < 0.5)
    h, w = shape[::-1] if along_cols else shape
    spans = _lattice(h, rng)
    walls = np.zeros((h, w), dtype=bool)
    first_right = bool(rng.random() < 0.5)  # the first turn gap at the right end (the last columns)
    widths = [g for g in TURN_WIDTHS if w - g >= 2] or [min(TURN_WIDTHS)]
    for k, gap in enumerate(rng.choice(widths, size=len(spans) - 1).tolist()):
        row = spans[k][1]
        if first_right != bool(k % 2):
            walls[row, :w - gap] = True
        else:
            walls[row, gap:] = True
    e = CORRIDOR_WIDTH
    left, right = (0, e), (w - e, w)
    n = len(spans)
    # the first corridor is entered at the end away from the first gap, the last one left at the end away
    # from the last gap (gap n - 2; at the right where n - 2 is even and the first gap is at the right)
    first_end = left if first_right or n == 1 else right
    last_end = right if n == 1 or (first_right == bool((n - 2) % 2)) else left
    ends = ((*spans[0], *first_end), (*spans[-1], *last_end))
    if along_cols:
        return walls.T.copy(), tuple((c0, c1, r0, r1) for r0, r1, c0, c1 in ends)
    return walls, ends


# ---------------------------------------------------------------------- l_walls
class _Piece(NamedTuple):
    """An L or U of wall 1 cell thick, in its own box of ``shape``: its cells in order along it, its arms as
    ``(r, c, height, width)`` and, for each of its columns and rows, the first and last of its cells there."""

    cells: tuple[tuple[int, int], ...]
    arms: tuple[tuple[int, int, int, int], ...]
    shape: tuple[int, int]
    col_ends: tuple[tuple[int, int], ...]
    row_ends: tuple[tuple[int, int], ...]


@functools.lru_cache(maxsize=1024)
def _piece(u_shape: bool, arm: int, base: int, turn: int) -> _Piece:
    """An L (an arm of ``arm`` cells up to the corner, then ``base`` cells along) or a U (the same and an arm
    of ``arm`` cells back down), turned by ``turn`` (0 to 7: bit 2 transposes, bit 0 flips the rows, bit 1 the
    columns)."""
    runs = [[(r, 0) for r in range(arm - 1, -1, -1)], [(0, c) for c in range(base)]]
    if u_shape:
        runs.append([(r, base - 1) for r in range(arm)])
    h, w = arm, base
    if turn & 4:
        runs, h, w = [[(c, r) for r, c in run] for run in runs], w, h
    runs = [[(h - 1 - r if turn & 1 else r, w - 1 - c if turn & 2 else c) for r, c in run] for run in runs]
    cells = tuple(dict.fromkeys(cell for run in runs for cell in run))  # in order, each corner once
    arms = []
    for run in runs:
        (r0, r1), (c0, c1) = ((min(v), max(v)) for v in zip(*run))
        arms.append((r0, c0, r1 - r0 + 1, c1 - c0 + 1))

    def ends(axis: int) -> tuple[tuple[int, int], ...]:
        line: dict[int, list[int]] = {}
        for cell in cells:
            line.setdefault(cell[1 - axis], []).append(cell[axis])
        return tuple(sorted({(min(v), max(v)) for v in line.values()}))

    return _Piece(cells, tuple(arms), (h, w), ends(0), ends(1))


@functools.lru_cache(maxsize=8192)
def _placements(u_shape: bool, arm: int, base: int, turn: int, h: int, w: int,
                ) -> tuple[_Piece, tuple[int, ...], tuple[int, ...]]:
    """[`_piece`][], and the rows and the columns where it may start on an ``h x w`` map ([`_piece_starts`][])."""
    key = (u_shape, arm, base, turn)
    return _piece(*key), _piece_starts(*key, 0, h), _piece_starts(*key, 1, w)


@functools.cache  # at most 672 pieces x 2 axes x MAX_SIDE sides
def _piece_starts(u_shape: bool, arm: int, base: int, turn: int, axis: int, side: int) -> tuple[int, ...]:
    """The rows (``axis`` 0) or the columns (1) where [`_piece`][] may start on a side of ``side`` cells: along
    each of its columns (rows) the gap between its first cell and the map edge, and between its last one and the
    other edge, is 0 or `BLOCK_GAP` or more (it touches the edge or leaves a passage 3 cells wide)."""
    piece = _piece(u_shape, arm, base, turn)
    ends, length = (piece.col_ends, piece.shape[0]) if axis == 0 else (piece.row_ends, piece.shape[1])
    return tuple(start for start in range(side - length + 1)
                 if all((start + lo == 0 or start + lo >= BLOCK_GAP)
                        and (start + hi == side - 1 or side - 1 - (start + hi) >= BLOCK_GAP) for lo, hi in ends))


def _l_walls(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Scattered L- and U-shaped walls 1 cell thick (arms of `ARM_LENGTHS` cells, a U's base `U_BASES`), turned
    every way, placed one at a time at drawn spots until they cover a drawn fraction of `L_WALL_COVER` or
    `L_WALL_TRIES` tries in a row fail. As with blocks, two pieces are `BLOCK_GAP` or more cells apart
    (Chebyshev) and the gap along a row or column between a piece and the map edge is 0 or `BLOCK_GAP` or more; a
    piece touches the edge with one cell at most, an arm's end (touching it twice, it would cut off what lies
    between; an arm along the edge would only make the map smaller)."""
    h, w = shape
    walls = np.zeros(shape, dtype=bool)
    margins = _Margins(shape)
    near = margins.rows
    target = rng.uniform(*L_WALL_COVER) * h * w
    covered = fails = 0
    (a_lo, a_hi), (b_lo, b_hi) = ARM_LENGTHS, U_BASES
    while covered < target and fails < L_WALL_TRIES:
        for kind, arm, base, turn, u, v in rng.random((L_WALL_TRIES, 6)).tolist():
            u_shape = kind < 0.5
            arm = a_lo + int(arm * (a_hi - a_lo + 1))
            base = (b_lo + int(base * (b_hi - b_lo + 1)) if u_shape else a_lo + int(base * (a_hi - a_lo + 1)))
            piece, rows, cols = _placements(u_shape, arm, base, int(turn * 8), h, w)
            placed = bool(rows and cols)
            if placed:
                i, j = rows[int(u * len(rows))], cols[int(v * len(cols))]
                placed = not any(near[i + r][j + c] for r, c in piece.cells)
            if placed and (i == 0 or j == 0 or i + piece.shape[0] == h or j + piece.shape[1] == w):
                placed = sum(i + r in (0, h - 1) or j + c in (0, w - 1) for r, c in piece.cells) == 1
            if not placed:
                fails += 1
                if fails >= L_WALL_TRIES:
                    break
                continue
            for r, c, ah, aw in piece.arms:
                walls[i + r:i + r + ah, j + c:j + c + aw] = True
                margins.mark(i + r, j + c, ah, aw)
            covered, fails = covered + len(piece.cells), 0
            if covered >= target:
                break
    return walls


# ---------------------------------------------------------------------- pillars
def _pillars(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A lattice of square pillars of a drawn side (`PILLAR_SIZES`), `PILLAR_GAPS` (drawn for the rows and for
    the columns) or more cells apart and from the map edge ([`_pillar_lattice`][]); on half the maps a drawn
    fraction of `PILLAR_REMOVED` of them removed."""
    size = int(rng.choice(PILLAR_SIZES))
    rows, cols = (_pillar_lattice(side, size, int(rng.choice(PILLAR_GAPS)), rng) for side in shape)
    spots = [(i, j) for i in rows for j in cols]
    if spots and rng.random() < 0.5:
        n_removed = round(rng.uniform(*PILLAR_REMOVED) * len(spots))
        gone = set(rng.permutation(len(spots))[:n_removed].tolist())
        spots = [spot for k, spot in enumerate(spots) if k not in gone]
    walls = np.zeros(shape, dtype=bool)
    for i, j in spots:
        walls[i:i + size, j:j + size] = True
    return walls


def _pillar_lattice(side: int, size: int, gap: int, rng: np.random.Generator) -> list[int]:
    """The first cells of the pillars along one side: as many as fit with ``gap`` cells between two and
    before the first and after the last, the cells the side has left over spread over those gaps (each the same
    share, the remainder one more cell on as many drawn gaps); empty where not one fits."""
    n = max((side - gap) // (size + gap), 0)
    if n == 0:
        return []
    extra = side - n * size - (n + 1) * gap
    gaps = np.full(n + 1, gap + extra // (n + 1))
    gaps[rng.choice(n + 1, size=extra % (n + 1), replace=False)] += 1
    return [int(s) for s in np.cumsum(gaps[:-1]) + size * np.arange(n)]


_GENERATORS = {"rooms": _rooms, "blocks": _blocks, "corridors": _corridors, "spiral": _spiral,
               "serpentine": _serpentine, "l_walls": _l_walls, "pillars": _pillars}
#: The families whose maps have a corridor's two ends, where [`random_maze`][] puts the start and the goal.
_LAYOUTS = {"spiral": _spiral_layout, "serpentine": _serpentine_layout}
