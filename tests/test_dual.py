"""The multipliers over the bound (constraint = "dual"): interpolation, the clipped relative ascent, and the
trainer's probes from the start."""

import numpy as np
import pytest
import torch

from mjrisk.learn.config import ConfigError
from mjrisk.learn.dual import BinnedMultiplier
from mjrisk.learn.sac import RiskSAC
from mjrisk.learn.trainer import Trainer, evaluate_episode
from tests.test_sac import _fixed_risk_critic, _random_batch
from tests.test_trainer import rows, tiny


def multiplier(**changes):
    return BinnedMultiplier(0.05, 0.4, **{"bins": 8, "initial": 10.0, "maximum": 100.0, "lr": 1.0, **changes})


def test_lambda_is_piecewise_linear_over_the_knots_and_constant_outside():
    m = multiplier()
    with torch.no_grad():
        m.value.copy_(torch.arange(8.0))
    knots = m.knots
    assert torch.allclose(m(knots), torch.arange(8.0))
    mid = (knots[2] + knots[3]) / 2
    assert float(m(mid[None])) == pytest.approx(2.5, abs=1e-5)
    assert float(m(torch.tensor([0.0]))) == 0.0 and float(m(torch.tensor([0.9]))) == pytest.approx(7.0)
    w = m.weights(torch.rand(100) * 0.5)
    assert torch.allclose(w.sum(1), torch.ones(100)) and (w >= 0).all()


def test_an_excess_raises_its_knots_a_slack_lowers_them_as_fast():
    m = multiplier()
    m.ascend([0.1], [0.9])  # 8x its bound: clipped to a relative excess of 1
    up = m.value.clone()
    k = int(torch.argmin((m.knots - 0.1).abs()))
    assert float(up[k]) == pytest.approx(11.0)  # 0.1 is the knot itself: all of the step lands there
    assert torch.equal(torch.cat([up[:k], up[k + 1:]]), torch.full((7,), 10.0))
    m.ascend([0.1], [0.0])  # the largest slack: the same step down
    assert torch.allclose(m.value, torch.full((8,), 10.0))
    m.ascend([0.1], [0.15])  # half its bound over: half a step
    assert float(m.value[k]) == pytest.approx(10.5)
    m.ascend([0.125], [1.0])  # between knots: the step splits by the interpolation weights
    assert float(m.value[k]) == pytest.approx(11.0) and float(m.value[k + 1]) == pytest.approx(10.5)


def test_knots_stay_within_zero_and_the_maximum_and_aim_moves_the_fixed_point():
    m = multiplier(initial=1.0, maximum=3.0, lr=2.0)
    m.ascend([0.2], [0.0])
    assert float(m.value.min()) == 0.0
    for _ in range(5):
        m.ascend([0.2], [1.0])
    assert float(m.value.max()) == 3.0
    aimed = multiplier(aim=0.5)
    aimed.ascend([0.2], [0.2])  # exactly at the bound, but twice its aim: an excess
    plain = multiplier()
    plain.ascend([0.2], [0.2])
    assert float(aimed.value.max()) == pytest.approx(11.0) and torch.allclose(plain.value, torch.full((8,), 10.0))


@pytest.mark.parametrize("bad", [dict(bins=0), dict(initial=200.0), dict(lr=0.0), dict(aim=1.5), dict(aim=0.0)])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError):
        multiplier(**bad)
    with pytest.raises(ValueError, match="2 bounds but 1 risks"):
        multiplier().ascend([0.1, 0.2], [0.3])


def test_the_policy_sees_the_multiplier_of_its_bound():
    torch.manual_seed(0)
    agent = RiskSAC(4, 2, conditioned=True, hidden=(32, 32), constraint="dual", lambda_er=7.0)
    _fixed_risk_critic(agent, 0.3)
    stats = agent.update(_random_batch(), torch.Generator().manual_seed(0))
    assert float(stats["lambda_mean"]) == pytest.approx(7.0)
    assert {"dual.knots", "dual.value"} <= set(agent.state_dict())  # saved with the agent
    assert "lagrange" not in agent.optimizers()  # the knots take no optimiser


