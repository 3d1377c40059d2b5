"""Files that cannot be trusted, outputs that are not ours, folders with two writers, inputs out of range
(issue 9): each test fails on the code before its fix."""

import io
import json
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import mjrisk  # noqa: F401
from mjrisk._io import FolderInUse, FolderLock, NotRegularFile, atomic_write_text, write_json
from mjrisk.learn.checkpoints import POLICY_FORMAT, CheckpointError, UnsafeCheckpoint, atomic_save, safe_load
from mjrisk.plan.ira import plan_ira
from mjrisk.plan.planner import PRETRAINED_DIR, Planner


# ---------------------------------------------------------------------- content hashes
def _entry_offset(data: bytes, suffix: str) -> tuple[int, int]:
    """Offset and size of the data of the largest zip entry whose name ends with ``suffix``."""
    z = zipfile.ZipFile(io.BytesIO(data))
    info = max((i for i in z.infolist() if i.filename.endswith(suffix) or suffix in i.filename),
               key=lambda i: i.file_size)
    extra = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    name = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little")
    return info.header_offset + 30 + name + extra, info.file_size


def test_flipped_tensor_bytes_are_refused(tmp_path):
    path = tmp_path / "policy.pt"
    data = bytearray((PRETRAINED_DIR / "OneObstacle-Point.pt").read_bytes())
    start, size = _entry_offset(bytes(data), "/data/")
    for k in range(16):
        data[start + size // 2 + k] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="do not match the content hash"):
        Planner.load(path)


def test_a_damaged_record_is_named_as_damage_not_as_malice(tmp_path):
    path = tmp_path / "policy.pt"
    data = bytearray((PRETRAINED_DIR / "OneObstacle-Point.pt").read_bytes())
    start, _ = _entry_offset(bytes(data), "data.pkl")
    for k in range(16):
        data[start + 20 + k] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="damaged") as err:
        Planner.load(path)
    assert not isinstance(err.value, UnsafeCheckpoint)


def test_saved_files_verify_and_old_files_warn(tmp_path):
    blob = {"format": POLICY_FORMAT, "x": torch.arange(5.0), "meta": "{}"}
    atomic_save(blob, tmp_path / "a.pt")
    assert torch.equal(safe_load(tmp_path / "a.pt", POLICY_FORMAT)["x"], blob["x"])
    torch.save(blob, tmp_path / "old.pt")  # no hash: an older mjrisk's file
    with pytest.warns(UserWarning, match="no content hash"):
        safe_load(tmp_path / "old.pt", POLICY_FORMAT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)  # shipped files carry one


# ---------------------------------------------------------------------- outputs that are not ours
def test_writes_go_through_symlinks_and_never_replace_special_files(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write_text("new", link)
    assert link.is_symlink() and target.read_text() == "new"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(NotRegularFile, match="not a regular file"):
        atomic_write_text("x", fifo)
    assert fifo.exists() and not fifo.is_file()
    with pytest.raises(NotRegularFile):
        atomic_write_text("x", tmp_path)  # a folder


def _strict(text: str):
    def refuse(token):
        raise ValueError(f"not JSON: {token}")
    return json.loads(text, parse_constant=refuse)


def test_results_are_strict_json_with_null_where_nothing_was_measured(tmp_path):
    out = tmp_path / "r.json"
    write_json({"mean": float("nan"), "rows": [(1.5, float("inf")), {"x": -float("inf"), "n": 2}]}, out)
    assert _strict(out.read_text()) == {"mean": None, "rows": [[1.5, None], {"x": None, "n": 2}]}
    with pytest.raises(ValueError, match="NaN"):
        _strict('{"a": NaN}')  # what json.dumps writes by default: Python reads it, other readers do not


# ---------------------------------------------------------------------- one writer per run folder
def test_a_second_writer_of_a_run_folder_is_refused(tmp_path):
    lock = FolderLock(tmp_path)
    with pytest.raises(FolderInUse, match=f"pid {os.getpid()}"):
        FolderLock(tmp_path)
    code = ("import sys; from mjrisk._io import FolderLock, FolderInUse\n"
            "try:\n    FolderLock(sys.argv[1])\nexcept FolderInUse as e:\n    print(e); sys.exit(3)\n")
    other = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True)
    assert other.returncode == 3 and "in use by another process" in other.stdout
    lock.release()
    FolderLock(tmp_path).release()  # free again


