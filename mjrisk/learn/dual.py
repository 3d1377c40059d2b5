"""Lagrange multipliers over the risk bound, raised and lowered by the risk that probe episodes measure.

``constraint = "dual"`` (:mod:`mjrisk.learn.sac`) holds the bound with ``lambda(Delta) * (Q_er - Delta)`` in the policy
loss, where ``lambda(Delta)`` is piecewise linear over ``bins`` knots spread evenly over the training range of
Delta. The multipliers are the dual variables of the paper's constraint ``er(s_0 | pi, Delta) <= Delta`` at the
start ``s_0``, one constraint per bound. Their ascent step uses execution risks measured by probe episodes
(``1 - prod(1 - r_t)`` over the states they visit; every epoch the trainer runs ``bins`` of them from the fixed
start, at bounds drawn in equal strata of the training range), not the risk critic. A critic that over- or
under-estimates the risk therefore cannot hold the policy away from its bound for long: a measured excess raises
the multiplier, a measured slack lowers it.

Why probes from the start, not the training episodes: those start anywhere in the free space (how the paper
trains), and most starts have no wall near their shortest path. Their risks, near 0, would lower every multiplier
whatever the policy does from the start that the bound is about.

``aim`` below 1 aims the probes' risk at ``aim * Delta``, a margin for what one probe a bound cannot see (the
noise of a closed-loop probe, the bounds between the knots). No aim is below 0.01 (a bound of 0 has no relative
excess): a training range from 0 (``delta_low = 0``) puts the lowest knot at a bound of 0, aimed at 0.01, where the
policy learns the least risk it can take. A closed-loop certificate at a low bound needs that input.

The ascent follows the gradient of ``sum_i lambda(Delta_i) * e_i`` with respect to the knots: episode ``i`` moves
the two knots around its Delta in proportion to its interpolation weights, by ``lr * e_i``. The error is the
episode's relative excess over its aim, ``e_i = (risk_i - a_i) / a_i`` with ``a_i = aim * Delta_i``, clipped to
``[-1, 1]``: a risk can exceed its aim by far more than it can fall short of it (``risk_i >= 0``). Early in training
nearly every probe ends in a wall: at a bound of 0.05, a risk near 1 is a relative excess of 19, while the largest
slack is 1, so unclipped, each such epoch would take nineteen slack ones to undo. Clipped, an excess moves a knot
no faster than a slack does; near the fixed point, where the risks sit at their aim, the clip does not act. A knot
stays in ``[0, maximum]``.

Where single probes' risks are skewed, the clip acts near the fixed point too: most probes pass clear of the walls
and a few touch one, so the clip cuts the few large excesses and not the many slacks, and the multipliers come to
hold the probes' median risk near the aim while their mean, which the bound is about, stays above it. On the car's
swept dual run (seed 1 at 800 epochs, 1,000 probes at Delta = 0.05, aim 0.045) the probes' median risk was 0.047
and their mean 0.121 (``benchmarks/probe_measures.py``). The trainer's ``dual_probes = k`` runs ``k`` probes a
stratum at one bound and passes their mean risk to :meth:`BinnedMultiplier.ascend`: the mean of ``k`` is less
skewed, and the fixed point moves toward the mean as ``k`` grows. What a probe measures is the trainer's
``dual_measure`` (:class:`mjrisk.learn.config.TrainConfig`).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

# The relative excess divides by the aim; an aim below this counts as this one (a bound of 0 has no relative excess).
_SMALLEST_BOUND = 0.01


class BinnedMultiplier(nn.Module):
    """``lambda(Delta)``, piecewise linear over ``bins`` knots on ``[low, high]`` (constant outside), each starting
    at ``initial``; :meth:`ascend` is the dual step. Knots live in buffers: they are saved with the agent's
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
