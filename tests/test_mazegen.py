import hashlib
import math

import numpy as np
import pytest
from scipy import ndimage

from mjrisk.sim import mazegen
from mjrisk.sim.maze import Maze, MazeError
from mjrisk.sim.mazegen import ALL_FAMILIES, FAMILIES, MAX_SIDE, MIN_SIDE, NEW_FAMILIES, random_maze, sample_start_goal
from mjrisk.sim.perception import Route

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
        ({"family": "caves"}, "family must be one of rooms, blocks, corridors, spiral, serpentine, l_walls, "
                              "pillars, got 'caves'"),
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


# ---------------------------------------------------------------------- the new families
NEW_SHAPES = [(5, 5), (8, 13), (24, 24), (40, 40)]


def not_three_wide(walls: np.ndarray, width: int = 3) -> np.ndarray:
    """The free cells a ``width x width`` square of free cells inside the map cannot reach, ``(h, w)`` bool; all of
    them where the squares that fit are not one region (moving a square a cell at a time, it cannot go from one
    to another: a passage narrower than ``width`` lies between, e.g. two squares that meet at a corner).

    Where this flags nothing and [`narrow_cells`][] nothing either, every passage is ``width`` or more wide."""
    free = ~np.asarray(walls, dtype=bool)
    h, w = free.shape
    s = np.zeros((h + 1, w + 1), dtype=int)
    s[1:, 1:] = free.cumsum(0).cumsum(1)
    k = width
    fits = (s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]) == k * k  # by the square's top-left cell
    reached = np.zeros_like(free)
    for di in range(k):
        for dj in range(k):
            reached[di:di + fits.shape[0], dj:dj + fits.shape[1]] |= fits
    if ndimage.label(fits)[1] > 1:
        return free
    return free & ~reached


@pytest.mark.parametrize(
    "text",
    [
        # a 2-wide corridor between two rooms
        """
        ....#....
        ....#....
        .........
        .........
        ....#....
        ....#....
        """,
        # a 2-wide gap between a block and the map edge
        """
        ........
        ........
        ........
        ........
        ...##...
        ........
        ........
        """,
        # two rooms that meet at a corner only (a diagonal pinch: no wall cell on either side of the free ones)
        """
        ...####
        ...####
        .......
        ###....
        ###....
        ###....
        """,
    ],
)
def test_the_three_wide_check_flags_narrower_passages(text):
    walls = Maze.from_ascii(text, start=(0.5, 0.5), goal=(0.5, 0.5)).walls
    assert not_three_wide(walls).any()


def test_the_three_wide_check_passes_three_wide_passages():
    text = """
    ...#.....
    ...#.....
    .........
    .........
    .........
    ...#...##
    ...#.....
    ...#.....
    ...#.....
    """
    walls = Maze.from_ascii(text, start=(0.5, 0.5), goal=(0.5, 0.5)).walls
    assert not not_three_wide(walls).any() and not narrow_cells(walls).any()


@pytest.mark.parametrize("family", NEW_FAMILIES)
def test_new_families_are_one_region_with_passages_three_wide(family):
    for maze in maps([family], shapes=NEW_SHAPES + [(5, 13), (7, 16), (20, 7), (31, 23), (64, 64)], seeds=range(8)):
        assert maze.regions().max() == 0, f"{maze.name}\n{maze.to_ascii()}"
        assert not narrow_cells(maze.walls).any(), f"{maze.name}\n{maze.to_ascii()}"
        assert not not_three_wide(maze.walls).any(), f"{maze.name}\n{maze.to_ascii()}"
        maze.check_point(maze.start, what="start", radius=RADIUS)
        maze.check_point(maze.goal, what="goal", radius=RADIUS)
        assert math.dist(maze.start, maze.goal) >= 3.0 and maze.name.startswith(family)


def test_the_old_families_keep_three_wide_passages_too():
    # the check the new families are held to, on the old corridors and blocks (rooms may be 2 wide on small maps)
    for maze in maps(["corridors", "blocks"], shapes=[(8, 13), (24, 24)], seeds=range(4)):
        assert not not_three_wide(maze.walls).any(), f"{maze.name}\n{maze.to_ascii()}"