def test_the_trainer_holds_its_folder_and_cleans_stale_temporaries(tmp_path):
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.trainer import Trainer

    config = TrainConfig(epochs=2, steps_per_epoch=20, updates_per_epoch=2, warmup_steps=20, batch_size=8,
                         hidden=(8,), checkpoint_every=1, threads=1)
    run = tmp_path / "run"
    first = Trainer(config, run, quiet=True)
    with pytest.raises(FolderInUse):
        Trainer(config, run, quiet=True)
    first.train(stop_after=1)
    again = Trainer(config, run, resume=True, quiet=True)
    with pytest.raises(FolderInUse):  # a resume while another resume holds the folder
        Trainer(config, run, resume=True, quiet=True)
    del again
    stale = run / ".checkpoint.abc123.pt"
    stale.write_bytes(b"half a file")
    Trainer(config, run, resume=True, quiet=True).train()
    assert not stale.exists()
    with open(run / "progress.csv") as f:
        assert [line.split(",")[0] for line in f.read().splitlines()[1:]] == ["1", "2"]


# ---------------------------------------------------------------------- inputs that hang or mean nothing
@pytest.mark.parametrize("key", ["process_noise_std", "action_noise_std"])
@pytest.mark.parametrize("value", [1e5, 1e300, 1.7e308])
def test_noise_larger_than_the_map_is_refused_at_once(key, value):
    with pytest.raises(ValueError, match=f"{key} must be at most the map's extent"):
        gym.make("mjrisk/OneObstacle-Point-v0", **{key: value})


def test_noise_as_large_as_the_map_still_steps_quickly():
    import time

    env = gym.make("mjrisk/OneObstacle-Point-v0", process_noise_std=7.0).unwrapped
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(50):
        env.step(np.ones(2))
    assert time.perf_counter() - t0 < 10.0  # generous: it was unbounded
    assert np.all(np.isfinite(env.position))


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"sigma": -0.5}, "sigma"), ({"sigma": float("nan")}, "sigma"), ({"n_polygon": 2}, "n_polygon"),
    ({"n_polygon": 0}, "n_polygon"), ({"n_waypoints": 0}, "n_waypoints"), ({"n_waypoints": 2.5}, "n_waypoints"),
    ({"radius": -1.0}, "radius"), ({"goal_radius": 0.0}, "goal_radius"), ({"v_max": 0.0}, "v_max"),
    ({"time_limit": float("inf")}, "time_limit"), ({"tol": 0.0}, "tol"), ({"alpha": 1.0}, "alpha"),
    ({"start": (5.5, 5.5)}, "start"), ({"goal": (5.2, 4.5)}, "goal"),
])
def test_ira_refuses_nonsense_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        plan_ira("OneObstacle", 0.2, **kwargs)


def test_policy_metadata_values_are_checked(tmp_path):
    blob = safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)
    meta = json.loads(blob["meta"])
    meta["risk_model"] = "teleport"
    atomic_save(blob | {"meta": json.dumps(meta)}, tmp_path / "policy.pt")
    with pytest.raises(CheckpointError, match="risk_model"):
        Planner.load(tmp_path)


