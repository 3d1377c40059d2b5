import math

import numpy as np
import pytest
from scipy import ndimage

from mjrisk.sim import mazegen
from mjrisk.sim.maze import Maze, MazeError
from mjrisk.sim.mazegen import FAMILIES, MAX_SIDE, MIN_SIDE, random_maze, sample_start_goal

SHAPES = [(5, 5), (11, 11), (8, 13), (20, 7), (64, 64)]
RADIUS = 0.1


def narrow_cells(walls: np.ndarray) -> np.ndarray:
    """The free cells in a passage 1 cell wide, ``(h, w)`` bool; outside the map counts as wall.

    A cell is flagged with walls directly on two opposite sides (left and right, or above and below), or in a
    1-wide slot between staggered walls: a wall on one side, and one diagonally across on the other side next
    to a free cell beside it (e.g. walls at (i-1, j) and (i+1, j+1) with (i, j+1) free: the corners
    (i, j+1) and (i+1, j+1) of the two walls are 1 apart, across the free cells' shared edge).
    """
    h, w = walls.shape
    wall = np.pad(np.asarray(walls, dtype=bool), 1, constant_values=True)

    def at(di, dj, grid=wall):
        return grid[1 + di:h + 1 + di, 1 + dj:w + 1 + dj]

    def free(di, dj):
        return ~at(di, dj)

    bad = (at(-1, 0) & at(1, 0)) | (at(0, -1) & at(0, 1))
    for s in (-1, 1):
        for d in (-1, 1):
            bad |= at(d, 0) & at(-d, s) & free(0, s)  # across rows, staggered by a column
            bad |= at(0, d) & at(s, -d) & free(s, 0)  # across columns, staggered by a row
    return bad & free(0, 0)


def maps(families=FAMILIES, shapes=SHAPES, seeds=range(6)):
    for family in families:
        for shape in shapes:
            for seed in seeds:
                yield random_maze(shape, family, seed)


# ---------------------------------------------------------------------- start, goal, connectivity
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("shape", SHAPES)
def test_start_and_goal_are_free_connected_and_apart(family, shape):
    for seed in range(8):
        maze = random_maze(shape, family, seed)
        assert maze.shape == shape and maze.name == f"{family}-{shape[0]}x{shape[1]}"
        maze.check_point(maze.start, what="start", radius=RADIUS)
        maze.check_point(maze.goal, what="goal", radius=RADIUS)
        assert maze.region_of(maze.start) == maze.region_of(maze.goal) >= 0
        assert math.dist(maze.start, maze.goal) >= 3.0


@pytest.mark.parametrize("family", FAMILIES)
def test_every_map_is_one_region(family):
    for maze in maps([family]):
        assert maze.regions().max() == 0, maze.to_ascii()


def test_separation_and_name_are_honoured():
    maze = random_maze((15, 15), "blocks", 4, min_separation=8.0, name="custom")
    assert maze.name == "custom" and math.dist(maze.start, maze.goal) >= 8.0


def test_region_count_matches_maze_regions(rng):
    for _ in range(200):
        walls = rng.random((7, 9)) < 0.45
        walls[0, 0] = False
        assert mazegen._n_regions(walls) == Maze("m", walls, (0.5, 0.5), (0.5, 0.5)).regions().max() + 1
    pinch = np.array([[0, 1], [1, 0]], dtype=bool)  # walls meeting at a corner seal it
    assert mazegen._n_regions(pinch) == 2


def test_start_and_goal_in_the_start_region_of_a_split_map():
    walls = np.zeros((5, 12), dtype=bool)
    walls[:, 5] = True  # two regions, 5 and 6 columns wide
    maze = Maze("split", walls, (0.5, 0.5), (0.5, 0.5))
    for seed in range(20):
        start, goal = sample_start_goal(maze, seed)
        assert maze.region_of(start) == maze.region_of(goal) and math.dist(start, goal) >= 3.0


def test_a_region_too_small_for_the_separation_is_refused():
    walls = np.ones((11, 11), dtype=bool)
    walls[4:6, 4:6] = False  # a 2 x 2 room: no two points 3 apart
    maze = Maze("cell", walls, (5.0, 5.0), (5.0, 5.0))
    with pytest.raises(MazeError, match=r"maze 'cell': no start and goal more than 3 apart"):
        sample_start_goal(maze, 0)
    assert sample_start_goal(maze, 0, min_separation=1.0)  # a shorter separation fits


# ---------------------------------------------------------------------- reproducibility
@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_map(family):
    for seed in (0, 7, 123):
        a, b = random_maze((13, 11), family, seed), random_maze((13, 11), family, seed)
        c = random_maze((13, 11), family, np.random.default_rng(seed))
        for other in (b, c):
            assert np.array_equal(a.walls, other.walls) and a.start == other.start and a.goal == other.goal


@pytest.mark.parametrize("family", FAMILIES)
def test_different_seeds_give_different_maps(family):
    walls = {random_maze((11, 11), family, seed).walls.tobytes() for seed in range(20)}
    assert len(walls) >= 15
    assert len({random_maze((11, 11), family, seed).start for seed in range(20)}) == 20


