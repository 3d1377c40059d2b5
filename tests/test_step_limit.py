"""No silent step limit (issue 35, item 3): the planning horizon follows the map's route unless given, a plan cut
by it says so, and ``mjrisk eval --steps`` / ``mjrisk render --steps`` reach the planner and the episode."""

import json
import math
import warnings

import numpy as np
import pytest

from mjrisk.cli import main
from mjrisk.limits import MAX_STEPS
from mjrisk.plan.planner import Planner, _reason
from mjrisk.plan.routes import (
    HORIZON_MARGIN,
    HORIZON_SLACK,
    MIN_HORIZON,
    TOP_SPEED_PER_STEP,
    planning_horizon,
    route_length,
)
from mjrisk.sim.maze import MAPS, Maze, MazeError, get_maze


def serpentine(rows: int, cols: int, corridor: int, gap: int) -> str:
    """ASCII: corridors ``corridor`` cells wide between full wall rows, each open ``gap`` cells at alternate ends;
    S in the first corridor, G in the last, at the far end of the route."""
    grid = [["."] * cols for _ in range(rows)]
    i, k = corridor, 0
    while i < rows - 1:
        open_cells = range(cols - gap, cols) if k % 2 == 0 else range(gap)
        grid[i] = ["." if j in open_cells else "#" for j in range(cols)]
        i, k = i + corridor + 1, k + 1
    last_wall = i - corridor - 1
    grid[corridor // 2][1] = "S"
    grid[rows - 1 - (rows - 1 - last_wall) // 2][1 if k % 2 == 0 else cols - 2] = "G"
    return "\n".join("".join(row) for row in grid)


#: 40 x 40 cells, corridors 7 wide: a route of 147.9 map units, a default horizon of 316 steps (the pretrained
#: map-conditioned point mass's certified plan at Delta 0.2 takes 144; within 100 steps no try reaches the goal).
SERPENTINE = serpentine(40, 40, 7, 5)


@pytest.fixture(scope="module")
def general():
    return Planner.pretrained("RandomMaze-Point")


@pytest.fixture(scope="module")
def serpentine_maze():
    return Maze.from_ascii(SERPENTINE, name="serpentine")


def _plan(planner, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the map is outside the sizes trained on
        return planner.plan(**kwargs)


# ---------------------------------------------------------------------- the route
def test_route_lengths_on_small_maps():
    assert route_length(Maze.from_ascii("S...G")) == pytest.approx(4.0)
    open5 = Maze.from_ascii("S....\n.....\n.....\n.....\n....G")
    assert route_length(open5) == pytest.approx(4 * math.sqrt(2))  # 8-connected: diagonal moves
    assert route_length(open5, start=(0.5, 4.5)) == pytest.approx(4.0)  # start given, the map's goal
    assert route_length(Maze.from_ascii("S#\n.G")) == pytest.approx(2.0)  # never cuts a wall's corner
    around = Maze.from_ascii("S.#..\n..#..\n.....\n..#.G")
    # (0,0) -> (1,1) diagonally, then (2,1), (2,2), (2,3) past the wall column's one gap (no diagonal into or out
    # of it: each would pass a wall cell), then (3,4) diagonally
    assert route_length(around) == pytest.approx(3 + 2 * math.sqrt(2))
    # from a point off its cell's centre, and within one cell
    assert route_length(Maze.from_ascii("S...G"), start=(0.2, 0.5)) == pytest.approx(4.3)
    assert route_length(Maze.from_ascii("S...G"), start=(0.2, 4.1)) == pytest.approx(math.hypot(0.3, 0.4))


def test_an_unreachable_goal_has_no_route_and_no_horizon():
    split = Maze.from_ascii("S#G")
    assert route_length(split) == math.inf
    sealed = Maze.from_ascii("S#\n#G")  # two walls meeting at a corner seal it
    assert route_length(sealed) == math.inf
    with pytest.raises(MazeError, match="no route .* walls separate them"):
        planning_horizon(split)
    with pytest.raises(MazeError, match="inside wall cell"):
        route_length(split, start=(0.5, 1.5))


def test_the_route_is_finite_exactly_where_the_regions_connect():
    rng = np.random.default_rng(3)
    split = 0
    for _ in range(8):  # random walls (4 cells in 10): mostly several regions, corners pinched shut
        walls = rng.random((9, 9)) < 0.4
        free = list(zip(*np.nonzero(~walls)))
        goal = free[0][0] + 0.5, free[0][1] + 0.5
        maze = Maze(name="random walls", walls=walls, start=goal, goal=goal)
        split += len(set(maze.regions()[~walls].tolist())) > 1
        for i, j in free:
            length = route_length(maze, start=(i + 0.5, j + 0.5))
            assert math.isfinite(length) == (maze.region_of((i + 0.5, j + 0.5)) == maze.region_of(goal))
    assert split >= 4


def test_the_horizon_rule():
    from mjrisk.envs.env import STEP_DURATION
    from mjrisk.sim.vehicles import DubinsCar, PointMass

    # the top speed per step is both vehicles'
    assert TOP_SPEED_PER_STEP == STEP_DURATION * DubinsCar.max_speed == STEP_DURATION * PointMass.action_high.max()
    corridor = Maze.from_ascii("S" + "." * 58 + "G")  # a route of 59
    assert planning_horizon(corridor) == math.ceil(HORIZON_MARGIN * 59 / TOP_SPEED_PER_STEP + HORIZON_SLACK) == 138
    assert planning_horizon(Maze.from_ascii("S...G")) == MIN_HORIZON == 100
    assert planning_horizon(get_maze("FlyTrapBig")) <= MAX_STEPS
    for name in MAPS:  # no plan on a shipped map changes: every start's route needs at most the old 100
        maze = get_maze(name)
        for i, j in zip(*np.nonzero(~maze.walls)):
            if maze.region_of((i + 0.5, j + 0.5)) == maze.region_of(maze.goal):
                assert planning_horizon(maze, start=(i + 0.5, j + 0.5)) == 100, (name, i, j)


# ---------------------------------------------------------------------- the planner
def test_a_long_serpentine_is_planned_within_the_default_horizon_and_not_within_100(general, serpentine_maze):
    assert route_length(serpentine_maze) > 100
    plan = _plan(general, maze=serpentine_maze, delta=0.2)
    assert plan.certified and plan.success and plan.reason == ""
    assert general.horizon() == planning_horizon(serpentine_maze) == 316
    assert 100 < len(plan.actions) <= general.horizon() and plan.distance > 100

    cut = _plan(general, maze=serpentine_maze, delta=0.2, max_steps=100)  # a given integer is honoured
    assert not cut.certified and not cut.success
    assert "step limit reached (100 steps)" in cut.reason
    assert "step limit reached (100 steps)" in str(cut)

    raw = _plan(general, maze=serpentine_maze, delta=0.2, max_steps=100, certify=None)  # uncertified
    assert raw.status == "uncertified" and len(raw.actions) == 100
    assert raw.reason == "goal not reached; step limit reached (100 steps)"
    raw = _plan(general, maze=serpentine_maze, delta=0.2, certify=None)
    assert raw.success and "step limit" not in raw.reason


def test_max_steps_is_validated_as_before(general):
    planner = Planner.pretrained("OneObstacle-Point")
    for bad in (0, MAX_STEPS + 1, True, 2.5, "100"):
        with pytest.raises(ValueError, match=r"max_steps must be an integer in \[1, 10,000\]"):
            planner.plan(delta=0.2, max_steps=bad)
    assert planner.horizon() == 100
    a = planner.plan(delta=0.2, certify=None)
    b = planner.plan(delta=0.2, certify=None, max_steps=100)
    assert np.array_equal(a.positions, b.positions)  # on a shipped map the default is the old 100


def test_reasons_name_the_step_limit():
    def path(success, clear, steps):
        return {"success": success, "clear": clear, "actions": np.zeros((steps, 2))}

    assert _reason([path(False, False, 50)] * 3, max_steps=50) == \
        "goal not reached at any conditioning tried; step limit reached (50 steps)"
    assert _reason([path(True, True, 20), path(False, False, 50)], max_steps=50) == \
        "over the bound at every conditioning tried; step limit reached (50 steps) by 1 of 2 tries"
    assert _reason([path(True, True, 50)], max_steps=50) == "over the bound at every conditioning tried"
    assert _reason([path(False, False, 50)], "note", tested=False, max_steps=50) == \
        "goal not reached; step limit reached (50 steps); note"


# ---------------------------------------------------------------------- the command line
@pytest.fixture
def blank_frames(monkeypatch):
    """``render`` runs its rollout as ever, but each frame is a blank one (rendering 150 frames offscreen took 10 s
    and more on a shared CPU): what is tested is how far the rollout goes."""
    import mjrisk.envs.rendering as rendering

    real = rendering.record_rollout

    def record_rollout(env, policy, **kwargs):
        env.render = lambda: np.zeros((32, 32, 3), dtype=np.uint8)
        return real(env, policy, **kwargs)

    monkeypatch.setattr(rendering, "record_rollout", record_rollout)


def _rollout_steps(text: str) -> int:
    line = next(x for x in text.splitlines() if " steps, success=" in x)  # "<env>: N steps, success=..."
    return int(line.split(": ", 1)[1].split(" steps")[0])


def test_render_steps_run_past_the_episode_limit(tmp_path, capsys, blank_frames):
    out = tmp_path / "r.gif"
    # the random policy (seed 1) does not reach OneObstacle's goal in 150 steps: the rollout is cut by --steps alone
    assert main(["render", "--policy", "random", "--seed", "1", "--steps", "150", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert _rollout_steps(text) == 150 and "success=False" in text and "(151 frames)" in text


def test_render_plans_a_trained_policy_with_its_steps(tmp_path, capsys, blank_frames):
    (tmp_path / "map.txt").write_text(SERPENTINE)
    flags = ["--policy", "pretrained:RandomMaze-Point", "--maze-map", str(tmp_path / "map.txt"), "--width", "48",
             "--height", "48"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["render", *flags, "--steps", "100", "--out", str(tmp_path / "cut.png")]) == 0  # the plan drawn
        text = capsys.readouterr().out
        assert "no certified plan" in text and "step limit reached (100 steps)" in text
        # no --steps: the plan's horizon from the route, and an episode as long (not the registered 100 steps)
        assert main(["render", *flags, "--out", str(tmp_path / "whole.gif")]) == 0
    text = capsys.readouterr().out
    assert "at Delta 0.2: certified" in text and "success=True" in text and _rollout_steps(text) > 100


def test_eval_steps_reach_the_planner(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["eval", "--pretrained", "OneObstacle-Point", "--deltas", "0.2", "--repeats", "1", "--rollouts",
                 "20", "--steps", "5", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["certification"] == "no certified plan" and "step limit reached (5 steps)" in row["reason"]
    assert "step limit reached (5 steps)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["eval", "--pretrained", "OneObstacle-Point", "--steps", "0"])


def test_evaluate_policy_follows_the_route_on_a_long_map(general, serpentine_maze):
    from mjrisk.experiments.evaluation import evaluate_policy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        general.use_maze(serpentine_maze)
        (row,) = evaluate_policy(general, [0.2], repeats=1, rollouts=20, certify="state")
        (cut,) = evaluate_policy(general, [0.2], repeats=1, rollouts=20, certify="state", max_steps=100)
    assert row["certification"] == "certified" and row["success"] == 1.0 and row["steps"] > 100
    assert row["closed_loop_success"] > 0.5  # the closed-loop executions run as long as the plan's horizon too
    assert cut["certification"] == "no certified plan" and "step limit reached (100 steps)" in cut["reason"]
