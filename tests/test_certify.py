"""Certified planning (mjrisk.plan.certify, Planner.plan(certify=...)), the fair distance (mjrisk.plan.paths), the swept
disc (mjrisk.risk.swept) and the refusal of policy files that name foreign environments (mjrisk.learn.checkpoints)."""

import json
import math
import sys
import warnings

import numpy as np
import pytest

import mjrisk
from mjrisk.learn.checkpoints import POLICY_FORMAT, CheckpointError, atomic_save, safe_load
from mjrisk.plan.certify import (
    CERTIFIED,
    NOT_CERTIFIED,
    UNCERTIFIED,
    Trial,
    clopper_pearson_lower,
    clopper_pearson_upper,
    decided_count,
    retest_stage,
    rollout_stages,
    search_conditioning,
    search_tries,
)
from mjrisk.plan.paths import distance_to_goal, distances_to_goal, goal_entry
from mjrisk.plan.planner import PRETRAINED_DIR, Planner
from mjrisk.risk.swept import SweptRisk, segments_touch_walls
from mjrisk.sim.maze import Maze, get_maze


# ---------------------------------------------------------------------- Clopper-Pearson
def test_clopper_pearson_upper_bound_by_hand():
    # k = 0: the bound solves (1 - p)^n = alpha.
    assert clopper_pearson_upper(0, 100, 0.05) == pytest.approx(1.0 - 0.05 ** (1 / 100), rel=1e-9)
    # k = n - 1: P(X >= n - 1 | p) ... the bound solves the binomial tail P(X <= k) = alpha.
    n, k = 20, 3
    p = clopper_pearson_upper(k, n, 0.05)
    tail = sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))
    assert tail == pytest.approx(0.05, abs=1e-9)
    assert clopper_pearson_upper(5, 5) == 1.0
    assert clopper_pearson_upper(10, 500) > 10 / 500


@pytest.mark.parametrize("bad", [(-1, 10), (11, 10), (0, 0), (1, 10.0)])
def test_clopper_pearson_refuses_bad_counts(bad):
    with pytest.raises(ValueError, match="touches"):
        clopper_pearson_upper(*bad)


# ---------------------------------------------------------------------- the search
def _fake(risk_of):
    calls = []

    def evaluate(d):
        calls.append(d)
        r = risk_of(d)
        return f"plan@{d:.4f}", Trial(d, r, r, True)

    return evaluate, calls


def test_search_keeps_delta_when_its_plan_passes():
    evaluate, calls = _fake(lambda d: 0.5 * d)
    found = search_conditioning(evaluate, 0.2)
    assert found.certified and calls == [0.2] and found.trial.conditioned_delta == 0.2


def test_search_bisects_to_the_largest_passing_bound():
    evaluate, calls = _fake(lambda d: 2.0 * d)  # passes against 0.2 for d <= 0.1
    found = search_conditioning(evaluate, 0.2, max_evals=8)
    assert found.certified and len(calls) == 8 and calls[:2] == [0.2, 0.0]
    assert found.trial.risk <= 0.2
    assert 0.1 - 0.2 / 2**6 <= found.trial.conditioned_delta <= 0.1
    assert found.candidate == f"plan@{found.trial.conditioned_delta:.4f}" and found.monotone


def test_bisection_stops_at_its_resolution():
    evaluate, calls = _fake(lambda d: 2.0 * d)  # passes against 0.2 for d <= 0.1
    found = search_conditioning(evaluate, 0.2, max_evals=8, resolution=0.2 / 16)
    # brackets 0.2, 0.1, 0.05, 0.025, then 0.0125: stop
    assert calls == pytest.approx([0.2, 0.0, 0.1, 0.15, 0.125, 0.1125])
    assert found.trial.conditioned_delta == 0.1
    evaluate, calls = _fake(lambda d: 2.0 * d)
    assert len(search_conditioning(evaluate, 0.2, max_evals=4, resolution=0.2 / 16).trials) == 4  # tries first
    for bad in (-0.1, "0.01", True):
        with pytest.raises(ValueError, match="resolution"):
            search_conditioning(_fake(lambda d: d)[0], 0.2, resolution=bad)


def test_search_reports_no_certified_plan_when_zero_fails():
    evaluate, calls = _fake(lambda d: 0.3 + d)
    found = search_conditioning(evaluate, 0.2)
    assert not found.certified and found.candidate is None and calls == [0.2, 0.0]


def test_search_keeps_the_best_pass_when_risk_is_not_monotone():
    risks = {0.2: 0.5, 0.0: 0.05, 0.1: 0.01, 0.15: 0.3, 0.125: 0.02}
    evaluate, _ = _fake(lambda d: risks.get(round(d, 4), 0.9))
    found = search_conditioning(evaluate, 0.2, max_evals=5)
    assert found.trial.conditioned_delta == 0.125 and not found.monotone