# ---------------------------------------------------------------------- passage width
@pytest.mark.parametrize("family", FAMILIES)
def test_no_passage_is_one_cell_wide(family):
    for maze in maps([family], shapes=SHAPES + [(6, 9), (7, 16), (31, 23)], seeds=range(12)):
        assert not narrow_cells(maze.walls).any(), f"{maze.name}\n{maze.to_ascii()}"


@pytest.mark.parametrize(
    "text",
    [
        # a 1-wide corridor between two rooms
        """
        ....#....
        ....#....
        .........
        ....#....
        ....#....
        """,
        # a 1-wide corridor along the map edge, under wall ends
        """
        .........
        .#..#..#.
        .#..#..#.
        """,
        # a 1-wide slot between staggered walls
        """
        ......
        ###...
        ......
        ...###
        ......
        ......
        """,
        # a 1-wide ring around a block
        """
        .....
        .###.
        .###.
        .....
        """,
    ],
)
def test_the_width_check_flags_one_wide_passages(text):
    walls = Maze.from_ascii(text, start=(0.5, 0.5), goal=(0.5, 0.5)).walls
    assert narrow_cells(walls).any()


def test_the_width_check_passes_two_wide_passages():
    text = """
    ....#.....
    ....#.....
    ..........
    ..........
    ....#..###
    ....#.....
    ....#.....
    """
    assert not narrow_cells(Maze.from_ascii(text, start=(0.5, 0.5), goal=(0.5, 0.5)).walls).any()


# ---------------------------------------------------------------------- the families
def test_rooms_have_two_to_four_rooms_and_doors_of_the_door_widths():
    counts = set()
    for seed in range(40):
        for shape in ((5, 5), (11, 11), (9, 17), (40, 40)):
            walls, doors, rooms = mazegen._room_layout(shape, np.random.default_rng(seed))
            assert 2 <= len(rooms) <= 4
            assert mazegen._n_regions(walls | doors) == len(rooms)  # doors closed: the rooms are apart
            labels, n = ndimage.label(doors)
            assert set(np.bincount(labels.ravel())[1:]) <= set(mazegen.DOOR_WIDTHS) and 1 <= n <= 2 * (len(rooms) - 1)
            counts.add(len(rooms))
    assert counts == {2, 3, 4}


def test_blocks_are_small_rectangles():
    for maze in maps(["blocks"], shapes=[(11, 11), (20, 30), (64, 64)], seeds=range(10)):
        labels, n = ndimage.label(maze.walls, structure=np.ones((3, 3)))  # touching corners join a block
        for k, box in enumerate(ndimage.find_objects(labels), 1):
            piece = labels[box] == k
            assert piece.all() and max(piece.shape) <= 3  # a full rectangle of 1 x 1 to 3 x 3 cells
        assert 0.08 <= maze.walls.mean() <= 0.25


def test_corridors_have_one_thick_walls_and_loops():
    for maze in maps(["corridors"], shapes=[(11, 11), (14, 20), (32, 32)], seeds=range(10)):
        w = maze.walls
        assert not (w[:-1, :-1] & w[1:, :-1] & w[:-1, 1:] & w[1:, 1:]).any()  # no 2 x 2 of wall
        labels, _ = ndimage.label(w, structure=np.ones((3, 3)))
        edge = set(labels[0]) | set(labels[-1]) | set(labels[:, 0]) | set(labels[:, -1])
        assert set(labels[w]) - edge, maze.to_ascii()  # a wall off the edge: a loop runs around it


def test_a_corridor_lattice_fills_its_side():
    rng = np.random.default_rng(0)
    for side in range(MIN_SIDE, MAX_SIDE + 1):
        spans = mazegen._lattice(side, rng)
        assert spans[0][0] == 0 and spans[-1][1] == side
        assert all(b[0] == a[1] + 1 for a, b in zip(spans, spans[1:]))  # 1-cell walls between corridors
        widths = {b - a for a, b in spans}  # the side's leftover cells widen its corridors
        assert min(widths) >= mazegen.CORRIDOR_WIDTH and max(widths) <= 2 * mazegen.CORRIDOR_WIDTH


# ---------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"family": "spiral"}, "family must be one of rooms, blocks, corridors, got 'spiral'"),
        ({"shape": (4, 11)}, "shape must be .* from 5 to 64, got \\(4, 11\\)"),
        ({"shape": (65, 11)}, "shape must be .* from 5 to 64"),
        ({"shape": (11.5, 11)}, "shape must be .* an int"),
        ({"shape": True}, "shape must be"),
        ({"shape": (True, 11)}, "shape must be"),
        ({"shape": (11, 11, 11)}, "shape must be"),
        ({"shape": "11x11"}, "shape must be"),
        ({"rng": -1}, "rng must be"),
        ({"rng": 1.5}, "rng must be"),
        ({"radius": 0.5}, "radius must be"),
        ({"min_separation": float("nan")}, "min_separation must be"),
    ],
)
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(MazeError, match=message):
        random_maze(**kwargs)


def test_no_pair_on_any_draw_is_refused():
    with pytest.raises(MazeError, match=r"no 'rooms' map of shape 5x5 with a start and goal more than 50 apart"):
        random_maze((5, 5), "rooms", 0, min_separation=50.0)