@pytest.mark.parametrize(("change", "key"), [
    ({"hidden": ["256", "256"]}, "hidden"), ({"hidden": []}, "hidden"), ({"hidden": [10**9]}, "hidden"),
    ({"hidden": [256, True]}, "hidden"), ({"obs_dim": 0}, "obs_dim"), ({"act_dim": 10**6}, "act_dim"),
    ({"obs_center": ["a", 0.0, 0.0, 0.0]}, "obs_center"), ({"obs_half": [1.0]}, "obs_half"),
    ({"obs_half": [1.0, 0.0, 1.0, 1.0]}, "obs_half"), ({"act_low": [float("nan"), -1.0]}, "act_low"),
    ({"act_high": [-1.0, 1.0]}, "act_low < act_high"),
])
def test_policy_network_sizes_and_vectors_are_checked(tmp_path, change, key):
    """Before: a string width made `mjrisk eval` crash with a TypeError, a string centre printed "too many
    dimensions 'str'", and a width of 10**9 would have tried to build the network."""
    blob = safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)
    meta = json.loads(blob["meta"])
    assert meta["obs_dim"] == 4 and meta["act_dim"] == 2  # the vectors above are of these lengths
    atomic_save(blob | {"meta": json.dumps(meta | change)}, tmp_path / "policy.pt")
    with pytest.raises(CheckpointError, match=key):
        Planner.load(tmp_path)


@pytest.mark.parametrize("bad", [[0.4, 0.1], [0.0, 1.5], [0.1], "0.1-0.4", [True, 0.4]])
def test_policy_training_range_is_checked(tmp_path, bad):
    blob = safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)
    meta = json.loads(blob["meta"]) | {"delta_range": bad}
    atomic_save(blob | {"meta": json.dumps(meta)}, tmp_path / "policy.pt")
    with pytest.raises(CheckpointError, match="delta_range"):
        Planner.load(tmp_path)


# ---------------------------------------------------------------------- walls that meet at a corner seal
PINCHED = "S#..\n#...\n..#.\n.#.G"


@pytest.mark.parametrize("vehicle", ["Point", "Dubins"])
def test_no_vehicle_passes_between_walls_that_meet_at_a_corner(vehicle):
    env = gym.make(f"mjrisk/Maze-{vehicle}-v0", maze_map=PINCHED, process_noise_std=0.5, random_start=True,
                   random_goal=True).unwrapped  # the map's start and goal lie in separate regions
    lab = env.maze.regions()
    assert lab.max() >= 1  # the map has sealed regions
    crossings = 0
    for episode in range(60):
        env.reset(seed=episode)
        region = lab[tuple(int(v) for v in env.position)]
        for _ in range(50):
            env.step(env.action_space.sample())
            cell = tuple(min(int(v), n - 1) for v, n in zip(env.position, env.maze.shape))
            if lab[cell] >= 0:
                crossings += lab[cell] != region
                region = lab[cell]
    assert crossings == 0  # 128-198 in 10k steps before the corner seals


def test_every_consumer_sees_the_corner_seal():
    from mjrisk.risk.state import ExactRisk
    from mjrisk.risk.swept import segments_touch_walls
    from mjrisk.sim.maze import Maze

    maze = Maze.from_ascii("S#\n#G")
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=".#.\n#S.\n..G", goal_radius=0.1).unwrapped
    with pytest.raises(ValueError, match="walls separate them"):  # the seal cuts the corner cell off the goal
        env.reset(seed=0, options={"start": (0.5, 0.5)})
    env.reset(seed=0, options={"start": (0.5, 0.5), "goal": (0.2, 0.2)})  # the sealed corner cell
    env.step(np.ones(2))
    assert np.all(env.position < 1.0)  # it stops short of the pinch (was [1.58, 1.58])
    assert len(maze.seal_boxes()) == 1 and len(env.maze.seal_boxes()) == 1
    assert len(env.scene.wall_geoms) == len(env.maze.wall_boxes()) + 4
    assert segments_touch_walls(maze, np.array([[0.5, 0.5]]), np.array([[1.5, 1.5]]), 0.1).all()
    assert ExactRisk(maze, radius=0.1, sigma=0.05).at(1.0, 1.0) == pytest.approx(1.0)
    assert plan_ira(maze, 0.3, goal_radius=0.3, n_waypoints=4).status != "optimal"


