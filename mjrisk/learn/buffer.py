"""A preallocated replay buffer: one float32 tensor, one row per transition, sampled with an explicit generator."""

from __future__ import annotations

import torch
from torch import Tensor

from mjrisk.learn.sac import Batch


class ReplayBuffer:
    """Transitions as rows of one ``(capacity, width)`` tensor, so a batch is a single gather.

    Row layout: ``obs | act | rew | next_obs | terminated | delta | next_delta | risk | risk_to_go | valid``.
    When full, the oldest rows are overwritten.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, device: str | torch.device = "cpu"):
        self.capacity, self.obs_dim, self.act_dim = int(capacity), obs_dim, act_dim
        o, a = obs_dim, act_dim
        widths = {"obs": o, "act": a, "rew": 1, "next_obs": o, "terminated": 1, "delta": 1, "next_delta": 1,
                  "risk": 1, "risk_to_go": 1, "risk_to_go_valid": 1}
        self.columns: dict[str, slice] = {}
        start = 0
        for name, width in widths.items():
            self.columns[name] = slice(start, start + width)
            start += width
        self.width = start
        self.data = torch.zeros((self.capacity, self.width), dtype=torch.float32, device=device)
        self.size = 0
        self.ptr = 0

    def add(self, row: Tensor) -> int:
        """Store one transition row (``width`` floats); returns its index."""
        index = self.ptr
        self.data[index] = row
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return index

    def set_risk_to_go(self, indices: list[int], values: list[float]) -> None:
        """Write finished-episode Monte Carlo risk-to-go targets and mark them valid."""
        idx = torch.tensor(indices, dtype=torch.long, device=self.data.device)
        self.data[idx, self.columns["risk_to_go"].start] = torch.tensor(values, dtype=torch.float32,
                                                                        device=self.data.device)
        self.data[idx, self.columns["risk_to_go_valid"].start] = 1.0

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        rows = self.data[torch.randint(0, self.size, (batch_size,), generator=generator, device=self.data.device)]
        c = self.columns
        return Batch(
            obs=rows[:, c["obs"]], act=rows[:, c["act"]], rew=rows[:, c["rew"].start],
            next_obs=rows[:, c["next_obs"]], terminated=rows[:, c["terminated"].start],
            delta=rows[:, c["delta"].start], next_delta=rows[:, c["next_delta"].start],
            risk=rows[:, c["risk"].start], risk_to_go=rows[:, c["risk_to_go"].start],
            risk_to_go_valid=rows[:, c["risk_to_go_valid"].start],
        )

    def state_dict(self) -> dict:
        return {"data": self.data[: self.size].cpu().clone(), "size": self.size, "ptr": self.ptr,
                "capacity": self.capacity}

    def load_state_dict(self, state: dict, *, rows_added: int | None = None) -> None:
        """Restore [`state_dict`][]. A buffer saved with a smaller capacity loads into a larger one (a run
        extended to more epochs) only where ``rows_added``, the rows it was ever given, shows that it never
        overwrote one: its rows are then in the order a larger buffer would hold them."""
        stored = int(state["capacity"])
        size, ptr = state["size"], state["ptr"]
        if state["data"].shape[1] != self.width or stored > self.capacity:
            raise ValueError("replay buffer checkpoint does not match this configuration")
        if not (isinstance(size, int) and isinstance(ptr, int) and 0 <= size <= stored
                and 0 <= ptr < stored and (size == stored or ptr == size)
                and state["data"].shape[0] == size):
            raise ValueError(f"replay buffer checkpoint is inconsistent (size={size!r}, ptr={ptr!r}, "
                             f"{state['data'].shape[0]} rows, capacity {stored})")
        if stored < self.capacity:
            if rows_added != size:
                raise ValueError(f"a replay buffer of capacity {stored} that has overwritten rows (or whose count "
                                 f"of rows is unknown) cannot grow to {self.capacity}")
            ptr = size
        self.size, self.ptr = size, ptr
        self.data[: self.size] = state["data"].to(self.data.device)
