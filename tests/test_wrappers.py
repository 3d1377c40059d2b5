import gymnasium as gym
import numpy as np
import pytest

from mjrisk.envs.wrappers import RiskBound
from mjrisk.risk.state import execution_risk


def _env(**kwargs):
    return RiskBound(gym.make("mjrisk/OneObstacle-Point-v0"), **kwargs)


def test_bound_is_appended_and_drawn_in_range():
    env = _env(low=0.1, high=0.3)
    assert env.observation_space.shape == (5,)
    deltas = []
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        assert obs[-1] == pytest.approx(info["risk_bound"])
        deltas.append(info["risk_bound"])
    assert min(deltas) >= 0.1 and max(deltas) <= 0.3 and np.std(deltas) > 0.04
    assert env.reset(seed=5)[1]["risk_bound"] == env.reset(seed=5)[1]["risk_bound"]


def test_fixed_bound_through_options():
    env = _env()
    obs, info = env.reset(seed=0, options={"risk_bound": 0.25})
    assert obs[-1] == pytest.approx(0.25) and info["risk_bound"] == 0.25
    obs, _ = env.reset(seed=0, options={"risk_bound": 0.1, "start": (3.0, 3.0)})
    assert obs[:2] == pytest.approx([3.0, 3.0]) and obs[-1] == pytest.approx(0.1)


@pytest.mark.parametrize("bad", [float("nan"), -0.1, 1.5, "high"])
def test_bad_bound_is_refused(bad):
    with pytest.raises(ValueError, match="risk_bound"):
        _env().reset(options={"risk_bound": bad})


@pytest.mark.parametrize("kwargs", [{"low": -0.1}, {"high": 1.2}, {"low": 0.5, "high": 0.2},
                                    {"budget": "sometimes"}, {"low": float("nan")}])
def test_bad_wrapper_arguments_are_refused(kwargs):
    with pytest.raises(ValueError):
        _env(**kwargs)


def _walk_into_the_obstacle(env):
    env.reset(seed=0, options={"risk_bound": 0.3, "start": (3.0, 5.5)})
    risks, infos, observed = [], [], []
    for _ in range(3):
        obs, _, _, _, info = env.step(np.array([0.6, 0.0]))
        risks.append(info["risk"])
        infos.append(info)
        observed.append(obs[-1])
    return risks, infos, observed


def test_execution_risk_is_the_running_product():
    risks, infos, observed = _walk_into_the_obstacle(_env())
    for t in range(3):
        assert infos[t]["execution_risk"] == pytest.approx(execution_risk(risks[:t + 1]))
    assert observed == pytest.approx([0.3] * 3)  # fixed budget: the observation keeps Delta
    assert infos[-1]["execution_risk"] > 0.05


def test_remaining_budget_recursion():
    risks, infos, observed = _walk_into_the_obstacle(_env(budget="remaining"))
    d = 0.3
    for t in range(3):
        d = max(0.0, (d - risks[t]) / (1 - risks[t]))
        assert observed[t] == pytest.approx(d, abs=1e-6)
        assert infos[t]["remaining_budget"] == pytest.approx(d)
    # The identity behind it: staying within the remaining budget keeps the whole path within Delta.
    r = np.array(risks[:1])
    remaining = (0.3 - r[0]) / (1 - r[0])
    assert 1 - (1 - r[0]) * (1 - remaining) == pytest.approx(0.3)


def test_works_with_vector_envs():
    envs = gym.vector.SyncVectorEnv([lambda: _env() for _ in range(2)])
    obs, info = envs.reset(seed=0)
    assert obs.shape == (2, 5) and info["risk_bound"].shape == (2,)


def test_remaining_budget_on_floats_and_arrays():
    from mjrisk.envs.wrappers import remaining_budget

    assert remaining_budget(0.3, 0.1) == pytest.approx(0.2 / 0.9)
    assert remaining_budget(0.1, 0.3) == 0.0 and remaining_budget(0.3, 1.0) == 0.0
    out = remaining_budget(np.array([0.3, 0.1, 0.3]), np.array([0.1, 0.3, 1.0]))
    assert out == pytest.approx([0.2 / 0.9, 0.0, 0.0])
