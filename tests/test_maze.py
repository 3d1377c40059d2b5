import numpy as np
import pytest

from mjrisk.sim.maze import MAPS, Maze, MazeError, get_maze

from .conftest import MAZE_NAMES


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_wall_boxes_cover_exactly_the_wall_cells(name):
    maze = get_maze(name)
    cover = np.zeros(maze.shape, dtype=int)
    for b in maze.wall_boxes():
        cover[int(b.x0):int(b.x1), int(b.y0):int(b.y1)] += 1
    assert np.array_equal(cover, maze.walls.astype(int))  # disjoint and exact


def test_wall_boxes_merge_runs_into_few_boxes():
    assert len(get_maze("OneObstacle").wall_boxes()) == 1
    assert len(get_maze("TwoRooms").wall_boxes()) == 3
    assert len(get_maze("FlyTrapBig").wall_boxes()) < int(get_maze("FlyTrapBig").walls.sum()) // 5


def test_random_maps_are_covered_exactly(rng):
    for _ in range(50):
        walls = rng.random((7, 9)) < 0.4
        walls[0, 0] = False
        text = "\n".join("".join("#" if w else "." for w in row) for row in walls)
        maze = Maze.from_ascii(text, start=(0.5, 0.5), goal=(0.5, 0.5))
        cover = np.zeros(walls.shape, dtype=int)
        for b in maze.cell_boxes():
            cover[int(b.x0):int(b.x1), int(b.y0):int(b.y1)] += 1
        assert np.array_equal(cover, walls.astype(int))
        assert maze.wall_boxes() == maze.cell_boxes() + maze.seal_boxes()  # the solid geometry: cells and seals


def test_paper_maps():
    one = get_maze("OneObstacle")
    assert one.shape == (11, 11) and one.start == (2.0, 5.0) and one.goal == (9.0, 5.0)
    assert np.argwhere(one.walls).tolist() == [[5, 4], [5, 5], [5, 6]]
    assert get_maze("TwoRooms").to_ascii().splitlines()[5] == "#...###...#"
    assert get_maze("FlyTrapBig").shape == (23, 23)
    assert get_maze("FlyTrapBig").start == (4.0, 4.0) and get_maze("FlyTrapBig").goal == (4.0, 18.0)


def test_ascii_start_and_goal_default_to_cell_centres():
    maze = Maze.from_ascii("S..\n.#.\n..G")
    assert maze.start == (0.5, 0.5) and maze.goal == (2.5, 2.5)
    assert maze.to_ascii() == "...\n.#.\n..."


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("S..\n..\n..G", "row 1 has 2 columns"),
        ("S..\n.x.\n..G", "row 1, column 1: unknown character 'x'"),
        ("###\n###", "no free cell"),
        ("S.S\n...\n..G", "2 'S' cells (row 0 column 0, row 0 column 2)"),
        ("S..\n...\n.GG", "2 'G' cells"),
        ("...\n...", "no 'S' cell"),
        ("", "empty"),
    ],
)
def test_malformed_maps_are_refused_with_the_place(text, message):
    with pytest.raises(MazeError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Maze.from_ascii(text)


def test_start_or_goal_in_a_wall_names_the_cell():
    with pytest.raises(MazeError, match=r"wall cell \(row 1, column 1\)"):
        Maze.from_ascii("S..\n.#.\n..G", start=(1.5, 1.5))
    with pytest.raises(MazeError, match="outside the map"):
        Maze.from_ascii("S..\n...\n..G", goal=(3.5, 1.0))


def test_disc_collision_and_clearance():
    maze = get_maze("OneObstacle")  # wall cells x in [5, 6], y in [4, 7]
    pts = np.array([[4.85, 5.5], [4.95, 5.5], [2.0, 5.0], [0.05, 3.0], [6.0, 7.05]])
    assert maze.clearance(pts) == pytest.approx([0.15, 0.05, 2.0, 0.05, 0.05])
    assert maze.disc_collides(pts, 0.1).tolist() == [False, True, False, True, True]


def test_sample_free_is_free_and_avoids_the_goal(rng):
    maze = get_maze("FourRooms")
    for _ in range(200):
        p = maze.sample_free(rng, 0.1, avoid=maze.goal, avoid_radius=1.2)
        assert not maze.disc_collides(np.array(p), 0.1)
        assert np.hypot(p[0] - maze.goal[0], p[1] - maze.goal[1]) > 1.2


def test_unknown_maze_name():
    with pytest.raises(KeyError, match="shipped mazes: " + ", ".join(MAPS)):
        get_maze("Nope")
