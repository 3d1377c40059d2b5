"""Round three (issue 34): one map per answer, a failed write never called success, coordinates that are numbers,
errors that point the right way, no leftovers. Each test fails on the code before its fix."""

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mjrisk
from mjrisk._io import FolderLock
from mjrisk.sim.maze import MazeError, get_maze

#: A map whose start and goal lie in regions that a wall row separates.
SPLIT = """
#######
#S....#
#######
#....G#
#######
"""


def _limited(size: int):
    """A child process that may write files of at most ``size`` bytes (as a full disk would stop it)."""
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))


def _mjrisk(*argv, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run([sys.executable, "-m", "mjrisk.cli", *map(str, argv)], capture_output=True, text=True,
                          env=env, **kwargs)


# ---------------------------------------------------------------------- 1. a failed write is never "wrote"
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_a_video_the_disk_cannot_take_is_an_error_and_the_old_file_stays(tmp_path, suffix):
    old = tmp_path / f"keep{suffix}"
    old.write_bytes(b"the previous video")
    done = _mjrisk("render", "--policy", "random", "--out", old,
                   preexec_fn=_limited(20_000))
    assert done.returncode != 0, done.stdout
    assert "wrote" not in done.stdout
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"writing {old} failed" in lines[0], done.stderr
    assert old.read_bytes() == b"the previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == [old.name]  # no temporary left


def test_a_json_the_disk_cannot_take_leaves_the_old_file(tmp_path):
    out = tmp_path / "rows.json"
    out.write_text("{}")
    code = ("import sys; from mjrisk._io import write_json\n"
            "try:\n    write_json({'rows': list(range(100000))}, sys.argv[1])\n"
            "except OSError as err:\n    print('refused', err.errno)\n")
    done = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True,
                          preexec_fn=_limited(10_000))
    assert done.stdout.startswith("refused"), done.stdout + done.stderr
    assert out.read_text() == "{}"
    assert [p.name for p in tmp_path.iterdir()] == ["rows.json"]


# ---------------------------------------------------------------------- 2. one map per answer
def test_a_map_conditioned_evaluation_plans_and_scores_on_one_map():
    from mjrisk.experiments.evaluation import evaluate_policy

    planner = mjrisk.Planner.pretrained("RandomMaze-Point")
    assert "drawn with seed 0" in planner.maze.name
    env = planner.make_env().unwrapped
    assert np.array_equal(env.maze.walls, planner.maze.walls)  # the scorer's map is the planner's
    plan = planner.plan(delta=0.2)
    assert tuple(plan.positions[0]) == pytest.approx(planner.maze.start)
    (row,) = evaluate_policy(planner, [0.2], repeats=1, rollouts=50, certify="state")
    assert row["certification"] == "certified"
    assert row["risk_exact"] <= 0.2 and row["success"] == 1.0  # its own scores keep what it certified


def test_the_eval_command_says_which_drawn_map_it_used(tmp_path):
    out = tmp_path / "rows.json"
    done = _mjrisk("eval", "--pretrained", "RandomMaze-Point", "--deltas", 0.2, "--repeats", 1, "--rollouts", 20,
                   "--json", out)
    assert done.returncode == 0, done.stderr
    assert "drawn with seed 0" in done.stderr
    import json

    data = json.loads(out.read_text())
    maze = mjrisk.sim.maze.Maze.from_ascii(data["maze"]["map"], start=data["maze"]["start"],
                                           goal=data["maze"]["goal"])
    assert np.array_equal(maze.walls, mjrisk.Planner.pretrained("RandomMaze-Point").maze.walls)
    assert data["rows"][0]["risk_exact"] <= 0.2


def test_ira_on_a_drawn_map_env_needs_the_map_and_a_policy_gives_its_own():
    done = _mjrisk("ira", "--env", "mjrisk/RandomMaze-Point-v0", "--repeats", 1)
    assert done.returncode == 2 and "--maze-map" in done.stderr and "draws a new map" in done.stderr
    done = _mjrisk("ira", "--policy", "pretrained:RandomMaze-Point", "--repeats", 1, "--rollouts", 20)
    assert "IRA on the map pretrained:RandomMaze-Point plans on: " in done.stderr
    assert "drawn with seed 0" in done.stderr