@pytest.mark.parametrize("family", NEW_FAMILIES)
def test_new_families_same_seed_same_map(family):
    for shape in NEW_SHAPES:
        for seed in (0, 7):
            a, b = random_maze(shape, family, seed), random_maze(shape, family, seed)
            c = random_maze(shape, family, np.random.default_rng(seed))
            for other in (b, c):
                assert np.array_equal(a.walls, other.walls) and a.start == other.start and a.goal == other.goal


@pytest.mark.parametrize("family", NEW_FAMILIES)
def test_new_families_different_seeds_give_different_maps(family):
    # a 5 x 5 map has no room for a turn, a piece or a pillar 3 cells from the next wall: open, each family's
    # simplest version (only its start and goal differ); the larger ones vary
    for shape, least in (((5, 5), 1), ((8, 13), 4), ((24, 24), 15), ((40, 40), 15)):
        drawn = [random_maze(shape, family, seed) for seed in range(20)]
        assert len({m.walls.tobytes() for m in drawn}) >= least, shape
        assert len({m.start for m in drawn}) == 20
    assert not random_maze((5, 5), family, 0).walls.any()


def test_the_old_families_draw_what_they_drew():
    # FAMILIES is the default of the training env and of shipped policies' metadata: adding families changed none
    # of their draws (the digest of these maps, starts and goals as the module drew them before the new families)
    assert FAMILIES == ("rooms", "blocks", "corridors") and ALL_FAMILIES == FAMILIES + NEW_FAMILIES
    h = hashlib.sha256()
    for family in FAMILIES:
        for shape in ((5, 5), (12, 12), (9, 17), (40, 40)):
            for seed in range(5):
                m = random_maze(shape, family, seed)
                h.update(m.walls.tobytes())
                h.update(f"{m.start[0]:.9f},{m.start[1]:.9f},{m.goal[0]:.9f},{m.goal[1]:.9f}".encode())
    assert h.hexdigest() == "a5828cd2c2031d517f2e6dfc34a6889284b0e96d7ad15a4797e33cf117c6c7c8"


@pytest.mark.parametrize("family", ["spiral", "serpentine"])
def test_spiral_and_serpentine_routes_are_long(family):
    ratios = []
    for seed in range(12):
        maze = random_maze((24, 24), family, seed)
        route = Route(maze, maze.goal)
        length = route.geodesic_one(*maze.start)
        ratios.append(length / math.dist(maze.start, maze.goal))
        # the start and the goal at the two ends: the route is (nearly) the longest one on the map
        assert length >= 0.9 * route.distance[np.isfinite(route.distance)].max(), maze.to_ascii()
    assert np.mean(ratios) >= 2.0 * (2 if family == "spiral" else 1)


def test_spirals_wind_more_on_larger_maps():
    def turns(maze):  # the corners the wall line makes (cells of wall with a wall neighbour across rows and columns)
        w = np.pad(maze.walls, 1)
        up, down, left, right = w[:-2, 1:-1], w[2:, 1:-1], w[1:-1, :-2], w[1:-1, 2:]
        return int((maze.walls & (up | down) & (left | right)).sum())

    for seed in range(6):
        small, large = random_maze((8, 13), "spiral", seed), random_maze((40, 40), "spiral", seed)
        assert turns(small) <= 2 and turns(large) >= 15
        assert Route(large, large.goal).geodesic_one(*large.start) >= 300  # 10 x 10 corridor nodes, one after another
        w = large.walls
        assert not (w[:-1, :-1] & w[1:, :-1] & w[:-1, 1:] & w[1:, 1:]).any()  # walls 1 cell thick
        assert ndimage.label(w, structure=np.ones((3, 3)))[1] == 1  # one wall line


def test_spirals_turn_both_ways_and_serpentines_run_both_ways():
    turns = set()
    for seed in range(40):
        maze = random_maze((24, 24), "spiral", seed)
        outer, inner = (maze.start, maze.goal) if math.dist(maze.start, (12, 12)) > math.dist(maze.goal, (12, 12)) \
            else (maze.goal, maze.start)
        ahead = np.subtract(Route(maze, inner).waypoint(*outer), outer)  # the way the route leaves the outer end
        out = np.subtract(outer, (12, 12))
        turns.add(float(np.sign(out[0] * ahead[1] - out[1] * ahead[0])))  # clockwise or counter-clockwise
    assert turns == {-1.0, 1.0}
    axes = set()
    for seed in range(20):
        walls = random_maze((24, 24), "serpentine", seed).walls
        full_rows, full_cols = walls.sum(1) >= 24 - 4, walls.sum(0) >= 24 - 4
        assert full_rows.any() != full_cols.any()  # wall lines across the rows or across the columns
        lines = walls[full_rows] if full_rows.any() else walls.T[full_cols]
        assert len(lines) >= 4 and lines.sum() == walls.sum()  # nothing but the lines
        gaps_right = [bool(not line[-1]) for line in lines]  # each line's gap at the right end or the left
        assert all(a != b for a, b in zip(gaps_right, gaps_right[1:]))  # the turn gaps alternate ends
        axes.add(bool(full_rows.any()))
    assert axes == {True, False}