def test_search_looks_above_delta_when_its_plan_leaves_slack():
    evaluate, calls = _fake(lambda d: 0.4 * d)  # passes against 0.2 for d <= 0.5
    found = search_conditioning(evaluate, 0.2, ceiling=0.8, max_evals=8)
    # doubling until a try fails, then where the line through the bracket's tested risks crosses 0.2 (0.5,
    # exact for a linear risk), then the bracket's first quarter: 4 tries above delta (half the budget)
    assert calls == pytest.approx([0.2, 0.4, 0.8, 0.5, 0.575])
    assert found.trial.conditioned_delta == pytest.approx(0.5) and found.trial.risk <= 0.2


def test_search_above_delta_narrows_within_the_middle_half_of_its_bracket():
    risks = {0.2: 0.1, 0.4: 0.9}  # the line says 0.225, under the bracket's first quarter: 0.25 is tried
    evaluate, calls = _fake(lambda d: risks.get(round(d, 4), 0.19))
    found = search_conditioning(evaluate, 0.2, ceiling=1.0, max_evals=6)
    assert calls == pytest.approx([0.2, 0.4, 0.25, 0.2875])
    assert found.trial.conditioned_delta == pytest.approx(0.2875)
    assert search_conditioning(_fake(lambda d: 0.5 * d)[0], 0.2, ceiling=1.0, max_above=0).trials[-1] \
        .conditioned_delta == 0.2  # max_above=0: nothing above delta
    with pytest.raises(ValueError, match="max_above"):
        search_conditioning(evaluate, 0.2, max_above=-1)


def test_search_stops_at_a_ceiling_that_passes():
    evaluate, calls = _fake(lambda d: 0.1 * d)
    found = search_conditioning(evaluate, 0.2, ceiling=0.5)
    assert calls == [0.2, 0.4, 0.5] and found.trial.conditioned_delta == 0.5


def test_search_returns_the_preferred_pass():
    evaluate, calls = _fake(lambda d: 0.25 * d)
    length = {"plan@0.2000": 1.0, "plan@0.4000": 3.0, "plan@0.8000": 2.0}  # higher bounds' plans are longer
    found = search_conditioning(evaluate, 0.2, ceiling=0.8, prefer=length.__getitem__)
    assert calls == [0.2, 0.4, 0.8] and found.candidate == "plan@0.2000"
    assert search_conditioning(evaluate, 0.2, ceiling=0.8).candidate == "plan@0.8000"  # default: the largest


def test_search_refuses_a_ceiling_below_delta():
    with pytest.raises(ValueError, match="ceiling"):
        search_conditioning(_fake(lambda d: d)[0], 0.2, ceiling=0.1)


def test_a_plan_that_misses_the_goal_never_passes():
    assert not Trial(0.1, 0.0, 0.0, False).passes(0.2)
    with pytest.raises(ValueError, match="max_evals"):
        search_conditioning(_fake(lambda d: d)[0], 0.2, max_evals=1)


# ---------------------------------------------------------------------- certified plans
@pytest.fixture(scope="module")
def planner():
    return Planner.pretrained("OneObstacle-Point")


def _replayed(env_id, actions):
    """A plan's actions executed open loop in a fresh environment: its positions and exact execution risk."""
    import gymnasium as gym

    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    positions, risks = [env.position], []
    for a in actions:
        _, _, terminated, _, info = env.step(a)
        positions.append(env.position)
        risks.append(info["risk"])
    return np.array(positions), 1.0 - np.prod(1.0 - np.array(risks)), terminated


@pytest.mark.parametrize("delta", [0.05, 0.1, 0.2])
def test_state_certified_plans_keep_their_bound_or_say_none_does(planner, delta):
    plan = planner.plan(delta=delta)
    raw = planner.plan(delta=delta, certify=None)
    assert raw.status == UNCERTIFIED and not raw.certified
    assert plan.measure == "state" and plan.status in (CERTIFIED, NOT_CERTIFIED)
    if plan.certified:
        assert plan.success and plan.state_risk <= delta and plan.risk == pytest.approx(plan.state_risk)
        assert 0.0 <= plan.conditioned_delta <= 1.0  # above delta where the plan for delta left slack
        positions, risk, reached = _replayed(planner.env_id, plan.actions)  # checked apart from the planner
        assert reached and risk <= delta and np.allclose(positions, plan.positions)
        if raw.state_risk <= delta and raw.success:  # the raw plan passes: nothing longer is returned
            assert plan.distance <= raw.distance
    else:  # every try failed, and the raw plan is returned marked as such
        assert all(not t.passes(delta) for t in plan.trials)
        assert np.array_equal(plan.positions, raw.positions)


@pytest.fixture(scope="module")
def swept():
    """The shipped swept policy: its raw plans keep low risks, slack that a search above delta can use."""
    return Planner.pretrained("OneObstacle-Point-swept")


def test_the_search_ceiling_defaults_to_the_whole_input_range(swept):
    assert swept._ceiling(0.2, None) == 1.0 and swept._ceiling(0.2, 0.9) == 0.9 and swept._ceiling(0.2, 0.0) == 0.2
    plain = Planner.pretrained("OneObstacle-Point")
    plain.conditioned = False  # a plain SAC policy ignores its bound: nothing above delta to search
    assert plain._ceiling(0.2, None) == 0.2
    for bad in (-0.1, 1.5, "0.3", True):
        with pytest.raises(ValueError, match="ceiling"):
            swept.plan(delta=0.2, ceiling=bad)


