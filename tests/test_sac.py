import math

import pytest
import torch
from torch import distributions as D

from mjrisk.learn.buffer import ReplayBuffer
from mjrisk.learn.sac import Batch, EnsembleLinear, Policy, RiskSAC


def test_ensemble_linear_equals_separate_linears():
    layer = EnsembleLinear(2, 5, 3)
    x = torch.randn(2, 7, 5)
    for e in range(2):
        assert torch.allclose(layer(x)[e], x[e] @ layer.weight[e] + layer.bias[e], atol=1e-6)


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    pi = Policy(3, 2, (16, 16))
    x = torch.randn(64, 3)
    g = torch.Generator().manual_seed(1)
    a, logp = pi.sample(x, g)
    mean, log_std = pi(x)
    dist = D.TransformedDistribution(D.Independent(D.Normal(mean, log_std.exp()), 1), [D.TanhTransform()])
    assert torch.allclose(logp, dist.log_prob(a.clamp(-1 + 1e-6, 1 - 1e-6)), atol=2e-3)
    assert a.abs().max() <= 1.0
    assert torch.equal(pi.act(x), torch.tanh(mean))


def _chain_buffer(risks, act_dim=1, mc=False):
    """States 0..K on a chain; any action moves t -> t+1; r_b(s_{t+1}) = risks[t]; the last step terminates."""
    k = len(risks)
    buf = ReplayBuffer(4096, 1, act_dim)
    to_go = [0.0] * k
    acc = 0.0
    for t in reversed(range(k)):
        acc = risks[t] + (1 - risks[t]) * acc
        to_go[t] = acc
    for _ in range(40):
        for t in range(k):
            a = torch.rand(act_dim) * 2 - 1
            obs, nxt = [t / k * 2 - 1], [(t + 1) / k * 2 - 1]
            row = [*obs, *a.tolist(), -1.0, *nxt, float(t == k - 1), 0.5, 0.5, risks[t], to_go[t], 1.0 if mc else 0.0]
            buf.add(torch.tensor(row))
    return buf, to_go


def _fit_on_chain(mc=False, **agent_kwargs):
    """A risk critic trained 800 updates on the chain of ``_chain_buffer``: (agent, the chain's policy inputs at
    Delta 0.5, the exact risk-to-go of each state)."""
    torch.manual_seed(0)
    risks = [0.05, 0.0, 0.2, 0.1, 0.3]
    buf, to_go = _chain_buffer(risks, mc=mc)
    agent = RiskSAC(1, 1, conditioned=True, hidden=(32, 32), lambda_er=0.0, risk_lr=3e-3,
                    tau=0.05, **agent_kwargs)  # a fast target: the tests check what the recursion converges to
    g = torch.Generator().manual_seed(0)
    for _ in range(800):
        agent.update(buf.sample(64, g), g)
    x = agent.policy_input(torch.tensor([[t / len(risks) * 2 - 1] for t in range(len(risks))]),
                           torch.full((len(risks),), 0.5))
    return agent, x, to_go


@pytest.mark.parametrize("risk_target", ["bootstrap", "mc"])
def test_risk_critic_learns_the_exact_execution_risk(risk_target):
    """On a deterministic chain the execution risk from each state is known exactly: 1 - prod(1 - r_b)."""
    agent, x, to_go = _fit_on_chain(risk_target=risk_target, mc=risk_target == "mc")
    with torch.no_grad():
        for a in (-0.7, 0.0, 0.9):
            q_er = agent.risk(x, torch.full((len(to_go), 1), a))
            assert q_er.tolist() == pytest.approx(to_go, abs=0.03)  # tolerance: 0.03 absolute


def _random_batch(n=64, obs_dim=4, act_dim=2):
    g = torch.Generator().manual_seed(0)
    r = lambda *s: torch.rand(*s, generator=g)  # noqa: E731
    return Batch(obs=r(n, obs_dim) * 2 - 1, act=r(n, act_dim) * 2 - 1, rew=-r(n) * 5, next_obs=r(n, obs_dim) * 2 - 1,
                 terminated=(r(n) < 0.1).float(), delta=r(n) * 0.4, next_delta=r(n) * 0.4, risk=r(n) * 0.3,
                 risk_to_go=r(n), risk_to_go_valid=torch.ones(n))


@pytest.mark.parametrize("conditioned", [True, False])
def test_update_changes_every_trained_network_and_returns_finite_stats(conditioned):
    torch.manual_seed(0)
    agent = RiskSAC(4, 2, conditioned=conditioned, hidden=(32, 32))
    before = {k: v.clone() for k, v in agent.state_dict().items()}
    stats = agent.update(_random_batch(), torch.Generator().manual_seed(0))
    assert all(math.isfinite(float(v)) for v in stats.values())
    changed = {k for k, v in agent.state_dict().items() if not torch.equal(v, before[k])}
    assert any(k.startswith("policy.") for k in changed) and any(k.startswith("q.") for k in changed)
    assert any(k.startswith("q_target.") for k in changed) and "log_alpha" in changed
    assert any(k.startswith("er.") for k in changed) == conditioned
    if not conditioned:
        assert float(stats["loss_er"]) == 0.0


