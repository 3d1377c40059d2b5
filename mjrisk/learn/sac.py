"""Risk-conditioned soft actor-critic: networks and the update, top to bottom in [`RiskSAC.update`][].

Section IV of the paper. Inputs are the normalised observation, the action, and (``conditioned``) the risk
bound Delta. Twin soft Q critics share one batched ensemble forward; the risk critic ``Q_er(s, a, Delta)`` is a
separate network (its own learning rate) whose sigmoid output is the execution risk in [0, 1].

The policy holds the bound in one of three ways (``constraint``):

- ``"penalty"`` (the paper's): ``lambda_er * ReLU(Q_er - Delta)`` at a fixed rate ``lambda_er``. Soft: wherever
  the return gained by more risk exceeds ``lambda_er``, the optimum exceeds the bound.
- ``"lagrangian"``: ``lambda(s, Delta) * (Q_er - Delta)`` with a state-wise multiplier network (as in feasible
  actor-critic) trained by dual ascent: raised where the policy's risk exceeds its bound, lowered to 0 where it
  is slack. A state where no action keeps the bound raises only its own multiplier, not everyone's. The
  multiplier is ``lagrange_max * sigmoid(.)``, starting at ``lambda_er``.
- ``"dual"``: ``lambda(Delta) * (Q_er - Delta)`` with multipliers over the bound (`mjrisk.learn.dual`) whose ascent
  uses the execution risk that probe episodes from the start measured, not the critic's estimate; the trainer
  takes that step once an epoch.

Whichever way, the policy sees the risk critic's estimate, and a critic that underestimates a risky action's risk
lets the policy take it. ``risk_ensemble = E > 1`` trains ``E`` risk critics (independent initialisations, one
batched forward) on the same target and gives the policy the pessimistic ``mean + risk_pessimism * std`` over
members (clamped to [0, 1]); the bootstrap target uses the members' mean.

``average_policy = True`` keeps ``policy_avg``, an average of the policy's weights that the trainer moves once an
epoch ([`RiskSAC.average_policy`][]) and exports instead of the last epoch's weights. A policy's plans swing from
one epoch's updates to the next (its evaluated risk by 11 to 14 % of its mean on OneObstacle, with no correlation
between neighbouring epochs); the average of many epochs' weights swings less.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mjrisk.learn.dual import BinnedMultiplier

if TYPE_CHECKING:
    from mjrisk.learn.config import TrainConfig

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
CONSTRAINTS = ("penalty", "lagrangian", "dual")


class Batch(NamedTuple):
    """A batch of transitions; every field has ``B`` rows."""

    obs: Tensor  # (B, obs_dim) normalised observation at s
    act: Tensor  # (B, act_dim) action in [-1, 1]
    rew: Tensor  # (B,)
    next_obs: Tensor  # (B, obs_dim)
    terminated: Tensor  # (B,) 1.0 where s' ended the episode by reaching the goal (time-outs bootstrap)
    delta: Tensor  # (B,) observed risk bound at s
    next_delta: Tensor  # (B,) observed risk bound at s' (differs from delta with the remaining budget)
    risk: Tensor  # (B,) immediate risk r_b(s')
    risk_to_go: Tensor  # (B,) Monte Carlo execution risk from s' on (valid where risk_to_go_valid)
    risk_to_go_valid: Tensor  # (B,) 1.0 once the transition's episode has finished


class EnsembleLinear(nn.Module):
    """``E`` independent linear layers applied in one batched matmul: input ``(E, B, in)``, output ``(E, B, out)``."""

    def __init__(self, ensemble: int, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)  # the scale of nn.Linear's default initialisation
        self.weight = nn.Parameter(torch.empty(ensemble, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(ensemble, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: Tensor) -> Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU(inplace=True)]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def ensemble_mlp(members: int, in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """``members`` independent MLPs in one batched forward: input ``(E, B, in)``, output ``(E, B, out)``."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [EnsembleLinear(members, in_dim, h), nn.ReLU(inplace=True)]
        in_dim = h
    layers.append(EnsembleLinear(members, in_dim, out_dim))
    return nn.Sequential(*layers)


class TwinQ(nn.Module):
    """Two soft Q critics in one ensemble: ``forward(x) -> (2, B)``."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = ensemble_mlp(2, in_dim, hidden, 1)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x.unsqueeze(0).expand(2, -1, -1)).squeeze(-1)


class RiskCritic(nn.Sequential):
    """``members`` risk critics ``Q_er(s, a, Delta)``: ``forward(x) -> (E, B)`` logits. Its layers are its own
    (a plain MLP's for one member: the paper's critic, in the layout of checkpoints written before ensembles)."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...], members: int = 1):
        super().__init__(*(mlp(in_dim, hidden, 1) if members == 1 else ensemble_mlp(members, in_dim, hidden, 1)))
        self.members = members

    def forward(self, x: Tensor) -> Tensor:
        if self.members == 1:
            return super().forward(x).squeeze(-1).unsqueeze(0)
        return super().forward(x.unsqueeze(0).expand(self.members, -1, -1)).squeeze(-1)