@pytest.mark.parametrize("delta", [0.1, 0.2, 0.3])
def test_a_plan_conditioned_above_delta_keeps_delta_and_is_no_longer(swept, delta):
    plan = swept.plan(delta=delta, samples=0)
    within = swept.plan(delta=delta, samples=0, ceiling=0.0)
    assert plan.certified and within.certified and within.conditioned_delta <= delta
    assert plan.state_risk <= delta and plan.distance <= within.distance
    positions, risk, reached = _replayed(swept.env_id, plan.actions)
    assert reached and risk <= delta and np.allclose(positions, plan.positions)
    # Measured on this policy: its raw plans stay near half their input, so the search goes above delta
    assert plan.conditioned_delta > delta and plan.distance < within.distance


def test_a_closed_loop_plan_conditioned_above_delta_passes_its_test(swept):
    plan = swept.plan(delta=0.2, certify="closed_loop", rollouts=200, max_evals=4, max_rollouts=200)
    assert plan.certified and plan.risk_upper <= 0.2 and plan.conditioned_delta > 0.2  # measured: 0.4
    chosen = next(t for t in plan.trials if t.conditioned_delta == plan.conditioned_delta)
    assert chosen.passes(0.2) and chosen.risk == plan.risk
    assert len(plan.trials) <= 1 + 4 // 2  # half the tries, at most, above delta
    state = swept.plan(delta=0.2, samples=0)  # the state certificate looks above delta in its batch instead
    assert state.conditioned_delta > 0.2 and state.sampled and not any(t.conditioned_delta > 0.2
                                                                       for t in state.trials)


def test_sampled_plans_certify_a_bound_that_the_policys_mean_cannot_keep(planner):
    # Measured: the mean's most careful plan (Delta' = 0) has exact risk 0.052 > 0.05; samples of the policy's
    # own distribution find plans within 0.05 (and 0.02), and none within 0.01.
    mean_only = planner.plan(delta=0.05, samples=0)
    assert mean_only.status == NOT_CERTIFIED and not mean_only.sampled
    assert min(t.risk for t in mean_only.trials) > 0.05
    plan = planner.plan(delta=0.05)
    assert plan.certified and plan.sampled and plan.state_risk <= 0.05
    assert np.array_equal(plan.actions, planner.plan(delta=0.05).actions)  # seeded: the same plan
    assert planner.plan(delta=0.02).certified
    assert planner.plan(delta=0.01).status == NOT_CERTIFIED


def test_more_batches_are_drawn_only_where_no_plan_passed():
    # Found by search (seeded maps): one batch of 128 samples holds no plan within 0.05 here, the second does.
    general = Planner.pretrained("RandomMaze-Point")
    ascii_map = "...##.....|..........|..........|........##|........##|........##|..........|###.......|" \
                "###.......|###....###"
    maze = Maze.from_ascii(ascii_map.replace("|", "\n"), start=(7.595989623256776, 9.125715453019913),
                           goal=(1.328269389709603, 5.406936483516427))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a drawn map's own start and goal near walls
        one = general.plan(maze=maze, delta=0.05, sample_batches=1)
        more = general.plan(maze=maze, delta=0.05)
    assert one.status == NOT_CERTIFIED and not one.sampled
    assert more.certified and more.sampled and more.state_risk <= 0.05 and more.success
    # An easy bound is found in the first batch: more batches change nothing there.
    easy = general.plan(maze=maze, delta=0.3, sample_batches=1)
    assert easy.certified and np.array_equal(easy.actions, general.plan(maze=maze, delta=0.3).actions)
    for bad in (0, 65, 2.0, True):
        with pytest.raises(ValueError, match="sample_batches"):
            general.plan(maze=maze, delta=0.2, sample_batches=bad)


def test_a_sampled_plan_is_executed_by_tracking_its_path(planner):
    from mjrisk.plan.closed_loop import simulate

    plan = planner.plan(delta=0.2)
    assert plan.sampled
    env = planner._planning_env()
    executor = planner.executor(plan)
    assert (executor.kind, executor.vehicle) == ("tracker", "point") and "waypoints" in executor.description
    out = simulate(env.maze, executor, start=plan.positions[0], goal=plan.goal,
                   goal_radius=plan.goal_radius, sigma=0.0, rollouts=3, max_steps=len(plan.actions))
    assert out.reached.all() and np.allclose(out.positions[0, :len(plan.positions)], plan.positions)
    mean = planner.plan(delta=0.2, certify=None)  # the raw plan: the policy's mean
    policy = planner.executor(mean)
    assert policy.kind == "policy" and f"{mean.conditioned_delta:.4g}" in policy.description