# ---------------------------------------------------------------------- one-line errors, nothing silently accepted
@pytest.mark.parametrize("argv", [
    ["render", "--fps", "0"], ["render", "--fps", "nan"], ["render", "--steps", "-5"], ["render", "--width", "0"],
    ["render", "--delta", "-1"], ["eval", "--pretrained", "OneObstacle-Point", "--rollouts", "0"],
    ["eval", "--pretrained", "OneObstacle-Point", "--repeats", "0"], ["ira", "--rollouts", "0"],
    ["reproduce", "--out", "x", "--jobs", "0"], ["train", "one_obstacle", "--video", "x.avi"],
])
def test_usage_errors_exit_2_naming_the_argument(argv, capsys):
    from mjrisk.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --" in err[0]


@pytest.mark.parametrize(("argv", "message"), [
    (["render", "--env", "mjrisk/Maze-Point-v0"], "needs a map: --maze-map FILE"),
    (["render", "--env", "evil_module:Env"], "not an mjrisk environment"),
    (["render", "--env", "OneObstacle-Point"], "did you mean mjrisk/OneObstacle-Point-v0"),
    (["ira", "--env", "mjrisk/Maze-Point-v0"], "mjrisk/Maze-Point-v0 needs a map"),
    (["render", "--policy", "pretrained:OneObstacle-Point", "--env", "mjrisk/TwoRooms-Dubins-v0"],
     "was trained on mjrisk/OneObstacle-Point-v0"),
    (["eval", "--pretrained", "OneObstacle-Pont"], "no pretrained policy 'OneObstacle-Pont'"),
])
def test_bad_inputs_get_one_line_errors(argv, message, capsys, tmp_path):
    from mjrisk.cli import main

    assert main(argv + (["--out", str(tmp_path / "v.mp4")] if argv[0] == "render" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and not err[0].endswith("'\"")


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"risk_samples": 2.5}, "risk_samples"), ({"risk_samples": True}, "risk_samples"),
    ({"goal_radius": 0.0}, "goal_radius"),
])
def test_env_arguments_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("mjrisk/OneObstacle-Point-v0", **kwargs)


