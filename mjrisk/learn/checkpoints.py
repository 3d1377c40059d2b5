"""mjrisk's ``.pt`` files: the exported policy (``policy.pt``) and the training state (``checkpoint.pt``).

Both are written atomically ([`atomic_save`][]) and read with ``torch.load(weights_only=True)``
([`safe_load`][]): tensors and plain containers only, so loading a file never executes code from it. What a
file says is data, checked before use: a policy's ``env_id`` must be an id that mjrisk registers, since
gymnasium would import the module named in any other id.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import warnings
import zipfile
from pathlib import Path
from typing import Any

import torch

from mjrisk._io import atomic_path, is_number

POLICY_FORMAT = "mjrisk-policy-v1"
STATE_FORMAT = "mjrisk-train-state-v1"
#: What each format is, in the words of an error message.
FORMAT_NAMES = {POLICY_FORMAT: "policy file (policy.pt)", STATE_FORMAT: "training state (checkpoint.pt)"}


class CheckpointError(RuntimeError):
    """A file that is not a readable mjrisk file of the expected kind, or whose contents fail a check."""


class UnsafeCheckpoint(CheckpointError):
    """A file that would need unpickling arbitrary objects; it is refused, never executed."""


def content_digest(obj: Any) -> str:
    """A SHA-256 of everything in ``obj`` (nested dicts, lists, tensors and plain values), independent of how
    torch lays the file out: tensors count by dtype, shape and raw bytes, dicts in sorted key order."""
    h = hashlib.sha256()

    def feed(x: Any) -> None:
        if isinstance(x, torch.Tensor):
            t = x.detach().cpu().contiguous()
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
        elif isinstance(x, dict):
            h.update(f"D{len(x)}".encode())
            for key in sorted(x, key=repr):
                feed(key)
                feed(x[key])
        elif isinstance(x, (list, tuple)):
            h.update(f"L{len(x)}".encode())
            for item in x:
                feed(item)
        else:
            h.update(f"V{type(x).__name__}:{x!r};".encode())

    feed(obj)
    return h.hexdigest()


def atomic_save(obj: dict[str, Any], path: Path) -> None:
    """``torch.save`` atomically (see [`mjrisk._io`][]) with the content hash stored beside the contents
    (``sha256``, checked by [`safe_load`][]), synced to disk before the rename (as every atomic write is)."""
    obj = {k: v for k, v in obj.items() if k != "sha256"}
    obj["sha256"] = content_digest(obj)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        torch.save(obj, f)


def check_regular_file(path: Path) -> None:
    """Raise [`CheckpointError`][] unless ``path`` is (or links to) a regular file; ``FileNotFoundError`` where
    nothing is there."""
    mode = os.stat(path).st_mode  # follows symlinks
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode) else \
            "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file"
        raise CheckpointError(f"{path}: {kind}, not a regular file; refusing to read it (a FIFO would block "
                              "forever, a device has no end)")


def safe_load(path: Path, expected_format: str) -> dict[str, Any]:
    """Load a ``.pt`` file with ``weights_only=True`` (tensors and plain containers only, no code) and verify its
    content hash. A file from before content hashes loads with a warning. Only a regular file is read (through
    symlinks): a FIFO would block the reader forever and a device such as /dev/zero has no end."""
    check_regular_file(path)
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as err:
        text = str(err)
        if not zipfile.is_zipfile(path):
            raise UnsafeCheckpoint(
                f"{path}: refusing to load: not a complete torch archive (truncated, or a plain pickle, which mjrisk "
                "never unpickles because it could execute code)") from None
        if "Unsupported global" in text:  # the file names a Python object to build: refused, never run
            raise UnsafeCheckpoint(
                f"{path}: refusing to load: the file asks for arbitrary Python objects, which could execute "
                "code. mjrisk files hold only tensors and plain values."
            ) from None
        detail = text.split("WeightsUnpickler error:")[-1].split("Check the documentation")[0].strip()
        raise CheckpointError(f"{path}: damaged or not a torch file (its contents cannot be read: "
                              f"{detail[:200] or type(err).__name__}); nothing in it was executed") from None
    if not isinstance(obj, dict) or obj.get("format") != expected_format:
        found = obj.get("format") if isinstance(obj, dict) else None
        what = f": it is an mjrisk {FORMAT_NAMES[found]}" if found in FORMAT_NAMES else ""
        raise CheckpointError(f"{path}: not an mjrisk {FORMAT_NAMES[expected_format]}{what}")
    stored = obj.pop("sha256", None)
    if stored is None:
        warnings.warn(f"{path} has no content hash (written by an older mjrisk): its integrity cannot be "
                      "checked; saving it again adds one", stacklevel=2)
    elif stored != content_digest(obj):
        raise CheckpointError(f"{path}: damaged: its contents do not match the content hash stored with them "
                              "(changed bytes); refusing to use it")
    return obj


#: The policy metadata every ``policy.pt`` carries, with the type each value must have.
POLICY_META = {"env_id": str, "risk_noise_std": float, "conditioned": bool, "budget": str, "hidden": list,
               "obs_dim": int, "act_dim": int, "algo": str, "epoch": int, "obs_center": list, "obs_half": list,
               "act_low": list, "act_high": list}

#: The policy metadata that makes its environment beside ``env_id`` (`mjrisk.envs.registration.env_kwargs`).
ENV_KEYS = ("maze_map", "start", "goal", "maze_size", "maze_families")

POLICY_CHOICES = {"budget": ("fixed", "remaining"), "risk_model": ("state", "swept"),
                  "constraint": ("penalty", "lagrangian", "dual"), "algo": ("risk_sac", "sac")}


# Far above any network mjrisk trains (256 x 256 on a few inputs): a file asking for more is not one of ours, and
# building it could take all the memory before the weights are even compared.
_MAX_WIDTH, _MAX_LAYERS, _MAX_DIM = 4096, 16, 1024


def _check_shapes(path: Path, meta: dict[str, Any]) -> None:
    """The network's sizes and the normalisation vectors: integers in range, finite numbers of the right length."""
    for key in ("obs_dim", "act_dim"):
        if not 1 <= meta[key] <= _MAX_DIM:
            raise CheckpointError(f"{path}: policy metadata {key!r} must be in [1, {_MAX_DIM}], got {meta[key]!r}")
    hidden = meta["hidden"]
    if not (1 <= len(hidden) <= _MAX_LAYERS and all(isinstance(h, int) and not isinstance(h, bool)
                                                     and 1 <= h <= _MAX_WIDTH for h in hidden)):
        raise CheckpointError(f"{path}: policy metadata 'hidden' must be 1 to {_MAX_LAYERS} layer widths, integers "
                              f"in [1, {_MAX_WIDTH}], got {hidden!r}")
    for key, dim in (("obs_center", "obs_dim"), ("obs_half", "obs_dim"), ("act_low", "act_dim"),
                     ("act_high", "act_dim")):
        vector = meta[key]
        if not (len(vector) == meta[dim] and all(is_number(v) and math.isfinite(v) for v in vector)):
            raise CheckpointError(f"{path}: policy metadata {key!r} must be {meta[dim]} finite numbers ({dim}), "
                                  f"got {vector!r}")
    if not all(h > 0 for h in meta["obs_half"]):
        raise CheckpointError(f"{path}: policy metadata 'obs_half' must be positive, got {meta['obs_half']!r}")
    if not all(lo < hi for lo, hi in zip(meta["act_low"], meta["act_high"])):
        raise CheckpointError(f"{path}: policy metadata needs act_low < act_high, got {meta['act_low']!r} and "
                              f"{meta['act_high']!r}")