def test_risk_penalty_pushes_the_policy_toward_safe_actions():
    """With the risk critic saying 'action > 0 is risky', lambda_er moves the policy's mean below 0."""
    torch.manual_seed(0)
    agent = RiskSAC(1, 1, conditioned=True, hidden=(32, 32), lambda_er=50.0)
    with torch.no_grad():  # Q_er(s, a) = sigmoid(20 a): risky for a > 0
        for p in agent.er.parameters():
            p.zero_()
        agent.er[0].weight[:, 2] = 1.0  # input: (obs, delta, a) -> a
        agent.er[2].weight.fill_(1.0 / 32)
        agent.er[4].weight.fill_(20.0)
    for group in agent.er_opt.param_groups:
        group["lr"] = 0.0  # keep this risk critic fixed
    g = torch.Generator().manual_seed(0)
    batch = _random_batch(obs_dim=1, act_dim=1)._replace(delta=torch.full((64,), 0.05))
    for _ in range(300):
        agent.update(batch, g)
    x = agent.policy_input(batch.obs, batch.delta)
    assert agent.policy.act(x).mean() < -0.2


def _fixed_risk_critic(agent, risk: float):
    """Make the risk critic output ``risk`` everywhere and stop it learning."""
    with torch.no_grad():
        for p in agent.er.parameters():
            p.zero_()
        agent.er[-1].bias.fill_(math.log(risk / (1.0 - risk)))
    for group in agent.er_opt.param_groups:
        group["lr"] = 0.0


@pytest.mark.parametrize(("risk", "direction"), [(0.6, 1), (0.01, -1)])
def test_lagrange_multiplier_rises_while_violated_and_falls_while_slack(risk, direction):
    torch.manual_seed(0)
    agent = RiskSAC(4, 2, conditioned=True, hidden=(32, 32), constraint="lagrangian", lambda_er=10.0,
                    lagrange_max=100.0, lagrange_lr=3e-3)
    _fixed_risk_critic(agent, risk)
    batch, g = _random_batch(), torch.Generator().manual_seed(0)  # bounds in [0, 0.4]
    first = float(agent.update(batch, g)["lambda_mean"])
    assert first == pytest.approx(10.0, rel=1e-4)  # it starts at lambda_er
    for _ in range(20):
        last = float(agent.update(batch, g)["lambda_mean"])
    assert direction * (last - first) > 5.0 and 0.0 < last < 100.0
    if direction > 0:  # raised, it comes back down once the bound is slack
        _fixed_risk_critic(agent, 0.01)
        for _ in range(40):
            back = float(agent.update(batch, g)["lambda_mean"])
        assert back < last - 5.0
    assert "lagrange" in agent.optimizers() and any(k.startswith("multiplier.") for k in agent.state_dict())


def test_lagrangian_needs_an_initial_multiplier_below_its_maximum():
    with pytest.raises(ValueError, match="lagrange_max"):
        RiskSAC(4, 2, conditioned=True, constraint="lagrangian", lambda_er=100.0, lagrange_max=100.0)
    with pytest.raises(ValueError, match="constraint"):
        RiskSAC(4, 2, conditioned=True, constraint="hard")


def test_risk_ensemble_members_learn_the_chain_risk_and_the_policy_sees_mean_plus_k_std():
    agent, x, to_go = _fit_on_chain(risk_ensemble=3, risk_pessimism=2.0)
    with torch.no_grad():
        a = torch.zeros(len(to_go), 1)
        members = torch.sigmoid(agent.er(torch.cat([x, a], dim=-1)))  # (3, 5)
        assert members.shape == (3, len(to_go))
        for m in members:
            assert m.tolist() == pytest.approx(to_go, abs=0.04)
        expected = (members.mean(0) + 2.0 * members.std(0, correction=0)).clamp(max=1.0)
        assert torch.allclose(agent.risk(x, a), expected)
        assert bool((agent.risk(x, a) >= members.mean(0)).all())
    assert not torch.equal(agent.er[0].weight[0], agent.er[0].weight[1])  # independent initialisations


def test_one_risk_critic_keeps_the_paper_layout_and_refuses_bad_ensembles():
    keys = set(RiskSAC(4, 2, conditioned=True, hidden=(8, 8)).er.state_dict())
    assert keys == {"0.weight", "0.bias", "2.weight", "2.bias", "4.weight", "4.bias"}  # an nn.Sequential MLP
    for bad in ({"risk_ensemble": 0}, {"risk_ensemble": 2.0}, {"risk_pessimism": -1.0},
                {"risk_pessimism": math.inf}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            RiskSAC(4, 2, conditioned=True, hidden=(8, 8), **bad)