class Policy(nn.Module):
    """Tanh-Gaussian policy ``pi(a | s[, Delta])`` with actions in ``[-1, 1]``."""

    def __init__(self, in_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.trunk = mlp(in_dim, hidden[:-1], hidden[-1]) if len(hidden) > 1 else nn.Linear(in_dim, hidden[-1])
        self.head = nn.Linear(hidden[-1], 2 * act_dim)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        mean, log_std = self.head(F.relu(self.trunk(x))).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, x: Tensor, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """A reparameterised action and its log-probability ``(B,)``."""
        mean, log_std = self(x)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        u = mean + std * noise
        a = torch.tanh(u)
        # log N(u) minus the tanh Jacobian, in the numerically stable form 2 (log 2 - u - softplus(-2u)).
        logp = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return a, logp

    def act(self, x: Tensor) -> Tensor:
        """The deterministic action ``tanh(mean)``."""
        return torch.tanh(self(x)[0])


class Multiplier(nn.Module):
    """The state-wise Lagrange multiplier ``lambda(s, Delta) = maximum * sigmoid(net(s, Delta))`` in
    ``(0, maximum)``, ``(B,)``; it starts at ``initial`` everywhere (the output layer's bias)."""

    def __init__(self, in_dim: int, *, initial: float, maximum: float, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        if not (maximum > 0.0 and 0.0 < initial < maximum):
            raise ValueError(f"need 0 < initial multiplier < lagrange_max, got {initial!r} and {maximum!r}")
        self.maximum = float(maximum)
        self.net = mlp(in_dim, hidden, 1)
        with torch.no_grad():
            self.net[-1].weight.zero_()
            self.net[-1].bias.fill_(math.log(initial / (maximum - initial)))

    def forward(self, x: Tensor) -> Tensor:
        return self.maximum * torch.sigmoid(self.net(x).squeeze(-1))


def _polyak(target: nn.Module, source: nn.Module, tau: float) -> None:
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


class RiskSAC(nn.Module):
    """All networks, optimisers and the temperature of one agent; [`update`][] is one gradient step."""

    def __init__(self, obs_dim: int, act_dim: int, *, conditioned: bool, hidden: tuple[int, ...] = (256, 256),
                 lr: float = 3e-4, risk_lr: float = 1e-3, gamma: float = 0.99, tau: float = 0.005,
                 lambda_er: float = 10.0, risk_target: str = "bootstrap", target_entropy: float | None = None,
                 constraint: str = "penalty", lagrange_lr: float = 3e-4, lagrange_max: float = 100.0,
                 risk_ensemble: int = 1, risk_pessimism: float = 0.0,
                 delta_range: tuple[float, float] = (0.05, 0.4), dual_bins: int = 8, dual_lr: float = 1.0,
                 dual_aim: float = 1.0, average_policy: bool = False):
        super().__init__()
        if constraint not in CONSTRAINTS:
            raise ValueError(f"constraint must be one of {CONSTRAINTS}, got {constraint!r}")
        if not (isinstance(risk_ensemble, int) and risk_ensemble >= 1):
            raise ValueError(f"risk_ensemble must be an integer >= 1, got {risk_ensemble!r}")
        if not (math.isfinite(risk_pessimism) and risk_pessimism >= 0.0):
            raise ValueError(f"risk_pessimism must be a finite number >= 0, got {risk_pessimism!r}")
        self.risk_pessimism = float(risk_pessimism)
        self.conditioned = conditioned
        self.gamma, self.tau, self.lambda_er, self.risk_target = gamma, tau, lambda_er, risk_target
        self.constraint = constraint
        self.target_entropy = float(-act_dim if target_entropy is None else target_entropy)
        in_pi = obs_dim + (1 if conditioned else 0)
        in_q = in_pi + act_dim
        self.policy = Policy(in_pi, act_dim, hidden)
        self.policy_avg: Policy | None = None
        if average_policy:
            self.policy_avg = Policy(in_pi, act_dim, hidden)
            self.policy_avg.load_state_dict(self.policy.state_dict())
            self.policy_avg.requires_grad_(False)
        self.q = TwinQ(in_q, hidden)
        self.q_target = TwinQ(in_q, hidden)
        self.q_target.load_state_dict(self.q.state_dict())
        self.er = RiskCritic(in_q, hidden, risk_ensemble)
        self.er_target = RiskCritic(in_q, hidden, risk_ensemble)
        self.er_target.load_state_dict(self.er.state_dict())
        for p in (*self.q_target.parameters(), *self.er_target.parameters()):
            p.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        # fused: one kernel per optimiser step instead of a loop over parameters (measured 25 % of an update).
        self.pi_opt = torch.optim.Adam(self.policy.parameters(), lr=lr, fused=True)
        self.q_opt = torch.optim.Adam(self.q.parameters(), lr=lr, fused=True)
        self.er_opt = torch.optim.Adam(self.er.parameters(), lr=risk_lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=lr, fused=True)
        self.multiplier: Multiplier | None = None
        if conditioned and constraint == "lagrangian":
            self.multiplier = Multiplier(in_pi, initial=lambda_er, maximum=lagrange_max)
            self.lagrange_opt = torch.optim.Adam(self.multiplier.parameters(), lr=lagrange_lr, fused=True)
        self.dual: BinnedMultiplier | None = None
        if conditioned and constraint == "dual":
            self.dual = BinnedMultiplier(*delta_range, bins=dual_bins, initial=lambda_er, maximum=lagrange_max,
                                         lr=dual_lr, aim=dual_aim)

    @classmethod
    def from_config(cls, config: TrainConfig, obs_dim: int, act_dim: int) -> RiskSAC:
        """The agent that ``config`` trains (the trainer's, and the one a run's checkpoint loads into)."""
        return cls(obs_dim, act_dim, conditioned=config.conditioned, hidden=config.hidden, lr=config.lr,
                   risk_lr=config.risk_lr, gamma=config.gamma, tau=config.tau,
                   lambda_er=config.lambda_er if config.conditioned else 0.0, risk_target=config.risk_target,
                   target_entropy=config.target_entropy, constraint=config.constraint,
                   lagrange_lr=config.lagrange_lr, lagrange_max=config.lagrange_max,
                   risk_ensemble=config.risk_ensemble, risk_pessimism=config.risk_pessimism,
                   delta_range=(config.delta_low, config.delta_high), dual_bins=config.dual_bins,
                   dual_lr=config.dual_lr, dual_aim=config.dual_aim, average_policy=config.policy_average > 0)

    @property
    def exported_policy(self) -> Policy:
        """The policy a run exports: the average of its epochs' weights where it keeps one, else the policy."""
        return self.policy if self.policy_avg is None else self.policy_avg

    # ------------------------------------------------------------------ inputs
    def policy_input(self, obs: Tensor, delta: Tensor) -> Tensor:
        return torch.cat([obs, delta.unsqueeze(-1)], dim=-1) if self.conditioned else obs

    def risk(self, x_pi: Tensor, act: Tensor) -> Tensor:
        """The estimate of ``Q_er`` in [0, 1] that the policy sees, for policy inputs ``x_pi`` and actions:
        ``(B,)`` (pessimistic over an ensemble)."""
        return self._pessimistic(torch.sigmoid(self.er(torch.cat([x_pi, act], dim=-1))))

    def _pessimistic(self, p: Tensor) -> Tensor:
        """``(E, B)`` member risks to the policy's estimate ``(B,)``: ``mean + risk_pessimism * std``."""
        if p.shape[0] == 1:
            return p[0]
        estimate = p.mean(0)
        if self.risk_pessimism > 0.0:
            estimate = (estimate + self.risk_pessimism * p.std(0, correction=0)).clamp(max=1.0)
        return estimate

    # ------------------------------------------------------------------ the update
    def update(self, b: Batch, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """One gradient step on every network; returns the losses and diagnostics as 0-d tensors (no sync)."""
        alpha = self.log_alpha.exp().detach()
        x = self.policy_input(b.obs, b.delta)
        x_next = self.policy_input(b.next_obs, b.next_delta)

        # Targets: soft Bellman for the return; execution-risk recursion for the risk critic.
        with torch.no_grad():
            a_next, logp_next = self.policy.sample(x_next, generator)
            xa_next = torch.cat([x_next, a_next], dim=-1)
            soft_next = self.q_target(xa_next).min(0).values - alpha * logp_next
            y_q = b.rew + self.gamma * (1.0 - b.terminated) * soft_next
            if self.risk_target == "bootstrap":
                er_next = torch.sigmoid(self.er_target(xa_next)).mean(0)
                y_er = b.risk + (1.0 - b.risk) * (1.0 - b.terminated) * er_next
                er_weight = torch.ones_like(y_er)
            else:
                y_er, er_weight = b.risk_to_go, b.risk_to_go_valid

        # Twin Q critics.
        xa = torch.cat([x, b.act], dim=-1)
        q = self.q(xa)
        loss_q = (q - y_q).pow(2).mean(1).sum()

        # Risk critic (skipped for plain SAC: it has no risk term).
        if self.conditioned:
            er_logit = self.er(xa)  # (E, B); each member fits the same target
            bce = F.binary_cross_entropy_with_logits(er_logit, y_er.expand_as(er_logit), reduction="none")
            loss_er = (bce * er_weight).sum() / (er_weight.sum().clamp_min(1.0) * er_logit.shape[0])  # per member
            er_mean = torch.sigmoid(er_logit.detach()).mean()
        else:
            loss_er = er_mean = loss_q.new_zeros(())
        critics = [self.q_opt, self.er_opt] if self.conditioned else [self.q_opt]
        for opt in critics:
            opt.zero_grad(set_to_none=True)
        (loss_q + loss_er).backward()  # disjoint parameters: one backward pass gives each its own gradient
        for opt in critics:
            opt.step()

        # Policy: alpha log pi - min Q + the risk term, through frozen critics:
        # lambda_er ReLU(Q_er - Delta) (penalty), lambda(s, Delta) (Q_er - Delta) (lagrangian) or
        # lambda(Delta) (Q_er - Delta) (dual, its knots moved by the trainer's probes, not by this loss).
        for p in (*self.q.parameters(), *self.er.parameters()):
            p.requires_grad_(False)
        a_pi, logp = self.policy.sample(x, generator)
        xa_pi = torch.cat([x, a_pi], dim=-1)
        loss_pi = alpha * logp - self.q(xa_pi).min(0).values
        er_pi = lam = None
        if self.multiplier is not None:
            er_pi = self._pessimistic(torch.sigmoid(self.er(xa_pi)))
            lam = self.multiplier(x)
            loss_pi = loss_pi + lam.detach() * (er_pi - b.delta)
        elif self.dual is not None:
            er_pi = self._pessimistic(torch.sigmoid(self.er(xa_pi)))
            dual = self.dual(b.delta)
            loss_pi = loss_pi + dual * (er_pi - b.delta)
        elif self.conditioned and self.lambda_er > 0.0:
            er_pi = self._pessimistic(torch.sigmoid(self.er(xa_pi)))
            loss_pi = loss_pi + self.lambda_er * F.relu(er_pi - b.delta)
        loss_pi = loss_pi.mean()

        # Multipliers: dual ascent, up where the policy's risk exceeds its bound, down where it is slack. The
        # gradient runs through the sigmoid, which fades at both ends, so the slack majority of states cannot
        # wind the multiplier far below 0 (measured: an ascent on the logit instead drove it to 0 everywhere
        # within 80 epochs on OneObstacle, and the policy then ignored the bound). The price: a multiplier held
        # at its maximum for long is slow to come down. Policy, temperature and multipliers have disjoint
        # parameters: one backward pass gives each its own gradient, as three would.
        actors = [self.pi_opt, self.alpha_opt]
        loss_alpha = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        loss_actors = loss_pi + loss_alpha
        if lam is not None:
            loss_actors = loss_actors - (lam * (er_pi.detach() - b.delta)).mean()
            actors.append(self.lagrange_opt)
            lam_mean = lam.detach().mean()
        elif self.dual is not None:
            lam_mean = dual.mean()
        else:
            lam_mean = loss_q.new_tensor(self.lambda_er if self.conditioned else 0.0)
        for opt in actors:
            opt.zero_grad(set_to_none=True)
        loss_actors.backward()
        for opt in actors:
            opt.step()
        for p in (*self.q.parameters(), *self.er.parameters()):
            p.requires_grad_(True)
        with torch.no_grad():
            _polyak(self.q_target, self.q, self.tau)
            if self.conditioned:
                _polyak(self.er_target, self.er, self.tau)
        return {"loss_q": loss_q.detach(), "loss_er": loss_er.detach(), "loss_pi": loss_pi.detach(),
                "loss_alpha": loss_alpha.detach(), "alpha": alpha, "q_er_mean": er_mean, "lambda_mean": lam_mean}

    @torch.no_grad()
    def average_policy(self, rate: float) -> None:
        """Moves ``policy_avg`` toward the policy by ``rate`` in (0, 1] (1 copies it); nothing without one."""
        if self.policy_avg is not None:
            _polyak(self.policy_avg, self.policy, rate)

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        opts = {"pi": self.pi_opt, "q": self.q_opt, "er": self.er_opt, "alpha": self.alpha_opt}
        if self.multiplier is not None:
            opts["lagrange"] = self.lagrange_opt
        return opts