# ---------------------------------------------------------------------- 3. a goal the start cannot reach
@pytest.mark.parametrize("vehicle", ["Point", "Dubins"])
def test_a_map_given_at_reset_with_an_unreachable_goal_is_refused_as_at_construction(vehicle):
    with pytest.raises(MazeError, match="walls separate them"):
        gym.make(f"mjrisk/RandomMaze-{vehicle}-v0", maze=SPLIT)
    env = gym.make(f"mjrisk/RandomMaze-{vehicle}-v0")
    with pytest.raises(MazeError, match="walls separate them"):
        env.reset(seed=0, options={"maze": SPLIT})
    env.reset(seed=0)  # still usable


def test_a_start_and_goal_moved_apart_at_reset_are_refused():
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=SPLIT.replace("G", "."), goal=(1.5, 4.5))
    with pytest.raises(MazeError, match="walls separate them"):
        env.reset(options={"goal": (3.5, 3.5)})


# ---------------------------------------------------------------------- 4. coordinates and bounds are numbers
@pytest.mark.parametrize("kwargs", [{"start": "15", "goal": "88"}, {"goal": (True, True)},
                                    {"start": (np.bool_(True), 2.0)}, {"goal": (1.0, 2.0, 3.0)}])
def test_strings_and_bools_are_not_coordinates(kwargs):
    planner = mjrisk.Planner.pretrained("RandomMaze-Point")
    with pytest.raises(MazeError, match="must be a pair"):
        planner.plan(maze=get_maze("OneObstacle"), **kwargs)


@pytest.mark.parametrize("goal", ["35", (True, True), [np.bool_(False), 3.0]])
def test_an_env_goal_that_is_not_two_numbers_is_refused(goal):
    with pytest.raises(MazeError, match="goal must be a pair"):
        gym.make("mjrisk/Maze-Point-v0", maze_map="....\n.S..\n...G", goal=goal)


@pytest.mark.parametrize("key", ["delta", "ceiling"])
@pytest.mark.parametrize("value", [np.bool_(True), True, None, [0.1], np.array([0.1, 0.2]), 0.1 + 0j, "0.1"])
def test_a_bound_that_is_not_a_number_is_refused_naming_it(key, value):
    planner = mjrisk.Planner.pretrained("OneObstacle-Point")
    kwargs = {"delta": 0.2, key: value}
    if key == "ceiling" and value is None:
        pytest.skip("ceiling=None is its default")
    with pytest.raises(ValueError, match=f"{key} .*must be a number in \\[0, 1\\]"):
        planner.plan(**kwargs)


def test_numpy_numbers_are_still_numbers():
    planner = mjrisk.Planner.pretrained("OneObstacle-Point")
    plan = planner.plan(start=np.array([1.5, 1.5]), delta=np.float32(0.2), ceiling=np.float64(0.3))
    assert plan.positions[0] == pytest.approx([1.5, 1.5])


# ---------------------------------------------------------------------- 5. a stopped test's figure
def test_a_stopped_closed_loop_test_is_not_printed_as_the_risk():
    plan = mjrisk.Planner.pretrained("OneObstacle-Point").plan(delta=0.05, certify="closed_loop", max_evals=2)
    assert not plan.certified and plan.trials[0].stopped and plan.risk_stopped
    assert f"closed_loop risk at least {plan.risk:.4f}" in str(plan)
    assert f"closed_loop risk {plan.risk:.4f}" not in str(plan)


# ---------------------------------------------------------------------- 6. a map without S / G, start and goal given
NO_SG = """
##########
#........#
#........#
#........#
##########
"""


def test_a_map_without_s_and_g_takes_the_start_and_goal_given_at_reset():
    env = gym.make("mjrisk/RandomMaze-Point-v0")
    env.reset(seed=0, options={"maze": NO_SG, "start": (1.5, 1.5), "goal": (3.5, 8.5)})
    assert tuple(env.unwrapped.position) == pytest.approx((1.5, 1.5))
    assert tuple(env.unwrapped.goal) == pytest.approx((3.5, 8.5))


def test_render_a_map_without_s_and_g_with_start_and_goal(tmp_path):
    (tmp_path / "nosg.txt").write_text(NO_SG)
    done = _mjrisk("render", "--policy", "pretrained:RandomMaze-Point", "--maze-map", tmp_path / "nosg.txt",
                   "--start", 1.5, 1.5, "--goal", 3.5, 8.5, "--steps", 3, "--width", 64, "--height", 64,
                   "--out", tmp_path / "v.gif")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "v.gif").stat().st_size > 0