def test_the_car_tracker_follows_a_path_the_car_can_drive():
    from mjrisk.plan.closed_loop import simulate, waypoint_tracker

    maze = get_maze("TwoRooms")
    rng = np.random.default_rng(0)
    turns = rng.uniform(-0.5, 0.5, (6, 1)), rng.uniform(-0.3, 0.3, (6, 1))
    actions = np.concatenate(turns, axis=1)
    start = maze.start
    driven = simulate(maze, lambda idx, pos, th, sp, step: np.tile(actions[step], (len(idx), 1)), start=start,
                      goal=(99.0, 99.0), goal_radius=0.1, sigma=0.0, vehicle="dubins", rollouts=1, max_steps=6,
                      swept=False)
    path = driven.positions[0]
    tracked = simulate(maze, waypoint_tracker(path, "dubins"), start=start, goal=(99.0, 99.0), goal_radius=0.1,
                       sigma=0.0, vehicle="dubins", rollouts=1, max_steps=6, swept=False)
    assert np.allclose(tracked.positions[0], path)  # (its accelerations may differ where the speed saturates)
    standing = waypoint_tracker(np.array([[1.0, 5.0], [1.0, 5.0]]), "dubins")
    turn, accel = standing(np.zeros(1, int), np.array([[1.0, 5.0]]), np.array([2.0]), np.array([0.0]), 0)[0]
    assert turn == 0.0 and accel == 0.0  # a stop keeps the heading: the car does not turn toward heading 0


def test_a_controller_for_one_vehicle_is_not_simulated_as_the_other():
    """The car's controller executed as the point mass touched a wall in every execution, silently: the
    controllers made by mjrisk say which vehicle they steer, and simulate refuses the other."""
    from mjrisk.plan.closed_loop import closed_loop_risk, simulate, waypoint_tracker

    maze = get_maze("TwoRooms")
    kw = dict(start=maze.start, goal=maze.goal, goal_radius=0.5, sigma=0.5, rollouts=10)
    car = Planner.pretrained("TwoRooms-Dubins-dual")
    with pytest.raises(ValueError, match="steers the 'dubins' vehicle.*pass vehicle='dubins'"):
        closed_loop_risk(maze, car.controller(0.1, rollouts=10), **kw)
    with pytest.raises(ValueError, match="steers the 'point' vehicle"):
        simulate(maze, waypoint_tracker(np.array([maze.start, maze.goal])), vehicle="dubins", **kw)
    assert closed_loop_risk(maze, car.controller(0.1, rollouts=10), vehicle="dubins", **kw)["rollouts"] == 10


def test_sampling_is_seeded_and_its_count_checked(planner):
    assert np.array_equal(planner.plan(delta=0.3, seed=3).actions, planner.plan(delta=0.3, seed=3).actions)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="samples"):
            planner.plan(delta=0.2, samples=bad)


def test_closed_loop_certificate_is_an_upper_bound_test(planner):
    plan = planner.plan(delta=0.3, certify="closed_loop", rollouts=200, max_evals=4, max_rollouts=4000)
    assert plan.measure == "closed_loop"
    for t in plan.trials:
        assert t.risk_upper >= t.risk
    if plan.certified:
        assert plan.risk_upper <= 0.3
    again = planner.plan(delta=0.3, certify="closed_loop", rollouts=200, max_evals=4, max_rollouts=4000)
    assert again.trials == plan.trials  # seeded: the same tries
    stages = rollout_stages(200, 4000)
    assert stages == [200, 400, 800, 1600, 3200, 4000]
    tries = search_tries(0.3, max_evals=4, resolution=0.3 / 16)
    assert tries == 4
    for t in plan.trials:  # every test at level 1 - alpha / (tries x stages): 5 % for the whole search
        assert t.rollouts in stages
        touches = round(t.risk * t.rollouts)
        assert t.risk_upper == pytest.approx(clopper_pearson_upper(touches, t.rollouts, 0.05 / (tries * 6)))
    # ... and only until a try passes
    first = next((i for i, t in enumerate(plan.trials) if t.passes(0.3)), len(plan.trials))
    assert all(t.rollouts == 200 for t in plan.trials[first + 1:])
    single = planner.plan(delta=0.3, certify="closed_loop", rollouts=200, max_evals=4, max_rollouts=200)
    for t in single.trials:  # one stage: the level of the search alone
        assert t.rollouts == 200
        assert t.risk_upper == pytest.approx(clopper_pearson_upper(round(t.risk * 200), 200, 0.05 / 4))


def test_a_close_closed_loop_test_is_retested_on_more_executions(planner, monkeypatch):
    """A touch probability of 0.03 against Delta = 0.05: 500 executions cannot show it at the search's level
    (upper bound above 0.05); 1000 can. Touches are drawn as 3 % of each stage's executions."""
    monkeypatch.setattr(Planner, "_closed_loop_touches",
                        lambda self, path, d, rollouts, max_steps, seed, stage=0, stop=None: round(0.03 * rollouts))
    path = {"clear": True}
    stages = rollout_stages(500, 4000)
    level = 0.05 / (8 * len(stages))
    staged = planner._closed_loop_trial(path, 0.02, 0.05, stages, level, 100, 0)
    assert staged.rollouts == 1000 and staged.passes(0.05)
    assert staged.risk_upper == pytest.approx(clopper_pearson_upper(30, 1000, level))
    assert not planner._closed_loop_trial(path, 0.02, 0.05, [500], 0.05 / 8, 100, 0).passes(0.05)
    # not retested where no stage could show a probability near the fraction under Delta: 6 % in 500 leaves
    # 4.9 % (its lower bound), and 4,000 executions could show no fraction over 4.0 % under 0.05
    monkeypatch.setattr(Planner, "_closed_loop_touches",
                        lambda self, path, d, rollouts, max_steps, seed, stage=0, stop=None: round(0.06 * rollouts))
    assert planner._closed_loop_trial(path, 0.02, 0.05, stages, level, 100, 0).rollouts == 500


