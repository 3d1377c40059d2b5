"""The classical risk-bounded planner (mjrisk.plan.lattice): certified plans keep the bound by a check apart from
the search, its refusals say why, its lower bound is a bound, and its moves never touch a wall."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mjrisk  # noqa: F401  (registers the ids)
from mjrisk.experiments.evaluation import score_path
from mjrisk.plan.ira import plan_ira, widest_passage
from mjrisk.plan.lattice import _segments_hit_boxes, plan_lattice
from mjrisk.sim.maze import Maze, MazeError

# A new user's map: a 3-wide L corridor (IRA's uniform first allocation does not fit it).
L_CORRIDOR = """
############
#S.........#
#..........#
#..........#
########...#
########...#
########...#
########...#
########...#
########...#
########.G.#
############
"""


def _check_plan(maze, result, delta):
    plan = result.plan
    assert plan.certified, plan.reason
    s = score_path(maze, plan.positions, goal=plan.goal, goal_radius=plan.goal_radius)
    assert s["success"] == 1.0 and s["risk"] <= delta
    assert plan.risk == pytest.approx(s["risk"], abs=1e-12)
    assert np.abs(plan.actions).max() <= 1.0 + 1e-12  # every move one step of the point mass
    dense = np.concatenate([a + np.linspace(0, 1, 200)[:, None] * (b - a)
                            for a, b in zip(plan.positions[:-1], plan.positions[1:])])
    assert not maze.disc_collides(dense, 0.1).any()


@pytest.mark.parametrize("name", ["OneObstacle", "TwoRooms", "FlyTrapBig"])
@pytest.mark.parametrize("delta", [0.05, 0.2])
def test_certified_plans_on_the_shipped_maps_keep_the_bound(name, delta):
    from mjrisk.sim.maze import get_maze

    maze = get_maze(name)
    _check_plan(maze, plan_lattice(maze, delta), delta)


def test_plans_where_ira_cannot_and_ira_says_which_cause():
    maze = Maze.from_ascii(L_CORRIDOR)
    for delta in (0.1, 0.2):
        _check_plan(maze, plan_lattice(maze, delta), delta)
        ira = plan_ira(maze, delta, n_waypoints=20)
        assert not ira.success
        assert "narrowest passage is" in ira.status and "wall margin of" in ira.status
    short = plan_ira(maze, 0.2, n_waypoints=6)
    assert "the waypoints cannot reach" in short.status or "units away per axis" in short.status


def test_widest_passage_of_a_corridor():
    maze = Maze.from_ascii(L_CORRIDOR)
    assert widest_passage(maze, maze.start, maze.goal, 1.2) == pytest.approx(1.5, abs=0.06)  # 3 wide


def test_the_plan_executes_in_the_env_on_the_same_map():
    maze = Maze.from_ascii(L_CORRIDOR)
    plan = plan_lattice(maze, 0.1).plan
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=L_CORRIDOR).unwrapped
    env.reset(seed=0)
    risks = []
    for k, a in enumerate(plan.actions):
        _, _, terminated, _, info = env.step(a)
        assert not info["collision"]
        assert np.allclose(env.position, plan.positions[k + 1], atol=1e-9)
        risks.append(info["risk"])
        if terminated:
            break
    assert terminated and k == len(plan.actions) - 1
    assert 1.0 - np.prod(1.0 - np.array(risks)) == pytest.approx(plan.risk, rel=1e-9)


def test_the_lower_bound_is_below_every_feasible_lattice_path():
    for name, delta in (("OneObstacle", 0.05), ("TwoRooms", 0.1), ("FlyTrapBig", 0.2)):
        raw = plan_lattice(name, delta, smooth=False)
        assert raw.lower_bound <= raw.plan.distance + 1e-9
        assert 0.0 <= raw.dual_gap
        smooth = plan_lattice(name, delta)
        assert smooth.plan.distance <= raw.plan.distance + 1e-9  # smoothing never lengthens


def test_a_loose_bound_gives_the_shortest_path_and_a_zero_gap():
    result = plan_lattice("OneObstacle", 1.0, smooth=False)
    assert result.multiplier == 0.0 and result.dual_gap == 0.0
    tighter = plan_lattice("OneObstacle", 0.05, smooth=False)
    assert result.plan.distance < tighter.plan.distance


def test_no_certified_plan_says_why():
    narrow = plan_lattice("FourRooms", 0.2)
    assert not narrow.plan.certified and narrow.plan.status == "no certified plan"
    assert "least-risk lattice path has state risk" in narrow.plan.reason
    walled = Maze.from_ascii("S..#...\n...#...\n...#..G", name="walled")
    cut = plan_lattice(walled, 0.5)
    assert not cut.plan.certified and "reaches the goal circle" in cut.plan.reason


def test_slab_test_never_clears_a_segment_that_touches_a_wall():
    rng = np.random.default_rng(3)
    maze = Maze.from_ascii(L_CORRIDOR)
    cells = np.argwhere(maze.walls).astype(float)
    grown = np.concatenate([cells - 0.1, cells + 1.1], axis=1)
    p = rng.uniform(0.0, 12.0, (4000, 2))
    q = p + rng.uniform(-1.0, 1.0, (4000, 2))
    hit = _segments_hit_boxes(p, q, grown)
    dense = p[:, None] + np.linspace(0, 1, 400)[None, :, None] * (q - p)[:, None]
    inside = (dense > 0.1) & (dense < 11.9)
    touches = maze.disc_collides(dense, 0.1).any(axis=1) & inside.all(axis=(1, 2))
    assert not (touches & ~hit).any()  # never clear where a disc on it touches
    assert hit.sum() < 1.2 * touches.sum() + 50  # and not everything refused


def test_bad_arguments():
    with pytest.raises(ValueError, match="delta"):
        plan_lattice("OneObstacle", 1.5)
    with pytest.raises(ValueError, match="cells_per_step"):
        plan_lattice("OneObstacle", 0.1, cells_per_step=True)
    with pytest.raises(ValueError, match="cells_per_step"):
        plan_lattice("OneObstacle", 0.1, cells_per_step=0)
    with pytest.raises(ValueError, match="goal_radius"):
        plan_lattice("OneObstacle", 0.1, goal_radius=-1.0)
    with pytest.raises(ValueError, match="goal_radius"):
        plan_lattice("OneObstacle", 0.1, goal_radius=math.nan)
    with pytest.raises(MazeError, match="start"):
        plan_lattice(L_CORRIDOR, 0.1, start=(0.5, 0.5))


def test_cli_plan_writes_a_certified_plan_and_refuses_what_it_cannot(tmp_path, capsys):
    import json

    from mjrisk.cli import main

    path = tmp_path / "L.txt"
    path.write_text(L_CORRIDOR)
    out = tmp_path / "plan.json"
    assert main(["plan", "--maze-map", str(path), "--delta", "0.1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["status"] == "certified" and data["measure"] == "state" and data["risk"] <= 0.1
    assert data["maze"]["map"] == Maze.from_ascii(L_CORRIDOR).to_ascii()  # the map it was planned on
    assert main(["plan", "--maze-map", str(path), "--delta", "0.05"]) == 1  # no certified plan: exit 1, says why
    assert "least-risk lattice path" in capsys.readouterr().out
    assert main(["plan", "--maze-map", "OneObstacle", "--delta", "0.2", "--out", str(tmp_path / "p.png"),
                 "--width", "64", "--height", "64"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 0
    assert main(["plan", "--maze-map", str(tmp_path / "missing.txt")]) == 2


@pytest.mark.parametrize("given", ["object", "name", "text"])
def test_a_start_and_goal_given_beside_a_map_are_the_ones_planned_for(given):
    """plan_lattice(map, start=, goal=) plans from that start to that goal whatever form the map takes: a Maze
    object's own points once won over the ones given (the plan started at the map's start)."""
    maze = Maze.from_ascii(L_CORRIDOR.replace("S", ".").replace("G", "."), name="L", start=(2.0, 2.0),
                           goal=(10.5, 9.5))
    value = {"object": maze, "name": "OneObstacle", "text": L_CORRIDOR.replace("S", ".").replace("G", ".")}[given]
    start, goal = ((2.0, 5.0), (2.0, 8.0)) if given == "name" else ((2.5, 9.0), (9.5, 9.0))
    result = plan_lattice(value, 0.3, start=start, goal=goal)
    assert result.plan.certified, result.plan.reason
    assert np.allclose(result.plan.positions[0], start) and np.allclose(result.plan.goal, goal)
    assert math.dist(result.plan.positions[-1], goal) < result.plan.goal_radius
