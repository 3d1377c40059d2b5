"""Maze maps: ASCII grids of unit cells, their wall boxes and exact disc-vs-wall geometry.

Conventions (those of the paper's released code): row ``i`` of the ASCII text is the world x index and
column ``j`` the y index, so cell ``(i, j)`` covers ``[i, i+1] x [j, j+1]`` in world ``(x, y)``. A map of
``n_rows x n_cols`` cells spans ``[0, n_rows] x [0, n_cols]``; everything outside it is wall.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import numpy as np

from mjrisk._io import is_number, shown

WALL, FREE, START, GOAL = "#", ".", "S", "G"
_ALLOWED = {WALL, FREE, START, GOAL}


#: Half-size of the square that seals a corner where two wall cells meet only at a point ([`Maze.seal_boxes`][]):
#: at least the simulator's longest sub-step (0.2), so that no sub-step can carry a disc past the pinch.
CORNER_SEAL = 0.2


#: The largest side of a map, in cells: every consumer's cost grows with the cells and wall boxes (a 500 x 500
#: checkerboard took minutes to make an environment of), and no planner here has been measured beyond it.
MAX_SIDE = 64

#: The least distance between a start and a goal drawn together (``random_goal``, [`mjrisk.sim.mazegen`][]).
MIN_SEPARATION = 3.0


#: Candidates [`Maze.sample_free`][] tests one at a time before testing the rest of a batch at once.
_FIRST_ONE_BY_ONE = 4


class MazeError(ValueError):
    """A malformed ASCII map, or a position that is not free in it."""


class Box(NamedTuple):
    """An axis-aligned rectangle ``[x0, x1] x [y0, y1]`` in world units."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))

    @property
    def half_size(self) -> tuple[float, float]:
        return (0.5 * (self.x1 - self.x0), 0.5 * (self.y1 - self.y0))