@pytest.mark.parametrize("delta", [0.1, 0.2, 0.3])
def test_closed_loop_tries_are_retested_only_where_no_try_passed_on_its_first_executions(planner, delta):
    """Retests come after the search and only where nothing passed on 200 executions; a try is retested only
    where retest_stage names a stage for it, and a try that stopped when its touches decided it is one for which
    no stage could be named."""
    stages, tries = rollout_stages(200, 4000), search_tries(delta, max_evals=4, resolution=delta / 16)
    level = 0.05 / (tries * len(stages))
    plan = planner.plan(delta=delta, certify="closed_loop", rollouts=200, max_evals=4, max_rollouts=4000)
    retested = [t for t in plan.trials if t.rollouts > 200]
    if any(t.passes(delta) for t in plan.trials if t.rollouts == 200):
        assert not retested
    for t in retested:  # at most one retest passes: the rescue ends there
        assert t.conditioned_delta <= delta
    assert sum(t.passes(delta) for t in retested) <= 1
    passed = False
    for t in plan.trials:  # after the first pass, a try has one stage: it is never retested
        if t.stopped:  # on its first executions or on a retest's
            touches = round(t.risk * t.rollouts)
            assert t.conditioned_delta <= delta and not t.passes(delta)
            assert retest_stage(touches, t.rollouts, stages[:1] if passed else stages, delta, level) is None
        passed = passed or t.passes(delta)


def test_a_search_where_nothing_passes_at_first_rescues_the_likeliest_try(planner, monkeypatch):
    """3 % of the executions touch at Delta' = 0, 20 % elsewhere, against 0.05: 500 executions show neither under
    0.05, so the search (0.05, then 0) certifies nothing; the rescue retests 0 (1,000 executions show 3 %) and
    not 0.05 (decided: it stopped)."""
    monkeypatch.setattr(Planner, "_closed_loop_touches", lambda self, path, d, rollouts, max_steps, seed, stage=0,
                        stop=None: round((0.03 if d == 0.0 else 0.2) * rollouts))
    plan = planner.plan(delta=0.05, certify="closed_loop")
    assert plan.certified and plan.conditioned_delta == 0.0
    assert [(t.conditioned_delta, t.rollouts, t.stopped) for t in plan.trials] == [(0.05, 500, True),
                                                                                  (0.0, 1000, False)]


def test_the_rescue_runs_only_where_no_try_passed_and_stops_at_the_first_pass():
    def search(risk_of, rescued_risk):
        offered = []

        def evaluate(d):
            r = risk_of(d)
            return d, Trial(d, r, r, True)

        def rescue(candidate, trial):
            offered.append(candidate)
            r = rescued_risk(candidate)
            return None if r is None else Trial(candidate, r, r, True, rollouts=2)

        return search_conditioning(evaluate, 0.2, max_evals=4, rescue=rescue), offered

    found, offered = search(lambda d: 0.1, lambda d: 0.0)  # the plan for Delta passes: nothing to rescue
    assert found.trial.conditioned_delta == 0.2 and offered == []
    risk = {0.2: 0.5, 0.0: 0.25}.get  # the search tries 0.2, then 0: both fail, so it stops there
    found, offered = search(risk, {0.0: 0.15, 0.2: 0.1}.get)
    assert offered == [0.0] and found.trial == Trial(0.0, 0.15, 0.15, True, rollouts=2)  # lowest risk first
    assert found.trials == (Trial(0.2, 0.5, 0.5, True), found.trial)
    found, offered = search(risk, {0.2: 0.1}.get)  # 0 cannot be tested again; 0.2 can, and passes
    assert offered == [0.0, 0.2] and found.trial.conditioned_delta == 0.2
    found, offered = search(risk, {0.0: 0.3, 0.2: 0.4}.get)  # both tested again, neither passes
    assert offered == [0.0, 0.2] and not found.certified and found.trials[1].risk == 0.3


def test_the_closed_loop_search_bisects_to_delta_over_16(planner, monkeypatch):
    """Touches at 2 d of the executions: against 0.3, bounds up to about 0.15 pass. The search tries 0.3 and 0,
    then halves the bracket to 0.3 / 16 (4 bisections), not to its 8 tries."""
    monkeypatch.setattr(Planner, "_closed_loop_touches", lambda self, path, d, rollouts, max_steps, seed, stage=0,
                        stop=None: round(min(1.0, 2 * d) * rollouts))
    plan = planner.plan(delta=0.3, certify="closed_loop", max_evals=8, max_rollouts=500)
    tried = [t.conditioned_delta for t in plan.trials]
    assert len(tried) == 6 and tried[:2] == [0.3, 0.0], tried
    assert plan.certified and plan.conditioned_delta < 0.15


