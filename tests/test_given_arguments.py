"""What a caller gives is what is used: the map, start, goal, step limit and noise given to a scorer, an evaluator or
the command line reach every part of its work. Each test fails on the code before its fix (a review of the sixteenth
session found each of these taken for some of the work and dropped for the rest)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mjrisk  # noqa: F401  (registers the ids)
import mjrisk.experiments.evaluation as evaluation
import mjrisk.experiments.tradeoff as tradeoff
from mjrisk.experiments.evaluation import evaluate_ira, score_path
from mjrisk.plan.planner import Planner
from mjrisk.sim.maze import Maze
from mjrisk.sim.movers import Movers

# A long room, another map than a map planner's own.
LONG = "\n".join(["#" * 42, "#S" + "." * 39 + "#"] + ["#" + "." * 40 + "#"] * 3 + ["#" + "." * 39 + "G#", "#" * 42])


@pytest.fixture
def raw_only(monkeypatch):
    monkeypatch.setattr(tradeoff, "CERTIFY", {"raw": None})  # one variant keeps it quick


def test_the_tradeoff_scores_a_map_planner_on_its_own_map(raw_only):
    """A map-conditioned planner plans on its planning map; its row was scored on the map gym.make drew."""
    planner = Planner.pretrained("RandomMaze-Point")
    rows = tradeoff.tradeoff_rows("mjrisk/RandomMaze-Point-v0", {"rm": [planner]}, [0.2], rollouts=50, ira=False,
                                  reference=False)
    plan = planner.plan(delta=0.2, certify=None)
    own = score_path(planner.maze, plan.positions, goal=plan.goal, goal_radius=plan.goal_radius, sigma=0.5)
    assert rows[0]["distance"] == pytest.approx(own["distance"]) and rows[0]["success"] == own["success"] == 1.0
    assert rows[0]["risk_state"] == pytest.approx(own["risk"])


def test_the_tradeoff_executes_from_the_start_and_for_the_steps_plan_options_give(raw_only, monkeypatch):
    seen = []
    real = tradeoff.closed_loop_scores

    def spy(env, make_controller, start, *args, **kw):
        seen.append((tuple(start), kw.get("max_steps")))
        return real(env, make_controller, start, *args, **kw)

    monkeypatch.setattr(tradeoff, "closed_loop_scores", spy)
    planner = Planner.pretrained("OneObstacle-Point")
    rows = tradeoff.tradeoff_rows("mjrisk/OneObstacle-Point-v0", {"p": [planner]}, [0.2], rollouts=50, ira=False,
                                  reference=False, plan_options={"start": (8.0, 2.0), "max_steps": 150})
    assert seen == [((8.0, 2.0), 150)]
    plan = planner.plan(start=(8.0, 2.0), delta=0.2, certify=None, max_steps=150)
    assert rows[0]["distance"] == pytest.approx(plan.distance)


def test_the_tradeoff_refuses_planners_of_another_map(raw_only):
    first = Planner.pretrained("RandomMaze-Point")
    other = Planner.pretrained("RandomMaze-Point")
    other.use_maze(Maze.from_ascii(LONG))
    with pytest.raises(ValueError, match="another map, start or goal than the table's"):
        tradeoff.tradeoff_rows("mjrisk/RandomMaze-Point-v0", {"a": [first], "b": [other]}, [0.2], rollouts=20,
                               ira=False, reference=False)


def test_ira_s_executions_run_as_long_as_its_plan():
    """A plan of 110 waypoints was executed for 100 steps: no execution reached the goal, and its closed-loop
    risk spoke of part of each trip."""
    room = "\n".join(["." * 60] * 7)
    rows = evaluate_ira("mjrisk/Maze-Point-v0", [0.2], repeats=1, rollouts=50, n_waypoints=110, max_iter=1,
                        env_kwargs={"maze_map": room, "start": (3.5, 1.5), "goal": (3.5, 58.5)})
    assert rows[0]["status"] == "optimal" and rows[0]["steps"] == 110
    assert rows[0]["closed_loop_success"] > 0.5


def test_ira_plans_and_scores_at_the_env_s_noise(monkeypatch):
    seen = []
    real = evaluation.closed_loop_scores

    def spy(env, make_controller, start, sigma, *args, **kw):
        seen.append(sigma)
        return real(env, make_controller, start, sigma, *args, **kw)

    monkeypatch.setattr(evaluation, "closed_loop_scores", spy)
    evaluate_ira("mjrisk/OneObstacle-Point-v0", [0.2], repeats=1, rollouts=20, max_iter=3,
                 env_kwargs={"risk_noise_std": 0.3})
    assert seen == [0.3]
    with pytest.raises(ValueError, match="not the env's risk_noise_std"):
        evaluate_ira("mjrisk/OneObstacle-Point-v0", [0.2], sigma=0.5, env_kwargs={"risk_noise_std": 0.3})


def test_mjrisk_ira_plans_for_the_policy_s_noise(monkeypatch):
    import mjrisk.cli as cli

    seen = {}
    real = Planner.from_spec

    def from_spec(spec):
        planner = real(spec)
        planner.meta = {**planner.meta, "risk_noise_std": 0.3}  # as a run trained with risk_noise_std = 0.3
        return planner

    def spy(env_id, deltas, **kw):
        seen.update(kw["env_kwargs"])
        return [{"delta": d, "status": "optimal", "iterations": 1} for d in deltas]

    monkeypatch.setattr(Planner, "from_spec", staticmethod(from_spec))
    monkeypatch.setattr(evaluation, "evaluate_ira", spy)
    assert cli.main(["ira", "--policy", "pretrained:OneObstacle-Point", "--repeats", "1", "--rollouts", "10"]) == 0
    assert seen.get("risk_noise_std") == 0.3


def test_a_drawn_map_s_goal_is_never_within_reach_of_its_start():
    """RandomMazeEnv(goal_radius=R) drew start and goal 3 apart whatever R: an episode could start in its goal."""
    env = gym.make("mjrisk/RandomMaze-Point-v0", goal_radius=4.5).unwrapped
    for seed in range(60):
        env.reset(seed=seed)
        assert math.dist(env.maze.start, env.maze.goal) > 4.5


def test_the_state_certificate_among_movers_rolls_no_batch_out_without_them(monkeypatch):
    planner = Planner.pretrained("OneObstacle-Point")
    movers = Movers.from_config([{"kind": "random_walk", "shape": "box", "half_size": [0.3, 0.3], "step_std": 0.12}])
    movers.reset(np.random.default_rng(0), planner.maze, avoid=(planner.maze.start, planner.maze.goal),
                 avoid_radius=1.2)
    batches = []
    monkeypatch.setattr(planner, "_batched_plan", lambda *a, **kw: batches.append(a) or None)
    plan = planner.plan(delta=0.3, certify="state", movers=movers)
    assert plan.certified and batches == []


def test_render_takes_the_start_and_goal_of_a_map_that_has_none(tmp_path):
    import mjrisk.cli as cli

    (tmp_path / "room.txt").write_text("......\n......\n......\n......\n......\n")
    out = tmp_path / "r.png"
    assert cli.main(["render", "--env", "mjrisk/Maze-Point-v0", "--maze-map", str(tmp_path / "room.txt"),
                     "--start", "1", "1", "--goal", "4", "4", "--out", str(out)]) == 0
    assert out.stat().st_size > 0