@dataclasses.dataclass(frozen=True, eq=False)
class Maze:
    """A maze: wall cells, a start and a goal (world coordinates).

    Build one with [`Maze.from_ascii`][] or take a shipped one with `get_maze`.
    """

    name: str
    walls: np.ndarray  # (n_rows, n_cols) bool, True where a cell is wall; read-only
    start: tuple[float, float]
    goal: tuple[float, float]

    def __post_init__(self) -> None:
        walls = np.array(self.walls, dtype=bool)
        if walls.ndim != 2 or not all(1 <= n <= MAX_SIDE for n in walls.shape):
            raise MazeError(f"maze {self.name!r}: a map has 1 to {MAX_SIDE} rows and columns, got shape {walls.shape}")
        walls.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "start", as_point(self.start, "start"))
        object.__setattr__(self, "goal", as_point(self.goal, "goal"))
        for what, point in (("start", self.start), ("goal", self.goal)):
            self.check_point(point, what=what)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_ascii(
        cls,
        text: str,
        *,
        name: str = "Maze",
        start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None,
    ) -> Maze:
        """Parse an ASCII map: ``#`` wall, ``.`` free, ``S`` start, ``G`` goal; one line per row ``i``.

        Leading and trailing blank lines and surrounding whitespace on each line are ignored. The start and
        goal default to the centres of the ``S`` and ``G`` cells; pass ``start``/``goal`` to place them
        elsewhere (then the map needs no ``S``/``G``). Errors name the row and column at fault.
        """
        if not isinstance(text, str):
            raise MazeError(f"maze_map must be a str of ASCII rows, got {type(text).__name__}")
        rows = [line.strip() for line in text.strip("\n").splitlines()]
        while rows and not rows[0]:
            rows.pop(0)
        while rows and not rows[-1]:
            rows.pop()
        if not rows:
            raise MazeError("maze_map is empty")
        width = len(rows[0])
        if len(rows) > MAX_SIDE or width > MAX_SIDE:  # before reading it cell by cell
            raise MazeError(f"maze_map has {len(rows)} rows and {width} columns; a map has 1 to {MAX_SIDE} of each")
        marks: dict[str, list[tuple[int, int]]] = {START: [], GOAL: []}
        for i, row in enumerate(rows):
            if len(row) != width:
                raise MazeError(f"maze_map row {i} has {len(row)} columns, row 0 has {width} (ragged rows)")
            for j, ch in enumerate(row):
                if ch not in _ALLOWED:
                    raise MazeError(
                        f"maze_map row {i}, column {j}: unknown character {ch!r} (use '#', '.', 'S', 'G')"
                    )
                if ch in marks:
                    marks[ch].append((i, j))
        walls = np.array([[ch == WALL for ch in row] for row in rows], dtype=bool)
        if walls.all():
            raise MazeError("maze_map has no free cell")
        points = {}
        for ch, given, what in ((START, start, "start"), (GOAL, goal, "goal")):
            cells = marks[ch]
            if len(cells) > 1:
                where = ", ".join(f"row {i} column {j}" for i, j in cells)
                raise MazeError(f"maze_map has {len(cells)} '{ch}' cells ({where}); at most one {what} allowed")
            if given is not None:
                points[what] = given
            elif cells:
                i, j = cells[0]
                points[what] = (i + 0.5, j + 0.5)
            else:
                raise MazeError(f"maze_map has no '{ch}' cell and no {what}= was given")
        return cls(name=name, walls=walls, start=points["start"], goal=points["goal"])

    def with_points(self, start: tuple[float, float], goal: tuple[float, float]) -> Maze:
        """The same walls with another start and goal, sharing what has been computed of the walls (their boxes
        and regions: a map is immutable)."""
        other = Maze(name=self.name, walls=self.walls, start=start, goal=goal)
        for key in ("_wall_boxes", "_seal_boxes", "_regions", "_box_array", "_box_list"):
            if key in self.__dict__:
                other.__dict__[key] = self.__dict__[key]
        return other

    def to_ascii(self) -> str:
        """The map as ASCII (walls and free cells only; start and goal are not drawn)."""
        return "\n".join("".join(WALL if w else FREE for w in row) for row in self.walls)

    def to_dict(self) -> dict:
        """The map as data, for a result that says which map it was made on: ``name``, ``map`` (ASCII), ``start``
        and ``goal``; ``Maze.from_ascii(d["map"], start=d["start"], goal=d["goal"])`` builds it again."""
        return {"name": self.name, "map": self.to_ascii(), "start": list(self.start), "goal": list(self.goal)}

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)``: the map spans ``[0, n_rows] x [0, n_cols]``."""
        return self.walls.shape  # type: ignore[return-value]

    @property
    def extent(self) -> Box:
        return Box(0.0, 0.0, float(self.shape[0]), float(self.shape[1]))

    def wall_boxes(self) -> list[Box]:
        """The solid geometry every consumer shares (physics, risk, IRA, the renderer): the wall cells merged
        into few boxes (runs along each row, then equal runs stacked across rows; disjoint, covering exactly
        the wall cells), then the corner seals ([`seal_boxes`][]). The map boundary is not included (see
        [`boundary_boxes`][])."""
        return list(self._wall_boxes)

    @functools.cached_property
    def _wall_boxes(self) -> tuple[Box, ...]:  # a map is immutable: its boxes are computed once
        return tuple(self.cell_boxes() + self.seal_boxes())

    def regions(self) -> np.ndarray:
        """The free cells labelled ``0, 1, ...`` by region (cells that share an edge; walls meeting at a corner
        seal it, [`seal_boxes`][]), ``-1`` on wall cells: ``(h, w)`` int, read-only. A disc of radius < 0.5
        passes every edge two free cells share, so two free positions of one region are connected for it."""
        return self._regions

    def region_of(self, point: tuple[float, float]) -> int:
        """The region label of the cell holding ``point`` (-1 on a wall cell)."""
        h, w = self.shape
        return int(self._regions[min(max(int(np.floor(point[0])), 0), h - 1),
                                 min(max(int(np.floor(point[1])), 0), w - 1)])

    @functools.cached_property
    def _regions(self) -> np.ndarray:
        lab = -np.ones(self.walls.shape, dtype=int)
        h, w = self.walls.shape
        k = 0
        for start in zip(*np.nonzero(~self.walls)):
            if lab[start] >= 0:
                continue
            stack, lab[start] = [start], k
            while stack:
                a, b = stack.pop()
                for x, y in ((a + 1, b), (a - 1, b), (a, b + 1), (a, b - 1)):
                    if 0 <= x < h and 0 <= y < w and not self.walls[x, y] and lab[x, y] < 0:
                        lab[x, y] = k
                        stack.append((x, y))
            k += 1
        lab.setflags(write=False)
        return lab

    def seal_boxes(self) -> list[Box]:
        """A square of half-size `CORNER_SEAL` on each corner where two wall cells meet only at that
        corner (the other two cells free). The gap there has zero width, so no disc passes; the square makes
        that hold for the simulator too, whose sub-steps could otherwise hop the pinch (a disc pushed out of
        two walls at once goes to the nearer side)."""
        return list(self._seal_boxes)

    @functools.cached_property
    def _seal_boxes(self) -> tuple[Box, ...]:
        w = self.walls
        a, b, c, d = w[:-1, :-1], w[:-1, 1:], w[1:, :-1], w[1:, 1:]
        pinch = (a & d & ~b & ~c) | (b & c & ~a & ~d)
        s = CORNER_SEAL
        return tuple(Box(i + 1 - s, j + 1 - s, i + 1 + s, j + 1 + s) for i, j in zip(*np.nonzero(pinch)))

    def cell_boxes(self) -> list[Box]:
        """The wall cells merged into few disjoint boxes that cover exactly the wall cells."""
        n_rows, _ = self.shape
        runs_by_row: list[list[tuple[int, int]]] = []
        for i in range(n_rows):
            row, runs, j = self.walls[i].tolist(), [], 0  # Python bools: numpy scalar reads cost more
            while j < len(row):
                if row[j]:
                    k = j
                    while k < len(row) and row[k]:
                        k += 1
                    runs.append((j, k))
                    j = k
                else:
                    j += 1
            runs_by_row.append(runs)
        boxes: list[Box] = []
        open_runs: dict[tuple[int, int], int] = {}  # run -> first row it started in
        for i in range(n_rows + 1):
            current = set(runs_by_row[i]) if i < n_rows else set()
            for run in sorted(set(open_runs) - current):
                boxes.append(Box(float(open_runs.pop(run)), float(run[0]), float(i), float(run[1])))
            for run in runs_by_row[i] if i < n_rows else []:
                open_runs.setdefault(run, i)
        return sorted(boxes)

    def boundary_boxes(self, thickness: float = 1.0) -> dict[str, Box]:
        """Four boxes of the given thickness that wall the map in, keyed by side."""
        h, w, t = float(self.shape[0]), float(self.shape[1]), thickness
        return {
            "xlo": Box(-t, -t, 0.0, w + t),
            "xhi": Box(h, -t, h + t, w + t),
            "ylo": Box(0.0, -t, h, 0.0),
            "yhi": Box(0.0, w, h, w + t),
        }

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point ``(..., 2)`` to the nearest wall cell or the map boundary (0 inside walls)."""
        p = np.asarray(points, dtype=np.float64)
        h, w = self.shape
        best = np.minimum.reduce([p[..., 0], h - p[..., 0], p[..., 1], w - p[..., 1]])
        best = np.maximum(best, 0.0)
        b = self._box_array  # (K, 4): x0, y0, x1, y1, against every point at once
        if len(b):
            x, y = p[..., 0][..., None], p[..., 1][..., None]
            dx = np.maximum(np.maximum(b[:, 0] - x, x - b[:, 2]), 0.0)
            dy = np.maximum(np.maximum(b[:, 1] - y, y - b[:, 3]), 0.0)
            best = np.minimum(best, np.hypot(dx, dy).min(axis=-1))
        return best

    def wall_array(self) -> np.ndarray:
        """[`wall_boxes`][] as a read-only array ``(K, 4)`` of ``x0, y0, x1, y1``."""
        return self._box_array

    @functools.cached_property
    def _box_array(self) -> np.ndarray:
        boxes = np.array(self._wall_boxes, dtype=np.float64).reshape(-1, 4)
        boxes.setflags(write=False)
        return boxes

    def _disc_fits(self, x: float, y: float, radius: float) -> bool:
        """``not disc_collides`` of one point, in Python floats (the same tests, box by box)."""
        h, w = self.shape
        if min(x, h - x, y, w - y) <= radius:
            return False
        for x0, y0, x1, y1 in self._box_list:
            if math.hypot(max(x0 - x, x - x1, 0.0), max(y0 - y, y - y1, 0.0)) <= radius:
                return False
        return True

    @functools.cached_property
    def _box_list(self) -> list[tuple[float, float, float, float]]:
        return [tuple(b) for b in self._wall_boxes]

    def disc_collides(self, points: np.ndarray, radius: float) -> np.ndarray:
        """Whether a disc of ``radius`` centred at each point ``(..., 2)`` touches a wall or leaves the map."""
        return self.clearance(points) <= radius

    def cell_of(self, point: tuple[float, float]) -> tuple[int, int]:
        return (int(np.floor(point[0])), int(np.floor(point[1])))

    def check_point(self, point: tuple[float, float], *, what: str, radius: float = 0.0) -> None:
        """Raise `MazeError` naming the cell if ``point`` (with a disc of ``radius``) is not free."""
        x, y = float(point[0]), float(point[1])
        if not (np.isfinite(x) and np.isfinite(y)):
            raise MazeError(f"{what} {point} is not finite")
        h, w = self.shape
        if not (0.0 <= x <= h and 0.0 <= y <= w):
            raise MazeError(f"{what} ({x:g}, {y:g}) lies outside the map [0, {h}] x [0, {w}]")
        i, j = min(int(x), h - 1), min(int(y), w - 1)
        if self.walls[i, j]:
            raise MazeError(f"{what} ({x:g}, {y:g}) lies inside wall cell (row {i}, column {j})")
        if radius > 0.0 and self.disc_collides(np.array([x, y]), radius):
            cell = self._nearest_wall_cell(np.array([x, y]))
            raise MazeError(
                f"{what} ({x:g}, {y:g}) is within the vehicle radius {radius:g} of a wall "
                f"(nearest: {cell}); move it away from the wall"
            )

    def _nearest_wall_cell(self, p: np.ndarray) -> str:
        h, w = self.shape
        side = min((p[0], "the map edge x=0"), (h - p[0], f"the map edge x={h}"),
                   (p[1], "the map edge y=0"), (w - p[1], f"the map edge y={w}"))
        best = (float(side[0]), side[1])
        for i, j in zip(*np.nonzero(self.walls)):
            d = float(np.hypot(max(i - p[0], p[0] - i - 1, 0.0), max(j - p[1], p[1] - j - 1, 0.0)))
            best = min(best, (d, f"wall cell (row {i}, column {j})"))
        return best[1]

    def sample_free(self, rng: np.random.Generator, radius: float, *, avoid: tuple[float, float] | None = None,
                    avoid_radius: float = 0.0, max_tries: int = 100_000,
                    connected_to: tuple[float, float] | None = None) -> tuple[float, float]:
        """A position drawn uniformly from where a disc of ``radius`` fits (rejection sampling).

        ``avoid``/``avoid_radius`` exclude a region (the goal region, so an episode never starts solved);
        ``connected_to`` keeps the positions in that point's region ([`regions`][]): reachable from it.
        """
        h, w = self.shape
        region = None if connected_to is None else self.region_of(connected_to)
        for _ in range(max_tries // 64 + 1):
            cand = rng.uniform((radius, radius), (h - radius, w - radius), size=(64, 2))
            # The first few candidates one at a time in Python (on most maps the first fits), the rest at once:
            # either way the first candidate that passes every test is the one returned.
            for x, y in cand[:_FIRST_ONE_BY_ONE].tolist():
                if avoid is not None and not math.hypot(x - avoid[0], y - avoid[1]) > avoid_radius:
                    continue
                if region is not None and self._regions[min(int(x), h - 1), min(int(y), w - 1)] != region:
                    continue
                if self._disc_fits(x, y, radius):
                    return (x, y)
            cand = cand[_FIRST_ONE_BY_ONE:]
            ok = ~self.disc_collides(cand, radius)
            if avoid is not None:
                ok &= np.hypot(cand[:, 0] - avoid[0], cand[:, 1] - avoid[1]) > avoid_radius
            if region is not None:
                cells = np.minimum(cand.astype(int), (h - 1, w - 1))
                ok &= self._regions[cells[:, 0], cells[:, 1]] == region
            if ok.any():
                p = cand[np.argmax(ok)]
                return (float(p[0]), float(p[1]))
        where = "" if connected_to is None else f" connected to ({connected_to[0]:g}, {connected_to[1]:g})"
        apart = "" if avoid is None else f" farther than {avoid_radius:g} from ({avoid[0]:g}, {avoid[1]:g})"
        raise MazeError(f"maze {self.name!r}: no free position for a vehicle of radius {radius:g}{where}{apart}")


def as_point(value, what: str) -> tuple[float, float]:
    """``value``, a pair ``(x, y)`` of real numbers (a tuple, list or array of two; never a string, whose
    characters would read as digits, nor bools), as floats; a `MazeError` naming ``what`` otherwise."""
    pair = list(value) if isinstance(value, (tuple, list, np.ndarray)) and np.ndim(value) == 1 else None
    if pair is None or len(pair) != 2 or not all(is_number(v) for v in pair):
        raise MazeError(f"{what} must be a pair (x, y) of numbers, got {shown(value)}")
    return (float(pair[0]), float(pair[1]))


def as_maze(value, what: str, *, start=None, goal=None) -> Maze:
    """``value``, a [`Maze`][] or a shipped maze's name ([`MAPS`][]), with ``start`` / ``goal`` in place of its
    own where given, or the ASCII text of one (``start`` / ``goal`` where it has no ``S`` / ``G``); a
    `MazeError` naming ``what`` otherwise. Every reader of a map takes these three alike."""
    if isinstance(value, Maze) or (isinstance(value, str) and value in MAPS):
        maze = value if isinstance(value, Maze) else get_maze(value)
        if start is None and goal is None:
            return maze
        return maze.with_points(maze.start if start is None else as_point(start, "start"),
                                maze.goal if goal is None else as_point(goal, "goal"))
    if isinstance(value, str):
        return Maze.from_ascii(value, name="Maze", start=None if start is None else as_point(start, "start"),
                               goal=None if goal is None else as_point(goal, "goal"))
    raise MazeError(f"{what} must be a mjrisk.sim.maze.Maze or ASCII text, got {type(value).__name__}")


# ---------------------------------------------------------------------- shipped maps
_ONE_OBSTACLE = """
...........
...........
...........
...........
...........
....###....
...........
...........
...........
...........
...........
"""

_TWO_ROOMS = """
...........
...........
...........
...........
...........
#...###...#
...........
...........
...........
...........
...........
"""

_FOUR_ROOMS = """
.....#.....
.....#.....
...........
.....#.....
.....#.....
#.####.....
.....###.##
.....#.....
.....#.....
...........
.....#.....
"""

_FLYTRAP_BIG = """
##...................##
###########.###########
.#........#.#........#.
.#........#.#........#.
.#........#.#........#.
.#........#.#........#.
.#...................#.
.#...................#.
.#...................#.
.#...................#.
.#####...........#####.
.......................
.#####...........#####.
.#...................#.
.#...................#.
.#...................#.
.#...................#.
.#........#.#........#.
.#........#.#........#.
.#........#.#........#.
.#........#.#........#.
###########.###########
##...................##
"""

#: The shipped maps: ASCII text, start and goal as in the paper's released code (on cell corners).
MAPS: dict[str, tuple[str, tuple[float, float], tuple[float, float]]] = {
    "OneObstacle": (_ONE_OBSTACLE, (2.0, 5.0), (9.0, 5.0)),
    "TwoRooms": (_TWO_ROOMS, (1.0, 5.0), (9.0, 5.0)),
    "FourRooms": (_FOUR_ROOMS, (1.0, 1.0), (9.0, 9.0)),
    "FlyTrapBig": (_FLYTRAP_BIG, (4.0, 4.0), (4.0, 18.0)),
}


def get_maze(name: str) -> Maze:
    """A shipped maze by name (see [`MAPS`][])."""
    try:
        text, start, goal = MAPS[name]
    except KeyError:
        raise KeyError(f"unknown maze {name!r}; shipped mazes: {', '.join(MAPS)}") from None
    return Maze.from_ascii(text, name=name, start=start, goal=goal)
