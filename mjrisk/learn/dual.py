"""Lagrange multipliers over the risk bound, raised and lowered by the risk that probe episodes measure.

``constraint = "dual"`` holds the bound with ``lambda(Delta) * (Q_er - Delta)`` in the policy loss, with
``lambda(Delta)`` piecewise linear over knots spread over the training range of Delta: the dual variables of the
paper's constraint at the start, one per bound, ascended on the execution risks of probe episodes from the fixed
start (not on the critic), each error a relative excess over ``aim * Delta`` clipped to ``[-1, 1]``. Why probes
from the start, the aim, the clip and what ``dual_probes`` changes: ``docs/training.md`` ("The dual
multipliers").
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

# The relative excess divides by the aim; an aim below this counts as this one (a bound of 0 has no relative excess).
_SMALLEST_BOUND = 0.01


class BinnedMultiplier(nn.Module):
    """``lambda(Delta)``, piecewise linear over ``bins`` knots on ``[low, high]`` (constant outside), each starting
    at ``initial``; [`ascend`][] is the dual step. Knots live in buffers: they are saved with the agent's
    ``state_dict`` and take no optimiser."""

    def __init__(self, low: float, high: float, *, bins: int, initial: float, maximum: float, lr: float,
                 aim: float = 1.0):
        super().__init__()
        if not (isinstance(bins, int) and bins >= 1):
            raise ValueError(f"dual_bins must be an integer >= 1, got {bins!r}")
        if not (0.0 <= low <= high <= 1.0):
            raise ValueError(f"need 0 <= low <= high <= 1 for the bound's range, got {low!r} and {high!r}")
        if not (maximum > 0.0 and 0.0 <= initial <= maximum):
            raise ValueError(f"need 0 <= initial multiplier <= lagrange_max, got {initial!r} and {maximum!r}")
        if not lr > 0.0:
            raise ValueError(f"dual_lr must be > 0, got {lr!r}")
        if not 0.0 < aim <= 1.0:
            raise ValueError(f"dual_aim must be in (0, 1], got {aim!r}")
        self.maximum, self.lr, self.aim = float(maximum), float(lr), float(aim)
        knots = torch.linspace(low, high, bins, dtype=torch.float64) if bins > 1 else torch.tensor([low])
        self.register_buffer("knots", knots.float())
        self.register_buffer("value", torch.full((bins,), float(initial)))

    def weights(self, delta: Tensor) -> Tensor:
        """``(B, bins)`` interpolation weights of the bounds ``delta`` ``(B,)``: each row sums to 1."""
        k = self.knots
        if k.numel() == 1 or k[-1] <= k[0]:
            return torch.ones(delta.shape[0], k.numel(), device=delta.device) / k.numel()
        pos = ((delta - k[0]) / (k[-1] - k[0]) * (k.numel() - 1)).clamp(0.0, k.numel() - 1)
        lower = pos.floor().long().clamp(max=k.numel() - 2)
        frac = pos - lower
        w = torch.zeros(delta.shape[0], k.numel(), device=delta.device)
        w.scatter_(1, lower[:, None], (1.0 - frac)[:, None])
        w.scatter_add_(1, (lower + 1)[:, None], frac[:, None])
        return w

    def forward(self, delta: Tensor) -> Tensor:
        """``lambda(Delta)`` ``(B,)`` for the bounds ``delta`` ``(B,)``; no gradient flows into the knots."""
        return self.weights(delta) @ self.value

    @torch.no_grad()
    def ascend(self, deltas: Sequence[float], risks: Sequence[float]) -> None:
        """One dual step from probe episodes: their bounds and measured execution risks (equal lengths)."""
        if len(deltas) != len(risks):
            raise ValueError(f"{len(deltas)} bounds but {len(risks)} risks")
        if not deltas:
            return
        d = torch.tensor(deltas, dtype=torch.float32, device=self.value.device)
        r = torch.tensor(risks, dtype=torch.float32, device=self.value.device)
        a = (self.aim * d).clamp_min(_SMALLEST_BOUND)
        error = ((r - a) / a).clamp(-1.0, 1.0)
        step = self.weights(d).T @ error
        self.value.add_(self.lr * step).clamp_(0.0, self.maximum)