def test_config_checks_the_dual_settings():
    assert tiny(constraint="dual").dual_bins == 8
    for bad in (dict(dual_aim=0.0), dict(dual_lr=-1.0), dict(dual_bins=0), dict(lambda_er=200.0)):
        with pytest.raises(ConfigError):
            tiny(constraint="dual", **bad)


def test_trainer_probes_from_the_start_and_moves_the_knots(tmp_path):
    config = tiny(constraint="dual", dual_bins=3)
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    trainer.train()
    values = trainer.agent.dual.value
    assert not torch.allclose(values, torch.full((3,), config.lambda_er))
    # the probes are deterministic: the same seed gives the same knots and progress
    again = Trainer(config, tmp_path / "again", quiet=True)
    again.train()
    assert torch.equal(values, again.agent.dual.value) and rows(tmp_path / "run") == rows(tmp_path / "again")


def test_probes_run_from_the_fixed_start_with_the_training_noise_at_bounds_in_each_stratum(tmp_path, monkeypatch):
    import mjrisk.learn.trainer as trainer_module

    seen = []
    real = trainer_module.evaluate_episode

    def spy(agent, norm, env, delta, *, seed, start=None):
        out = real(agent, norm, env, delta, seed=seed, start=start)
        inner = env.unwrapped
        seen.append((delta, inner.random_start, inner.process_noise_std))
        return out

    monkeypatch.setattr(trainer_module, "evaluate_episode", spy)
    config = tiny(constraint="dual", dual_bins=4, process_noise_std=0.3, epochs=2)
    Trainer(config, tmp_path / "run", quiet=True).train()
    probes = [s for s in seen if s[2] == 0.3]  # the evaluation episodes run without process noise
    assert len(probes) == 2 * 4 and not any(random for _, random, _ in probes)
    width = (config.delta_high - config.delta_low) / 4
    for epoch in range(2):
        bounds = [d for d, *_ in probes[4 * epoch: 4 * epoch + 4]]
        assert [int((d - config.delta_low) // width) for d in bounds] == [0, 1, 2, 3]
    assert probes[0][0] != probes[4][0]  # drawn anew each epoch


def test_config_checks_the_probe_settings():
    assert tiny(constraint="dual").dual_probes == 1 and tiny(constraint="dual").dual_measure == "execution"
    swept = dict(constraint="dual", risk_model="swept", process_noise_std=0.5, risk_noise_std=0.5)
    assert tiny(**swept, dual_measure="first_touch", dual_probes=4).dual_probes == 4
    for bad, words in ((dict(dual_probes=0), "dual_probes"), (dict(dual_measure="median"), "dual_measure"),
                       (dict(dual_measure="first_touch", risk_model="state"), "risk_model = 'swept'"),
                       (dict(dual_measure="first_touch", process_noise_std=0.3), "are 0.3 and 0.5")):
        with pytest.raises(ConfigError, match=words):
            tiny(**{**swept, **bad})


def test_more_probes_a_bound_move_the_knots_by_their_mean_risk(tmp_path, monkeypatch):
    """dual_probes = 3: each stratum runs 3 probes at one bound, with their own noise, and the knots move by
    the excess of the mean of their measure (here the first-touch sum)."""
    import mjrisk.learn.trainer as trainer_module

    probes, ascents = [], []
    real = trainer_module.evaluate_episode

    def spy(agent, norm, env, delta, *, seed, start=None):
        out = real(agent, norm, env, delta, seed=seed, start=start)
        if env.unwrapped.process_noise_std > 0:  # a probe, not an evaluation episode
            probes.append((delta, seed, out["eval_first_touch"]))
        return out

    monkeypatch.setattr(trainer_module, "evaluate_episode", spy)
    monkeypatch.setattr(BinnedMultiplier, "ascend", lambda self, d, r: ascents.append((list(d), list(r))))
    config = tiny(constraint="dual", dual_bins=2, dual_probes=3, risk_model="swept",
                  process_noise_std=0.5, risk_noise_std=0.5, dual_measure="first_touch", epochs=2)
    Trainer(config, tmp_path / "run", quiet=True).train()
    assert len(probes) == 2 * 2 * 3 and len(ascents) == 2
    for epoch, (bounds, risks) in enumerate(ascents):
        for j, (bound, risk) in enumerate(zip(bounds, risks)):
            group = probes[6 * epoch + 3 * j: 6 * epoch + 3 * j + 3]
            assert {d for d, _, _ in group} == {bound} and len({s for _, s, _ in group}) == 3
            assert risk == pytest.approx(sum(r for *_, r in group) / 3)


class _ScriptedEnv:
    """Steps whose risks and touches are given (evaluate_episode's view of an environment)."""

    def __init__(self, risks, touches):
        self.script = list(zip(risks, touches))

    def reset(self, seed=None, options=None):
        self.t = 0
        return np.zeros(5, dtype=np.float32), {}

    def step(self, action):
        risk, touch = self.script[self.t]
        self.t += 1
        done = self.t == len(self.script)
        info = {"risk": risk, "collision": touch, "is_success": done, "execution_risk": 0.5, "path_length": 1.0}
        return np.zeros(5, dtype=np.float32), -1.0, done, False, info


def test_the_first_touch_measure_sums_the_risks_up_to_and_including_the_first_touch(tmp_path):
    trainer = Trainer(tiny(), tmp_path / "run", quiet=True)
    env = _ScriptedEnv([0.1, 0.2, 0.3, 0.4], [False, True, False, True])
    out = evaluate_episode(trainer.agent, trainer.norm, env, 0.2, seed=0)
    assert out["eval_first_touch"] == pytest.approx(0.1 + 0.2) and out["eval_risk"] == 0.5
    assert out["eval_touched"] == 1.0
    clear = evaluate_episode(trainer.agent, trainer.norm, _ScriptedEnv([0.1, 0.2], [False, False]), 0.2, seed=0)
    assert clear["eval_first_touch"] == pytest.approx(0.3) and clear["eval_touched"] == 0.0


def test_a_dual_run_resumes_exactly(tmp_path):
    config = tiny(constraint="dual", process_noise_std=0.3, dual_bins=3)
    full = Trainer(config, tmp_path / "full", quiet=True).train()
    part = Trainer(config, tmp_path / "part", quiet=True).train(stop_after=3)
    resumed = Trainer(config, part, resume=True, quiet=True)
    resumed.train()
    assert rows(part) == rows(full)




def test_the_exported_policy_is_the_running_average_of_the_epochs_weights(tmp_path):
    """policy_average = N: the exported weights are the running mean of every epoch's policy for the first N
    epochs; without it, the last epoch's."""
    config = tiny(policy_average=10)
    trainer = Trainer(config, tmp_path / "avg", quiet=True)
    snapshots = []
    for epoch in range(1, config.epochs + 1):
        trainer.train(stop_after=epoch)
        snapshots.append({k: v.clone() for k, v in trainer.agent.policy.state_dict().items()})
    exported = torch.load(tmp_path / "avg" / "policy.pt", weights_only=True)["state_dict"]
    for key, value in exported.items():
        mean = torch.stack([s[key] for s in snapshots]).mean(0)
        assert torch.allclose(value, mean, atol=1e-6), key
        assert not torch.allclose(value, snapshots[-1][key])
    plain = Trainer(tiny(), tmp_path / "plain", quiet=True)
    plain.train()
    exported = torch.load(tmp_path / "plain" / "policy.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(v, plain.agent.policy.state_dict()[k]) for k, v in exported.items())


def test_critic_risk_of_an_averaging_run_scores_the_exported_policy(tmp_path):
    from mjrisk.experiments.evaluation import critic_risk
    from mjrisk.plan.planner import Planner

    trainer = Trainer(tiny(policy_average=10), tmp_path / "run", quiet=True)
    trainer.train()
    planner = Planner.load(tmp_path / "run")
    obs, _ = planner._planning_env().reset(seed=0)
    x = planner.network_input(obs[None].repeat(2, 0), [0.1, 0.3])
    with torch.no_grad():
        exported = trainer.agent.risk(x, trainer.agent.policy_avg.act(x)).double().tolist()
        live = trainer.agent.risk(x, trainer.agent.policy.act(x)).double().tolist()
    assert critic_risk(tmp_path / "run", [0.1, 0.3]) == pytest.approx(exported, abs=1e-6) and exported != live


def test_an_averaging_run_resumes_exactly(tmp_path):
    config = tiny(policy_average=2, constraint="dual", dual_bins=2)
    Trainer(config, tmp_path / "full", quiet=True).train()
    part = Trainer(config, tmp_path / "part", quiet=True).train(stop_after=3)
    Trainer(config, part, resume=True, quiet=True).train()
    a = torch.load(tmp_path / "full" / "policy.pt", weights_only=True)["state_dict"]
    b = torch.load(part / "policy.pt", weights_only=True)["state_dict"]
    assert rows(part) == rows(tmp_path / "full") and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("name, vehicle, delta_low, floor", [
    ("OneObstacle-Point-dual", "point", 0.05, 0.8),  # measured 0.84 to 0.92 Delta
    ("TwoRooms-Dubins-dual", "dubins", 0.0, 0.75),  # the car's, trained on bounds from 0
])
def test_the_shipped_dual_policies_keep_the_state_bound_without_certification(name, vehicle, delta_low, floor):
    """Their raw plans from the fixed start stay within Delta at every bound 0.05 ... 0.40, using most of it."""
    from mjrisk.plan.planner import Planner

    planner = Planner.pretrained(name)
    assert planner.meta["constraint"] == "dual" and planner.delta_range == (delta_low, 0.4)
    assert planner.vehicle == vehicle
    for delta in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4):
        plan = planner.plan(delta=delta, certify=None)
        assert plan.success and floor * delta < plan.risk <= delta, (delta, plan.risk)


@pytest.mark.parametrize("name", ["OneObstacle-Point-swept-dual", "TwoRooms-Dubins-swept-dual-warm"])
def test_the_shipped_swept_dual_policies_keep_closed_loop_bounds(name):
    """Trained on the swept risk from bounds of 0 up (the car's from the state dual policy's networks): executed
    in closed loop under its risk noise, the raw policy stays within Delta + 2 se at every bound of its range
    (0.66 Delta and 0.876 Delta on average in the bounds studies), and a closed-loop certificate exists at the
    lowest bound asked of it, 0.05."""
    import numpy as np

    from mjrisk.plan.closed_loop import closed_loop_risk
    from mjrisk.plan.planner import Planner

    planner = Planner.pretrained(name)
    assert planner.meta["risk_model"] == "swept" and planner.delta_range == (0.0, 0.4)
    env = planner._planning_env()
    for delta in (0.05, 0.1, 0.2, 0.3, 0.4):
        out = closed_loop_risk(env.maze, planner.controller(delta), start=env.maze.start, goal=env.maze.goal,
                               goal_radius=env.goal_radius, sigma=planner.meta["risk_noise_std"],
                               radius=env.scene.radius, vehicle=planner.vehicle, rollouts=500,
                               rng=np.random.default_rng(7))
        assert out["risk_closed_loop"] <= delta + 2 * out["risk_closed_loop_se"], (delta, out)
    plan = planner.plan(delta=0.05, certify="closed_loop")
    assert plan.certified and plan.risk_upper <= 0.05 and plan.success


def test_the_shipped_car_dual_policy_has_a_closed_loop_certificate_at_the_lowest_bound():
    """At input 0 it touched a wall in 0.036 of 16,000 closed-loop executions (bounds study: 0.033 to 0.043 over
    the config's 3 seeds, against 0.042 to 0.049 with the multipliers' cap at 100): under 0.05 by enough for
    16,000 executions to show it, which 500 cannot."""
    from mjrisk.plan.planner import Planner

    planner = Planner.pretrained("TwoRooms-Dubins-dual")
    plan = planner.plan(delta=0.05, certify="closed_loop")
    assert plan.certified and plan.risk_upper <= 0.05 and plan.success
    assert plan.conditioned_delta < 0.05 and max(t.rollouts for t in plan.trials) > 500  # retested, as it must be
