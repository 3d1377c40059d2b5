"""Files that cannot be trusted, outputs that are not ours, folders with two writers, inputs out of range
(issue 9): each test fails on the code before its fix."""

import io
import json
import os
import subprocess
import sys
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch

import mjrisk  # noqa: F401
from mjrisk._io import FolderInUse, FolderLock, NotRegularFile, atomic_write_text
from mjrisk.checkpoints import POLICY_FORMAT, CheckpointError, UnsafeCheckpoint, atomic_save, safe_load
from mjrisk.ira import plan_ira
from mjrisk.planner import PRETRAINED_DIR, Planner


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
    from mjrisk.config import TrainConfig
    from mjrisk.trainer import Trainer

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