def test_more_silent_acceptances_are_refused():
    from mjrisk.learn.buffer import ReplayBuffer
    from mjrisk.learn.config import ConfigError, TrainConfig

    env = gym.make("mjrisk/OneObstacle-Point-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        env.step(np.array([1.0 + 1.0j, 0.0]))
    with pytest.raises(ValueError, match="maze_map"):
        gym.make("mjrisk/Maze-Point-v0", maze_map=None)
    bounded = mjrisk.RiskBound(gym.make("mjrisk/OneObstacle-Point-v0"))
    with pytest.raises(ValueError, match="risk_bound"):
        bounded.reset(options={"risk_bound": "0.3"})
    with pytest.raises(ConfigError, match="seed"):
        TrainConfig(seed=2**70)
    buf = ReplayBuffer(10, 4, 2)
    state = buf.state_dict() | {"ptr": 10**9}
    with pytest.raises(ValueError, match="inconsistent"):
        buf.load_state_dict(state)
    planner = Planner.pretrained("OneObstacle-Point")
    with pytest.raises(ValueError, match="max_steps"):
        planner.plan(delta=0.2, max_steps=0)
    with pytest.raises(ValueError, match="delta"):
        planner.act(np.zeros((1, 4)), 5.0)
    from mjrisk.plan.policies import TrainedPolicy

    with pytest.raises(ValueError, match="delta"):
        TrainedPolicy("pretrained:OneObstacle-Point", 5)


def test_divergence_is_reported_as_divergence(tmp_path):
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.trainer import Trainer, TrainingError

    config = TrainConfig(epochs=3, steps_per_epoch=20, updates_per_epoch=5, warmup_steps=20, batch_size=8,
                         hidden=(8,), lr=1e30, risk_lr=1e30, threads=1)
    with pytest.raises(TrainingError, match="became nan|became inf|diverged"):
        Trainer(config, tmp_path / "run", quiet=True).train()


@pytest.mark.parametrize("env_id", ["mjrisk/OneObstacle-Point-v0", "mjrisk/FlyTrapBig-Point-v0"])
def test_the_collision_flag_sees_every_touch_the_exact_swept_test_sees(env_id):
    from mjrisk.risk.swept import segments_touch_walls

    env = gym.make(env_id, process_noise_std=0.5, random_start=True).unwrapped
    misses = steps = 0
    for episode in range(30):
        env.reset(seed=episode)
        env.action_space.seed(episode)
        for _ in range(100):
            p = env.position
            _, _, terminated, _, info = env.step(env.action_space.sample())
            touch = segments_touch_walls(env.maze, p[None], env.position[None], env.scene.radius)[0]
            misses += bool(touch) and not info["collision"]  # a motion that slid is not straight: only misses count
            steps += 1
            if terminated:
                break
    assert misses == 0, f"{misses} of {steps} steps touched a wall unflagged"


def test_ira_builds_its_milp_sparse_and_says_why_it_is_infeasible():
    from scipy import sparse

    from mjrisk.plan.ira import _Problem
    from mjrisk.sim.maze import Maze, get_maze

    maze = get_maze("FlyTrapBig")
    prob = _Problem(maze, maze.start, maze.goal, n_waypoints=50, radius=0.1, v_max=1.0, goal_radius=1.2, n_polygon=16)
    _, (cons,), _, _ = prob.build(np.zeros((50, prob.n_con)))
    assert sparse.issparse(cons.A) and cons.A.nnz < 0.01 * cons.A.shape[0] * cons.A.shape[1]
    enclosed = plan_ira(Maze.from_ascii("S#.\n#..\n..G"), 0.3, goal_radius=0.3)
    assert enclosed.status.startswith("infeasible") and "enclose" in enclosed.status
    assert "raise n_waypoints" in plan_ira("OneObstacle", 0.2, n_waypoints=3).status


def test_a_misspelt_policy_lists_what_is_accepted(capsys, tmp_path):
    from mjrisk.cli import main

    assert main(["render", "--policy", "rando", "--out", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err
    assert "random, straight, pretrained:NAME" in err and "OneObstacle-Point" in err


def test_reproduce_checks_for_matplotlib_before_any_work(tmp_path, monkeypatch):
    from mjrisk.experiments import reproduce as repro

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    with pytest.raises(ImportError, match=r"mjrisk\[repro\]"):
        repro.reproduce(tmp_path / "out", quick=True)
    assert not (tmp_path / "out").exists()  # nothing trained, nothing written


# ---------------------------------------------------------------------- first use (issue 12)
def test_a_video_into_a_missing_folder_is_refused_before_any_work(tmp_path, capsys):
    from mjrisk.cli import main

    missing = tmp_path / "nonexistent_dir"
    assert main(["render", "--out", str(missing / "x.mp4")]) == 2
    assert "does not exist" in capsys.readouterr().err and not missing.exists()
    run = tmp_path / "run"
    assert main(["train", "one_obstacle", "--set", "epochs=1", "--out", str(run), "--video",
                 str(missing / "x.mp4")]) == 2
    assert not run.exists() and not missing.exists()  # refused before training


def test_ira_takes_deltas_like_eval():
    from mjrisk.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["ira", "--deltas", "0.1", "0.2"]).deltas == [0.1, 0.2]
    assert parser.parse_args(["ira", "--delta", "0.3"]).deltas == [0.3]  # the old spelling still works


def test_a_custom_maze_takes_the_start_and_goal_its_advice_names():
    text = "#####\n#...#\n#...#\n#####"
    with pytest.raises(ValueError, match="no start= was given"):
        gym.make("mjrisk/Maze-Point-v0", maze_map=text)
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=text, start=(1.5, 1.5), goal=(2.5, 3.5)).unwrapped
    obs, _ = env.reset(seed=0)
    assert (env.maze.start, env.maze.goal) == ((1.5, 1.5), (2.5, 3.5)) and obs.tolist() == [1.5, 1.5, 2.5, 3.5]
    with pytest.raises(ValueError, match="inside wall cell"):
        gym.make("mjrisk/Maze-Point-v0", maze_map=text, start=(0.5, 0.5), goal=(2.5, 3.5))
    with pytest.raises(ValueError, match="a shipped maze has its own"):
        gym.make("mjrisk/OneObstacle-Point-v0", start=(2.5, 2.5))


@pytest.mark.parametrize("kind", ["link", "dangling link", "hard link", "folder", "fifo"])
def test_the_lock_never_opens_what_is_not_a_regular_file(tmp_path, kind):
    """The lock truncates its file: through a link it would empty another file (or create one outside)."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    run = tmp_path / "run"
    run.mkdir()
    lock = run / ".lock"
    if kind == "link":
        lock.symlink_to(victim)
    elif kind == "dangling link":
        lock.symlink_to(tmp_path / "elsewhere")
    elif kind == "hard link":
        os.link(victim, lock)
    elif kind == "folder":
        lock.mkdir()
    else:
        os.mkfifo(lock)
    with pytest.raises(NotRegularFile, match="not a regular file"):
        FolderLock(run)
    assert victim.read_text() == "keep me" and not (tmp_path / "elsewhere").exists()


def test_a_pretrained_name_is_a_name_never_a_path(tmp_path):
    outside = tmp_path / "outside.pt"
    shutil.copy(PRETRAINED_DIR / "OneObstacle-Point.pt", outside)
    for name in (str(outside.with_suffix("")), "../pretrained/OneObstacle-Point", "OneObstacle-Point.pt", 3):
        with pytest.raises(KeyError, match="no pretrained policy"):
            Planner.pretrained(name)
    assert Planner.pretrained("OneObstacle-Point").env_id == "mjrisk/OneObstacle-Point-v0"


def test_output_files_are_checked_before_any_work(tmp_path, capsys):
    from mjrisk import cli
    from mjrisk._io import check_output_file

    assert check_output_file(tmp_path / "a.json", "--json") == tmp_path / "a.json"
    with pytest.raises(NotADirectoryError, match="--json: .*does not exist"):
        check_output_file(tmp_path / "missing" / "a.json", "--json")
    with pytest.raises(NotRegularFile, match="--json: refusing"):
        check_output_file(tmp_path, "--json")
    # eval and ira would have planned for minutes before finding it out
    assert cli.main(["eval", "--pretrained", "OneObstacle-Point", "--json", str(tmp_path / "no" / "x.json")]) == 2
    assert "--json" in capsys.readouterr().err
    assert cli.main(["ira", "--json", str(tmp_path)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    bench = subprocess.run([sys.executable, "benchmarks/bench_eval.py", "--out", str(tmp_path / "no" / "x.json")],
                           capture_output=True, text=True, cwd=Path(__file__).resolve().parent.parent)
    assert bench.returncode == 2 and "argument --out" in bench.stderr and "does not exist" in bench.stderr


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_policy_and_checkpoint_files_that_are_not_regular_files_are_refused_not_read(tmp_path):
    # A FIFO blocks a reader forever and /dev/zero never ends (the issue: 24 GB of RSS): each is refused by name,
    # in a child process with a time-out, so a regression fails here instead of hanging the suite.
    fifo_run = tmp_path / "fifo"
    fifo_run.mkdir()
    os.mkfifo(fifo_run / "policy.pt")
    zero_run = tmp_path / "zero"
    zero_run.mkdir()
    (zero_run / "policy.pt").symlink_to("/dev/zero")
    for run, kind in ((fifo_run, "a FIFO"), (zero_run, "a device")):
        code = (f"import mjrisk\ntry:\n    mjrisk.Planner.load({str(run)!r})\n"
                "except Exception as e:\n    print(type(e).__name__, e)")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert f"CheckpointError {run / 'policy.pt'}: {kind}, not a regular file" in out.stdout, out.stdout + out.stderr
    from mjrisk.learn.checkpoints import STATE_FORMAT, CheckpointError, safe_load

    with pytest.raises(CheckpointError, match="a folder, not a regular file"):
        safe_load(tmp_path, STATE_FORMAT)
