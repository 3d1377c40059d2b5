"""Starting a run from another run's networks (``TrainConfig.init_from``).

A new run normally starts from freshly initialised networks. With ``init_from`` it starts from the networks of a
finished (or checkpointed) run: the policy (and its average), the twin Q critics, the risk critic (and their
targets) and the entropy temperature. Nothing else comes with them: not the multipliers (their knots span the new
run's own range of bounds), not the optimisers' moments, not the replay buffer, not the random streams. What the
new run changes (the risk model, the training noise, the constraint) it then trains on from that start.

The source is read with [`mjrisk.learn.checkpoints.safe_load`][] (tensors and plain values, its content hash checked)
and checked before use: a training state of mjrisk's, made for the same environment and the same networks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from mjrisk.learn.checkpoints import STATE_FORMAT, CheckpointError, content_digest, safe_load
from mjrisk.learn.config import ConfigError, TrainConfig

#: The agent's parts a warm start carries over (``RiskSAC.state_dict`` prefixes).
PARTS = ("policy", "policy_avg", "q", "q_target", "er", "er_target", "log_alpha")

#: Keys the source's config must share with the new run's: the environment and the networks' shapes.
SAME = ("env_id", "algo", "hidden", "budget", "risk_ensemble")


def source_path(config: TrainConfig, run_dir: Path) -> Path:
    """The ``checkpoint.pt`` that ``config.init_from`` names for the run in ``run_dir``: ``{seed}`` stands for the
    run's seed, a relative path is relative to the folder that holds the run (so a sibling run is named by its
    folder's name), and a folder means its ``checkpoint.pt``."""
    text = config.init_from.replace("{seed}", str(config.seed))  # no str.format: the text is data, not a template
    path = Path(text).expanduser()
    if not path.is_absolute():
        path = Path(run_dir).parent / path
    return path / "checkpoint.pt" if path.is_dir() else path


def load(agent: torch.nn.Module, config: TrainConfig, run_dir: Path) -> dict[str, Any]:
    """Load the networks that ``config.init_from`` names into ``agent`` (a fresh [`mjrisk.learn.sac.RiskSAC`][] of
    ``config``); returns where they came from: the file, its content hash and the epoch it was saved at."""
    path = source_path(config, run_dir)
    if not path.is_file():
        raise ConfigError(f"init_from {config.init_from!r}: {path} is not a run's training state (checkpoint.pt): "
                          "train that run first (a relative path is relative to the folder that holds this run)")
    try:
        state = safe_load(path, STATE_FORMAT)
    except CheckpointError as err:  # a policy file, another file: said of init_from, which named it
        raise ConfigError(f"init_from {config.init_from!r}: {err} (a warm start reads a run's training state: "
                          "its folder or its checkpoint.pt)") from None
    try:
        source = TrainConfig.from_toml(state["config"], source=f"{path} (its config)")
        weights, epoch = state["agent"], state["epoch"]
    except KeyError as err:
        raise CheckpointError(f"{path}: a training state without a readable config and agent ({err})") from None
    if not (isinstance(weights, dict) and all(isinstance(v, torch.Tensor) for v in weights.values())
            and isinstance(epoch, int)):
        raise CheckpointError(f"{path}: a training state without a readable agent (tensors) and epoch")
    for key in SAME:
        if getattr(source, key) != getattr(config, key):
            raise ConfigError(f"init_from {path}: it was trained with {key} = {getattr(source, key)!r}, this run "
                              f"has {getattr(config, key)!r}; a warm start needs the same environment and networks")
    if source.conditioned != config.conditioned:
        raise ConfigError(f"init_from {path}: one run's policy takes the bound Delta as an input and the other's "
                          "does not; a warm start needs the same networks")
    carried = {k: v for k, v in weights.items() if k.split(".")[0] in PARTS}
    if agent.policy_avg is not None and not any(k.startswith("policy_avg.") for k in carried):
        carried.update({f"policy_avg.{k[len('policy.'):]}": v for k, v in carried.items() if k.startswith("policy.")})
    if agent.policy_avg is None:
        carried = {k: v for k, v in carried.items() if not k.startswith("policy_avg.")}
    expected = {k for k in agent.state_dict() if k.split(".")[0] in PARTS}
    if set(carried) != expected:
        missing, extra = sorted(expected - set(carried)), sorted(set(carried) - expected)
        raise CheckpointError(f"{path}: its agent does not fit this run's networks (missing {missing[:4]}, "
                              f"unexpected {extra[:4]})")
    try:
        agent.load_state_dict(carried, strict=False)
    except RuntimeError as err:  # a shape that differs
        raise CheckpointError(f"{path}: its agent does not fit this run's networks: "
                              f"{str(err).splitlines()[-1].strip()}") from None
    return {"path": str(path), "sha256": content_digest(state), "epoch": epoch}