def test_l_walls_are_thin_bent_pieces_apart():
    kinds = set()
    for maze in maps(["l_walls"], shapes=[(12, 12), (24, 24), (40, 40)], seeds=range(10)):
        w = maze.walls
        edge = np.zeros_like(w)
        edge[[0, -1], :] = edge[:, [0, -1]] = True
        labels, n = ndimage.label(w, structure=np.ones((3, 3)))
        assert n >= 1, maze.to_ascii()
        for k, box in enumerate(ndimage.find_objects(labels), 1):
            piece = labels[box] == k
            # the arms: full sides of the piece's box, 2 for an L (one across, one along) and 3 for a U, and
            # nothing else
            sides = [(0, slice(None)), (-1, slice(None)), (slice(None), 0), (slice(None), -1)]
            arms = [side for side in sides if piece[side].all()]
            drawn = np.zeros_like(piece)
            for side in arms:
                drawn[side] = True
            assert (drawn == piece).all() and min(piece.shape) >= 2, maze.to_ascii()
            assert len(arms) == 3 or (len(arms) == 2 and piece.sum() == sum(piece.shape) - 1), maze.to_ascii()
            assert max(piece.shape) <= max(mazegen.ARM_LENGTHS[1], mazegen.U_BASES[1])
            kinds.add(len(arms))
            # no other piece within BLOCK_GAP cells (Chebyshev), and the map edge touched at one cell at most
            grown = ndimage.binary_dilation(labels == k, structure=np.ones((3, 3)), iterations=mazegen.BLOCK_GAP)
            assert set(np.unique(labels[grown]).tolist()) <= {0, k}, maze.to_ascii()
            assert (edge & (labels == k)).sum() <= 1, maze.to_ascii()
    assert kinds == {2, 3}  # both Ls and Us


def test_pillars_are_a_lattice_of_equal_squares():
    sizes, removed = set(), set()
    for maze in maps(["pillars"], shapes=[(12, 12), (24, 24), (40, 40)], seeds=range(10)):
        labels, n = ndimage.label(maze.walls, structure=np.ones((3, 3)))
        boxes = ndimage.find_objects(labels)
        side = {labels[b].shape for b in boxes}
        assert len(side) == 1 and all((labels[b] > 0).all() for b in boxes)  # full squares, all of one size
        (sq,) = side
        assert sq[0] == sq[1] and sq[0] in mazegen.PILLAR_SIZES
        rows, cols = {b[0].start for b in boxes}, {b[1].start for b in boxes}
        removed.add(n < len(rows) * len(cols))
        assert n <= len(rows) * len(cols)  # on the lattice of their rows and columns
        gaps = np.diff(sorted(rows)).tolist() + np.diff(sorted(cols)).tolist()
        assert min(gaps, default=99) >= sq[0] + 3  # 3 free cells or more between two
        h, w = maze.shape
        assert min(rows) >= 3 and min(cols) >= 3 and max(rows) + sq[0] <= h - 3 and max(cols) + sq[0] <= w - 3
        sizes.add(sq[0])
    assert sizes == {1, 2} and removed == {True, False}


def test_an_env_draws_spirals():
    import gymnasium as gym

    from mjrisk.envs.random_maze import check_families

    env = gym.make("mjrisk/RandomMaze-Point-v0", maze_families=["spiral"], maze_size=[24, 24])
    try:
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            maze = env.unwrapped.maze
            assert maze.name == "spiral-24x24" and np.isfinite(obs).all()
            for _ in range(5):
                obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                assert np.isfinite(obs).all() and np.isfinite(reward)
    finally:
        env.close()
    assert check_families(["pillars", "rooms"]) == ("pillars", "rooms")
    with pytest.raises(ValueError, match="maze_families must be a non-empty list of rooms, .*, pillars"):
        check_families(["caves"])