def _check_movers(path: Path, meta: dict[str, Any]) -> None:
    """What a policy trained among movers records: the tracker's slots and the movers' tables (data, checked)."""
    from mjrisk.limits import MAX_MOVERS
    from mjrisk.sim.movers import MoverError, movers_from_config

    tracked = meta.get("tracked_movers", 0)
    if isinstance(tracked, bool) or not isinstance(tracked, int) or not 0 <= tracked <= MAX_MOVERS:
        raise CheckpointError(f"{path}: policy metadata 'tracked_movers' must be an integer in [0, {MAX_MOVERS}], "
                              f"got {tracked!r}")
    if "trained_movers" in meta:
        try:
            movers_from_config(meta["trained_movers"])
        except MoverError as err:
            raise CheckpointError(f"{path}: policy metadata 'trained_movers': {err}") from None


def read_policy(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """The weights and the checked metadata of a ``policy.pt``."""
    from mjrisk.envs.registration import env_ids, env_kwargs

    blob = safe_load(path, POLICY_FORMAT)
    try:
        meta = json.loads(blob["meta"])
        state_dict = blob["state_dict"]
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"{path}: a policy file without readable metadata and weights ({err})") from None
    if not isinstance(meta, dict) or not isinstance(state_dict, dict):
        raise CheckpointError(f"{path}: a policy file without readable metadata and weights")
    for key, kind in POLICY_META.items():
        value = meta.get(key)
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if kind is float:
            ok = is_number(value) and math.isfinite(value) and value > 0
        if not ok:
            raise CheckpointError(f"{path}: policy metadata {key!r} must be a {kind.__name__}, got {value!r}")
    if meta["env_id"] not in env_ids():
        raise CheckpointError(f"{path}: policy metadata names env_id {meta['env_id']!r}, which is not an "
                              "environment mjrisk registers; refusing to make it (another id could import code)")
    try:  # a map of the user's travels in the file: data, checked as a config's is
        env_kwargs(meta["env_id"], **{k: meta[k] for k in ENV_KEYS if k in meta})
    except ValueError as err:
        raise CheckpointError(f"{path}: policy metadata: {err}") from None
    if not isinstance(meta.get("random_goal", False), bool):
        raise CheckpointError(f"{path}: policy metadata 'random_goal' must be a bool, got {meta['random_goal']!r}")
    goal = meta.get("trained_goal")  # absent in older files
    if goal is not None and not (isinstance(goal, list) and len(goal) == 2 and all(is_number(v) for v in goal)):
        raise CheckpointError(f"{path}: policy metadata 'trained_goal' must be [x, y], got {goal!r}")
    for key, allowed in POLICY_CHOICES.items():
        if key in meta and meta[key] not in allowed:  # risk_model and constraint: absent in older files
            raise CheckpointError(f"{path}: policy metadata {key!r} must be one of {allowed}, got {meta[key]!r}")
    if meta["epoch"] < 0:
        raise CheckpointError(f"{path}: policy metadata 'epoch' must be >= 0, got {meta['epoch']!r}")
    _check_movers(path, meta)
    _check_shapes(path, meta)
    low_high = meta.get("delta_range")  # absent in older files
    if low_high is not None and not (isinstance(low_high, list) and len(low_high) == 2
                                     and all(is_number(v) for v in low_high)
                                     and 0.0 <= low_high[0] <= low_high[1] <= 1.0):
        raise CheckpointError(f"{path}: policy metadata 'delta_range' must be [low, high] with "
                              f"0 <= low <= high <= 1, got {low_high!r}")
    return state_dict, meta


def policy_epoch(run_dir: Path) -> int:
    """The epoch of the run's exported ``policy.pt`` (0 when there is none)."""
    path = Path(run_dir) / "policy.pt"
    return int(json.loads(safe_load(path, POLICY_FORMAT)["meta"])["epoch"]) if path.exists() else 0