def test_the_state_search_bisects_to_delta_over_16_too(planner, monkeypatch):
    """The exact risk faked as 2 d: against 0.3, bounds up to 0.15 pass. The state search tries 0.3 and 0, then
    halves the bracket to 0.3 / 16 (4 bisections): 6 tries, not 8."""
    rollout = Planner._rollout
    monkeypatch.setattr(Planner, "_rollout", lambda self, start, goal, d, max_steps: dict(
        rollout(self, start, goal, d, max_steps), state_risk=min(1.0, 2 * d)))
    plan = planner.plan(delta=0.3, certify="state", samples=0)
    tried = [t.conditioned_delta for t in plan.trials]
    assert len(tried) == 6 and tried[:3] == [0.3, 0.0, 0.15], tried
    assert plan.certified and plan.conditioned_delta == 0.15


def test_a_try_whose_first_executions_touch_more_than_delta_can_still_be_retested(planner, monkeypatch):
    """5.2 % of 500 executions against Delta = 0.05: the fraction itself could pass at no stage, but a touch
    probability of 4.2 % is not ruled out (about one standard error under it), and 8,000 executions could show
    that under 0.05. Retested there, 5.2 % of 8,000 rules it out: no retest at 16,000."""
    monkeypatch.setattr(Planner, "_closed_loop_touches",
                        lambda self, path, d, rollouts, max_steps, seed, stage=0, stop=None: round(0.052 * rollouts))
    stages = rollout_stages(500, 16000)
    level = 0.05 / (8 * len(stages))
    assert not any(clopper_pearson_upper(round(0.052 * n), n, level) <= 0.05 for n in stages)  # the old rule
    assert retest_stage(26, 500, stages, 0.05, level) == 8000
    trial = planner._closed_loop_trial({"clear": True}, 0.0, 0.05, stages, level, 100, 0)
    assert trial.rollouts == 8000 and not trial.passes(0.05)
    assert retest_stage(416, 8000, stages, 0.05, level) is None
    assert retest_stage(26, 500, stages[:2], 0.05, level) is None  # 2,000 could not show it


@pytest.mark.parametrize("done, stages, delta", [(500, (500, 1000, 2000, 4000, 8000, 16000), 0.1),
                                                  (500, (500,), 0.1), (1000, (500, 1000, 2000), 0.05),
                                                  (200, (200,), 0.001)])
def test_decided_count_is_the_last_count_that_can_still_pass_or_be_retested(done, stages, delta):
    level = 0.05 / 36
    limit = decided_count(done, stages, delta, level)
    for k in range(0, min(done, 3 * max(limit, 10)) + 1):
        passes = clopper_pearson_upper(k, done, level) <= delta
        assert (passes or retest_stage(k, done, stages, delta, level) is not None) == (k <= limit), k
    if delta == 0.001:  # not even 0 touches in 200 could show 0.001
        assert limit == -1


def test_a_closed_loop_try_stopped_when_decided_decides_as_the_whole_try(planner):
    """Executions that stop once their touches exceed decided_count give every try the decision that running
    them all gives: a stopped try fails, with a risk no higher than the whole try's; one not stopped is the same
    trial."""
    stages = rollout_stages(200, 1600)
    level = 0.05 / (6 * len(stages))
    path = planner._rollout(None, None, 0.3, 100)
    stopped = 0
    for d in (0.0, 0.1, 0.2, 0.3):
        for delta in (0.1, 0.3):
            whole = planner._closed_loop_trial(path, d, delta, stages, level, 100, 0)
            early = planner._closed_loop_trial(path, d, delta, stages, level, 100, 0, stop_when_decided=True)
            assert early.passes(delta) == whole.passes(delta) and not whole.stopped
            if early.stopped:
                stopped += 1
                assert not early.passes(delta) and early.risk <= whole.risk
                assert early.rollouts == whole.rollouts  # a stopped stage is the last one either way
            else:
                assert early == whole
    assert stopped, "no try stopped: the test would not see the rule"


def test_simulate_stops_every_rollout_once_the_touches_exceed_the_limit():
    maze = get_maze("OneObstacle")
    kw = dict(start=maze.start, goal=maze.goal, goal_radius=0.5, sigma=0.5, rollouts=300, max_steps=40)
    from mjrisk.plan.closed_loop import simulate

    def toward_goal(idx, pos, theta, speed, step):
        return np.clip(np.asarray(maze.goal) - pos, -1.0, 1.0)

    whole = simulate(maze, toward_goal, rng=np.random.default_rng(1), **kw)
    assert not whole.stopped and whole.touched.sum() > 20
    early = simulate(maze, toward_goal, rng=np.random.default_rng(1), stop_touches=20, **kw)
    assert early.stopped and 20 < early.touched.sum() <= whole.touched.sum()
    assert early.steps.max() < whole.steps.max()
    assert not simulate(maze, toward_goal, rng=np.random.default_rng(1), stop_touches=300, **kw).stopped
    assert simulate(maze, toward_goal, rng=np.random.default_rng(1), stop_touches=-1, **kw).steps.max() == 0