# ---------------------------------------------------------------------- 14. no leftovers
def test_a_released_lock_leaves_no_file_and_a_second_writer_can_follow(tmp_path):
    lock = FolderLock(tmp_path)
    assert (tmp_path / ".lock").exists()
    lock.release()
    assert not (tmp_path / ".lock").exists()
    again = FolderLock(tmp_path)  # a later writer locks a new file
    again.release()
    assert list(tmp_path.iterdir()) == []


def test_a_lock_file_removed_by_its_holder_between_open_and_lock_is_not_held(tmp_path, monkeypatch):
    """A writer that opened the lock file just before its holder removed it must not lock the removed file:
    then it and a third writer, which makes a new file, would both hold "the" lock."""
    from mjrisk._io import FolderInUse

    first = FolderLock(tmp_path)
    real_open = os.open

    def open_then_the_holder_leaves(path, *args, **kwargs):
        fd = real_open(path, *args, **kwargs)
        if first._fd is not None:
            first.release()
        return fd

    monkeypatch.setattr(os, "open", open_then_the_holder_leaves)
    second = FolderLock(tmp_path)
    monkeypatch.undo()
    with pytest.raises(FolderInUse):
        FolderLock(tmp_path)
    second.release()


def test_sigterm_during_a_video_write_leaves_no_temporary(tmp_path):
    out = tmp_path / "term.mp4"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen([sys.executable, "-m", "mjrisk.cli", "render", "--policy", "random", "--width", "1024",
                             "--height", "1024", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if any(p.name.startswith(".term.") for p in tmp_path.iterdir()):  # the encoder is writing
            break
        time.sleep(0.005)
    if proc.poll() is not None:
        pytest.skip("the video was written before a temporary could be seen")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    assert list(tmp_path.iterdir()) == []


def test_training_on_a_full_disk_leaves_no_lock(tmp_path):
    run = tmp_path / "run"
    done = _mjrisk("train", "one_obstacle", "--set", "epochs=1", "--set", "steps_per_epoch=50", "--out", run,
                   preexec_fn=_limited(30_000))  # the config and progress fit, the checkpoint does not
    assert done.returncode == 2, done.stderr
    assert not (run / ".lock").exists()
    assert not [p for p in run.iterdir() if p.name.startswith(".")]


def test_the_cli_leaves_the_callers_sigterm_handler_as_it_was():
    from mjrisk.cli import main

    mine = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        def handler(signum, frame):
            pass
        signal.signal(signal.SIGTERM, handler)
        assert main(["scenes"]) == 0
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, mine)


# ---------------------------------------------------------------------- 7 to 12: errors that point the right way
def test_a_map_smaller_than_the_default_goal_region_says_it_is_the_default():
    with pytest.raises(ValueError, match="the point's default is 1.2: give a smaller goal_radius"):
        gym.make("mjrisk/Maze-Point-v0", maze_map="S", goal=(0.5, 0.5))
    env = gym.make("mjrisk/Maze-Point-v0", maze_map="S", goal=(0.5, 0.5), goal_radius=0.5)
    env.close()


@pytest.mark.parametrize(("argv", "message"), [
    (["render", "--env", "mjrisk/OneObstacle-Point-v0", "--maze-map", "m.txt"], "a shipped maze with its own map"),
    (["ira", "--env", "mjrisk/OneObstacle-Point-v0", "--maze-map", "m.txt"], "a shipped maze with its own map"),
    (["render", "--env", "mjrisk/Maze-Point-v0"], "needs a map: --maze-map FILE"),
    (["ira", "--env", "mjrisk/Maze-Point-v0"], "needs a map: --maze-map FILE"),
])
def test_every_command_speaks_of_maps_alike(argv, message, tmp_path, capsys):
    from mjrisk.cli import main

    (tmp_path / "m.txt").write_text("S...\n...G\n")
    argv = [str(tmp_path / a) if a == "m.txt" else a for a in argv]
    assert main(argv + (["--out", str(tmp_path / "v.gif")] if argv[0] == "render" else [])) == 2
    assert message in capsys.readouterr().err


def test_a_drawn_map_env_keeps_the_map_given_in_render(tmp_path):
    (tmp_path / "m.txt").write_text("S....\n.....\n....G\n")
    done = _mjrisk("render", "--env", "mjrisk/RandomMaze-Point-v0", "--maze-map", tmp_path / "m.txt", "--steps", 2,
                   "--width", 64, "--height", 64, "--out", tmp_path / "v.gif")
    assert done.returncode == 0, done.stderr


def test_init_from_a_policy_file_is_said_of_init_from(tmp_path):
    from mjrisk.learn.config import ConfigError, TrainConfig, resolve_config
    from mjrisk.learn.trainer import Trainer
    from mjrisk.plan.planner import PRETRAINED_DIR

    policy = str(PRETRAINED_DIR / "OneObstacle-Point.pt")
    config = TrainConfig.load(resolve_config("one_obstacle"), [f"init_from={policy!r}"])
    with pytest.raises(ConfigError, match=r"^init_from '.*OneObstacle-Point.pt': .*an mjrisk policy file") as err:
        Trainer(config, tmp_path / "run", quiet=True)
    assert "mjrisk mjrisk-" not in str(err.value)


def test_a_controller_made_for_other_counts_of_executions_is_refused_naming_both():
    from mjrisk.plan.closed_loop import simulate

    planner = mjrisk.Planner.pretrained("OneObstacle-Point")
    plan = planner.plan(delta=0.2, samples=0, ceiling=0)
    assert not plan.sampled
    maze = planner.maze
    with pytest.raises(ValueError, match="made for 500 executions, and simulate was asked for 2000"):
        simulate(maze, planner.executor(plan), start=maze.start, goal=plan.goal, goal_radius=plan.goal_radius,
                 sigma=0.5, rollouts=2000)
    out = simulate(maze, planner.executor(plan, rollouts=20), start=maze.start, goal=plan.goal,
                   goal_radius=plan.goal_radius, sigma=0.5, rollouts=20)
    assert out.touched.shape == (20,)


def test_every_reader_of_a_map_takes_a_name_text_or_maze():
    from mjrisk.plan.ira import plan_ira
    from mjrisk.risk.state import immediate_risk

    text = get_maze("OneObstacle").to_ascii()
    by_text = plan_ira(text, 0.2, start=(2.0, 5.0), goal=(9.0, 5.0), n_waypoints=10)
    by_name = plan_ira("OneObstacle", 0.2, n_waypoints=10)
    assert by_text.status == by_name.status == "optimal"
    assert by_text.waypoints == pytest.approx(by_name.waypoints, abs=1e-6)
    marked = "S" + text[1:-1] + "G"  # a map as text carries its start and goal
    assert immediate_risk(marked, np.array([[5.0, 5.0]])) == pytest.approx(immediate_risk("OneObstacle",
                                                                                           np.array([[5.0, 5.0]])))


# ---------------------------------------------------------------------- 13, 15
def test_sigterm_stops_a_long_milp_at_once(tmp_path):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen([sys.executable, "-m", "mjrisk.cli", "ira", "--waypoints", "200", "--time-limit", "120",
                             "--repeats", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stderr.readline()  # "IRA on ...: solving MILPs": the first MILP starts
    assert "solving MILPs" in line, line
    time.sleep(2.0)
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    assert time.monotonic() - sent < 15.0  # not the MILP's 120 s


def test_a_drawn_map_env_with_a_map_and_sizes_is_refused():
    with pytest.raises(ValueError, match="maze_size and a map of your own"):
        gym.make("mjrisk/RandomMaze-Point-v0", maze="OneObstacle", maze_size=5)
    with pytest.raises(ValueError, match="maze_families and a map of your own"):
        gym.make("mjrisk/RandomMaze-Point-v0", maze_map="S...\n...G", maze_families=["rooms"])
    gym.make("mjrisk/RandomMaze-Point-v0", maze="OneObstacle").close()


def test_eval_takes_a_start_and_goal_on_a_map_without_s_and_g(tmp_path):
    (tmp_path / "nosg.txt").write_text(NO_SG)
    done = _mjrisk("eval", "--pretrained", "RandomMaze-Point", "--maze-map", tmp_path / "nosg.txt", "--start", 1.5,
                   1.5, "--goal", 3.5, 8.5, "--deltas", 0.2, "--repeats", 1, "--rollouts", 20,
                   "--json", tmp_path / "rows.json")
    assert done.returncode == 0, done.stderr
    import json

    data = json.loads((tmp_path / "rows.json").read_text())
    assert data["maze"]["start"] == [1.5, 1.5] and data["maze"]["goal"] == [3.5, 8.5]


# ---------------------------------------------------------------------- 18. what the docs point at exists
ROOT = Path(__file__).resolve().parents[1]


def test_every_module_path_the_docs_cite_exists():
    import re

    texts = [ROOT / "README.md", ROOT / "results" / "README.md", ROOT / "training" / "README.md",
             *sorted((ROOT / "docs").glob("*.md"))]
    cited = {m for t in texts for m in re.findall(r"`(mjrisk/[\w/]+\.py)`", t.read_text())}
    assert cited and not [p for p in sorted(cited) if not (ROOT / p).exists()]


def test_the_site_does_not_present_the_papers_repository_as_this_project():
    assert "cyrushx/risk_sac" not in (ROOT / "mkdocs.yml").read_text()


# ---------------------------------------------------------------------- 16. a still picture, a plan as data
def test_a_png_out_is_a_still_picture_of_the_plan_with_its_verdict(tmp_path):
    from PIL import Image

    out = tmp_path / "plan.png"
    done = _mjrisk("render", "--policy", "pretrained:OneObstacle-Point", "--delta", 0.1, "--width", 240,
                   "--height", 240, "--out", out)
    assert done.returncode == 0, done.stderr
    assert "certified: Delta 0.1, state risk" in done.stdout and "wrote" in done.stdout
    image = np.asarray(Image.open(out))
    assert image.shape == (240, 240, 3)
    trail = (image[..., 0] > 200) & (image[..., 1] < 120) & (image[..., 2] < 80)  # the plan's orange line
    assert trail.sum() > 40  # (a rollout picture of a vehicle standing still has none)


def test_a_plan_saved_as_json_holds_its_path_certificate_and_map(tmp_path):
    import json

    from mjrisk.sim.maze import Maze

    planner = mjrisk.Planner.pretrained("RandomMaze-Point")
    plan = planner.plan(maze=get_maze("TwoRooms"), delta=0.2)
    plan.save(tmp_path / "plan.json")
    data = json.loads((tmp_path / "plan.json").read_text())
    assert data["format"] == "mjrisk-plan-v1" and data["status"] == plan.status == "certified"
    assert np.array_equal(np.array(data["positions"]), plan.positions)
    assert data["risk"] == plan.risk <= 0.2 and data["measure"] == "state"
    maze = Maze.from_ascii(data["maze"]["map"], start=data["maze"]["start"], goal=data["maze"]["goal"])
    assert np.array_equal(maze.walls, get_maze("TwoRooms").walls)
    from mjrisk.risk.state import execution_risk, immediate_risk  # re-scored on the saved map: the same risk

    assert execution_risk(immediate_risk(maze, np.array(data["positions"])[1:])) == pytest.approx(plan.risk)


# ---------------------------------------------------------------------- 19. progress on the long steps
def test_eval_reports_each_bound_as_it_is_done(capsys):
    from mjrisk.cli import main

    assert main(["eval", "--pretrained", "OneObstacle-Point", "--deltas", "0.1", "0.2", "--repeats", "1",
                 "--rollouts", "20"]) == 0
    err = capsys.readouterr().err
    assert "evaluating mjrisk/OneObstacle-Point-v0" in err
    assert "Delta 0.1: certified" in err and "Delta 0.2: certified" in err


# ---------------------------------------------------------------------- 17. the API page's cross-references
def test_docstrings_cross_reference_in_markdown_not_rest_roles():
    """mkdocstrings reads [`name`][identifier] links (an unresolved one fails `mkdocs build --strict`, which CI
    runs); a reST role such as :class:`Maze` was printed literally on the API page (126 of them)."""
    import re

    roles = re.compile(r":(class|meth|attr|func|mod|data|exc|obj):`")
    found = [f"{p.relative_to(ROOT)}:{n}" for p in sorted((ROOT / "mjrisk").rglob("*.py"))
             for n, line in enumerate(p.read_text().splitlines(), 1) if roles.search(line)]
    assert not found, found[:10]
    config = (ROOT / "mkdocs.yml").read_text()
    assert "scoped_crossrefs: true" in config  # [`plan`][] in a docstring of Planner links its method


def test_render_says_which_drawn_map_a_map_conditioned_policy_planned_on(tmp_path):
    done = _mjrisk("render", "--policy", "pretrained:RandomMaze-Point", "--steps", 2, "--width", 64, "--height", 64,
                   "--out", tmp_path / "v.gif")
    assert done.returncode == 0, done.stderr
    assert "drawn with seed 0" in done.stderr