def test_search_tries_bounds_every_search_and_is_reached():
    """Whatever the tries find (random passes and fails), the search makes no more tries than search_tries says,
    and the worst case makes exactly that many: below Delta, Delta failing, 0 passing and every bisection failing;
    above it, Delta passing and every bound above failing."""
    rng = np.random.default_rng(0)
    for delta, max_evals, max_above, resolution in ((0.1, 8, None, 0.1 / 16), (0.3, 8, 0, 0.0), (0.2, 4, None, 0.0),
                                                    (0.0, 8, None, 0.0), (0.05, 12, 7, 0.05 / 64)):
        tries = search_tries(delta, max_evals=max_evals, max_above=max_above, resolution=resolution)
        top = 2.0 * max(delta, 0.01)
        for _ in range(200):
            def evaluate(d, top=top):
                r = float(rng.uniform(0.0, top))
                return d, Trial(d, r, r, True)
            found = search_conditioning(evaluate, delta, ceiling=1.0, max_evals=max_evals, max_above=max_above,
                                        resolution=resolution)
            assert len(found.trials) <= tries
        made = []
        for passing in (lambda d: d == 0.0, lambda d, delta=delta: d <= delta):  # the worst below, and above
            def evaluate(d, passing=passing):
                r = 0.0 if passing(d) else 1.0
                return d, Trial(d, r, r, True)
            made.append(len(search_conditioning(evaluate, delta, ceiling=1.0, max_evals=max_evals,
                                                max_above=max_above, resolution=resolution).trials))
        assert max(made) == tries, (made, tries)
    assert search_tries(0.1, max_evals=8, resolution=0.1 / 16) == 6  # the planner's closed-loop search
    assert search_tries(0.1, max_evals=8) == 8


def test_clopper_pearson_lower_bound():
    from scipy.stats import binom

    assert clopper_pearson_lower(0, 100, 0.05) == 0.0
    low = clopper_pearson_lower(26, 500, 0.16)
    assert 0.040 < low < 0.044 < 0.052
    assert binom.sf(25, 500, low) == pytest.approx(0.16, abs=1e-6)  # P(touches >= 26 | p = low) = alpha
    assert clopper_pearson_lower(26, 500, 0.01) < low < clopper_pearson_lower(26, 500, 0.4)
    for bad in ((5, 0, 0.1), (6, 5, 0.1), (1, 5, 0.0), (1, 5, 1.0)):
        with pytest.raises(ValueError):
            clopper_pearson_lower(*bad)


@pytest.mark.parametrize("certify", ["state", "closed_loop"])
def test_a_plan_that_slides_along_a_wall_is_never_certified(certify):
    """The environment lets a vehicle slide along a wall, and the state risk counts states only: measured, the
    shipped FlyTrapBig policy's raw plan for 0.4 reaches the goal with a touch on the way."""
    import gymnasium as gym

    planner = Planner.pretrained("FlyTrapBig-Point")
    raw = planner._rollout(None, None, 0.4, 100)
    assert raw["success"] and not raw["clear"]
    plan = planner.plan(delta=0.4, certify=certify, rollouts=200, max_rollouts=200)
    assert not any(t.conditioned_delta == 0.4 and t.passes(0.4) for t in plan.trials)
    if plan.certified:  # its actions, executed again: no touch
        env = gym.make(planner.env_id).unwrapped
        env.reset(seed=0)
        touched = [env.step(a)[4]["collision"] for a in plan.actions]
        assert not any(touched)


def test_plan_refuses_bad_arguments(planner):
    with pytest.raises(ValueError, match="certify"):
        planner.plan(delta=0.2, certify="closed-loop")
    with pytest.raises(ValueError, match="delta"):
        planner.plan(delta=1.5)


# ---------------------------------------------------------------------- the fair distance
def test_distance_ends_where_the_path_crosses_the_goal_circle():
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [5.0, 0.0]])
    assert distance_to_goal(positions, (5.0, 0.0), 1.0) == pytest.approx(4.0)
    end, point = goal_entry(positions, (5.0, 0.0), 1.0)
    assert end == 2 and point == pytest.approx([4.0, 0.0])
    # A path that never enters: its whole length. One that starts inside: zero.
    assert goal_entry(positions, (9.0, 9.0), 1.0) is None
    assert distance_to_goal(positions, (9.0, 9.0), 1.0) == pytest.approx(5.0)
    assert distance_to_goal(positions, (0.0, 0.0), 1.0) == 0.0


def test_batched_distances_equal_one_path_at_a_time():
    rng = np.random.default_rng(0)
    paths = np.cumsum(rng.normal(0.0, 1.0, (300, 12, 2)), axis=1)
    steps = rng.integers(0, 12, 300)
    for goal, radius in (((1.0, 1.0), 2.0), ((0.0, 0.0), 3.0), ((50.0, 50.0), 1.0)):
        one = [distance_to_goal(paths[i, :steps[i] + 1], goal, radius) for i in range(300)]
        assert distances_to_goal(paths, steps, goal, radius) == pytest.approx(one, abs=1e-12)


def test_a_step_landing_just_inside_costs_no_extra_distance():
    goal, radius = (10.0, 0.0), 1.0
    short = np.array([[0.0, 0.0], [9.0, 0.0]])  # ends exactly on the circle: not inside yet
    deep = np.array([[0.0, 0.0], [8.5, 0.0], [9.4, 0.0]])
    assert goal_entry(short, goal, radius) is None
    assert distance_to_goal(deep, goal, radius) == pytest.approx(9.0)


# ---------------------------------------------------------------------- the swept disc
@pytest.mark.parametrize("name", ["OneObstacle", "TwoRooms", "FlyTrapBig"])
def test_mujoco_capsules_agree_with_the_exact_segment_test(name, rng):
    maze = get_maze(name)
    h, w = maze.shape
    p = rng.uniform([0.0, 0.0], [h, w], (3000, 2))
    q = p + rng.normal(0.0, 1.5, p.shape)
    mj = SweptRisk(maze, radius=0.1).touches(p, q)
    exact = segments_touch_walls(maze, p, q, 0.1)
    assert 0.05 < exact.mean() < 0.95
    assert np.array_equal(mj, exact)


def test_a_motion_across_a_corner_touches_although_both_ends_are_clear():
    maze = Maze.from_ascii("S..\n.#.\n..G")
    # Cell (1, 1) is the box [1, 2] x [1, 2]; from (0.6, 1.5) to (1.5, 2.4) cuts its corner at (1, 2).
    p, q = np.array([[0.6, 1.5]]), np.array([[1.5, 2.4]])
    assert segments_touch_walls(maze, p, q, 0.05).all()
    assert SweptRisk(maze, radius=0.05).touches(p, q).all()
    clear_p, clear_q = np.array([[0.3, 2.5]]), np.array([[0.5, 2.6]])
    assert not segments_touch_walls(maze, clear_p, clear_q, 0.05).any()
    assert not SweptRisk(maze, radius=0.05).touches(clear_p, clear_q).any()


def test_swept_risk_estimates_agree_between_engines_within_mc_error(rng):
    maze = get_maze("OneObstacle")
    starts = np.array([[2.0, 2.0], [3.0, 5.0], [5.5, 1.5]])
    ends = starts + np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    mj = SweptRisk(maze, sigma=0.5, samples=4000)
    npy = SweptRisk(maze, sigma=0.5, samples=4000, engine="numpy")
    a = mj(starts, ends, np.random.default_rng(1))
    b = npy(starts, ends, np.random.default_rng(1))
    assert np.array_equal(a, b)  # the same samples give the same touches
    c = npy(starts, ends, np.random.default_rng(2))  # fresh samples: within 4 standard errors
    se = np.sqrt(mj.standard_error(a) ** 2 + npy.standard_error(c) ** 2)
    assert np.all(np.abs(a - c) <= 4 * se + 1e-3)


# ---------------------------------------------------------------------- policy files are data
def test_a_policy_file_naming_a_foreign_environment_is_refused(tmp_path, monkeypatch):
    blob = safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)
    meta = json.loads(blob["meta"])
    meta["env_id"] = "mjrisk_helpers_evil:Evil"
    blob["meta"] = json.dumps(meta)
    (tmp_path / "mjrisk_helpers_evil.py").write_text("import pathlib\npathlib.Path('RAN').write_text('x')\n")
    atomic_save(blob, tmp_path / "policy.pt")  # a well-formed file (a content hash proves integrity, not origin)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(CheckpointError, match="not an environment mjrisk registers"):
        Planner.load(tmp_path).plan(delta=0.2)
    assert "mjrisk_helpers_evil" not in sys.modules and not (tmp_path / "RAN").exists()
    assert meta["env_id"] not in mjrisk.env_ids()


def test_a_planner_says_what_it_is(planner):
    text = repr(planner)
    assert "mjrisk/OneObstacle-Point-v0" in text and "risk_model='state'" in text and "epoch=200" in text
    assert "cos theta" in type(planner).act.__doc__  # the observation layout is documented


@pytest.mark.parametrize(("name", "delta"), [("OneObstacle-Point", 0.05), ("TwoRooms-Dubins", 0.3)])
def test_a_trained_policy_executes_its_sampled_certified_plan(name, delta):
    import gymnasium as gym

    from mjrisk.plan.policies import TrainedPolicy

    policy = TrainedPolicy(f"pretrained:{name}", delta, certify="state")
    assert policy.plan.certified and policy.plan.sampled  # measured: a sample is shorter than the mean's plan
    env = gym.make(f"mjrisk/{name}-v0").unwrapped
    obs, _ = env.reset(seed=0)
    positions = [env.position]
    for _ in range(len(policy.plan.actions)):
        obs, _, terminated, _, _ = env.step(policy(env, obs))
        positions.append(env.position)
    assert terminated and np.allclose(positions, policy.plan.positions)
