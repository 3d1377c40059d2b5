import json

import imageio.v3 as iio
import pytest

from mjrisk.experiments import reproduce as repro
from mjrisk.experiments.tables import mean_rows, table_md

TINY = repro.Budget(True, 1, 1, {"one_obstacle": 2, "two_rooms_dubins": 2, "flytrap_big": 1,
                                 "one_obstacle_fixed_delta": 1, "one_obstacle_sac": 1, "one_obstacle_dual": 2,
                                 "one_obstacle_swept_dual": 2, "two_rooms_dubins_dual": 2}, 1, 20, 2, (0.2,), False)

SCHEMA = {"method", "delta", "distance", "distance_std", "plan_time_s", "risk", "risk_exact", "risk_closed_loop",
          "success", "seeds"}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    repro.QUICK, saved = TINY, repro.QUICK
    try:
        repro.reproduce(out, quick=True)
    finally:
        repro.QUICK = saved
    return out


def test_quick_reproduction_writes_every_output(out):
    names = {p.name for p in out.iterdir()}
    for name in ("table1.md", "table1.json", "table2.md", "table2.json", "calibration.json", "calibration.png",
                 "fig2_training_curves.png", "fig3_one_obstacle_paths.png", "fig4_two_rooms_dubins_paths.png",
                 "fig5_flytrap_big_paths.png", "fig5_flytrap_big.json", "one_obstacle_rollout_quick.mp4",
                 "two_rooms_dubins_rollout_quick.mp4", "flytrap_big_rollout_quick.mp4", "tradeoff.json",
                 "tradeoff.png"):
        assert name in names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left, nor the writer's lock
    for name in sorted(n for n in names if n.endswith(".json")):  # strict JSON: no NaN tokens (IRA has no
        text = (out / name).read_text()                             # conditioning bound; a column may have no plans)
        json.loads(text, parse_constant=lambda token, name=name: pytest.fail(f"{name}: {token}"))
    assert iio.imread(out / "fig3_one_obstacle_paths.png").shape[-1] in (3, 4)


def test_tables_follow_the_schema_and_say_quick(out):
    t1 = json.loads((out / "table1.json").read_text())
    assert t1["env"] == "mjrisk/OneObstacle-Point-v0" and t1["setup"]["quick"] is True
    variants = ("", "_certified_state", "_certified_closed_loop")
    assert {r["method"] for r in t1["rows"]} == {"ira"} | {f"risk_sac{c}{v}" for c in ("", "_dual")
                                                         for v in variants}
    assert all(SCHEMA <= set(r) for r in t1["rows"])
    assert all(0.0 <= r["risk_closed_loop_states"] <= 1.0 for r in t1["rows"] if r["success"] > 0)
    assert [r["delta"] for r in t1["rows"] if r["method"] == "ira"] == [0.1, 0.2, 0.3]
    t2 = json.loads((out / "table2.json").read_text())
    assert {r["method"] for r in t2["rows"]} == {f"risk_sac{c}{v}" for c in ("", "_dual") for v in variants}
    assert all(SCHEMA <= set(r) for r in t2["rows"])
    for r in t1["rows"] + t2["rows"]:  # a certified state plan keeps its bound on the exact state risk
        if r["method"] == "risk_sac_certified_state" and r["certified"] == r["seeds"]:
            assert r["risk_exact"] <= r["delta"] and r["within_state"] == r["seeds"]
    assert "QUICK RUN" in (out / "table1.md").read_text() and "QUICK RUN" in (out / "table2.md").read_text()
    fly = json.loads((out / "fig5_flytrap_big.json").read_text())
    assert fly["quick"] is True and fly["seeds"] == 1 and fly["per_seed"][0]["starts"] == TINY.flytrap_starts
    assert 0.0 <= fly["risk_exact_mean"] <= 1.0 and 0.0 <= fly["within_bound"] <= 1.0
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["quick"] is True and len(cal["deltas"]) == 8 and len(cal["envs"]) == 2
    for entry in cal["envs"].values():
        assert len(entry["critic_risk_mean"]) == 8 and all(0.0 < r < 1.0 for r in entry["critic_risk_mean"])
        cert = entry["certified_state"]
        for seed_risks in cert["risk"]:
            assert all(r is None or r <= d for r, d in zip(seed_risks, cal["deltas"]))


def test_the_tradeoff_scores_every_planner_with_one_scorer(out):
    trade = json.loads((out / "tradeoff.json").read_text())
    assert trade["quick"] is True and trade["deltas"] == [0.2]
    one = trade["envs"]["mjrisk/OneObstacle-Point-v0"]
    planners = {r["planner"] for r in one["rows"]}
    assert "IRA" in planners and {f"{g}, {v}" for g in ("paper", "dual", "swept_dual")
                                   for v in ("raw", "certified (state)", "certified (closed loop)")} <= planners
    assert "IRA" not in {r["planner"] for r in trade["envs"]["mjrisk/TwoRooms-Dubins-v0"]["rows"]}  # point only
    for r in one["rows"]:
        assert 0.0 <= r["risk_state"] <= 1.0 and 0.0 <= r["risk_closed_loop"] <= 1.0 and r["seed"] == 0
        if r["status"] == "certified" and "(state)" in r["planner"]:
            assert r["risk_state"] <= r["delta"]
    assert {s["planner"] for s in one["summary"]} == planners


def test_the_tradeoff_figure_is_drawn_again_from_its_json(tmp_path):
    """What a user does with tradeoff.json: plot its summaries, where a planner with no plan at a bound has null."""
    from mjrisk.experiments import figures

    rows = [{"planner": p, "delta": d, "distance": dist, "risk_state": rs, "risk_closed_loop": rc}
            for p, d, dist, rs, rc in (("IRA", 0.1, 7.9, 0.02, 0.03), ("IRA", 0.2, 7.5, 0.04, 0.07),
                                       ("dual, raw", 0.1, 7.1, 0.09, 0.18), ("dual, raw", 0.2, 6.9, 0.18, 0.32),
                                       ("dual, certified (closed loop)", 0.1, None, None, None),
                                       ("dual, certified (closed loop)", 0.2, 7.2, 0.06, 0.13))]
    figures.tradeoff_plot(json.loads(json.dumps({"mjrisk/OneObstacle-Point-v0": rows})), tmp_path / "t.png")
    assert iio.imread(tmp_path / "t.png").shape[-1] in (3, 4)


def test_critic_risk_needs_a_risk_critic(out):
    from mjrisk.experiments.evaluation import critic_risk

    with pytest.raises(ValueError, match="'sac' run: it has no risk critic"):
        critic_risk(out / "runs" / "one_obstacle_sac-seed0", [0.2])


def test_existing_runs_are_reused(out, capsys):
    repro.QUICK, saved = TINY, repro.QUICK
    try:
        stages = repro.Stages(10)
        run = repro._train("one_obstacle", 0, out, TINY, stages)
    finally:
        repro.QUICK = saved
    assert run.name == "one_obstacle-seed0" and "reusing" in capsys.readouterr().err
    assert stages.total == 10 - 2  # reused work leaves the plan, so the ETA covers only work still to do


def test_a_run_is_reused_with_another_thread_count_but_not_with_another_config(out, capsys):
    repro._train("one_obstacle", 0, out, TINY, repro.Stages(10), threads=1)
    assert "reusing" in capsys.readouterr().err
    longer = repro.Budget(True, 1, 1, {**TINY.epochs, "one_obstacle": 3}, 1, 20, 2)
    with pytest.raises(ValueError, match=r"one_obstacle-seed0 holds a run with another config \(differs in epochs\)"):
        repro._train("one_obstacle", 0, out, longer, repro.Stages(10))


def test_parallel_training_jobs(tmp_path):
    runs = repro._train_all([("one_obstacle", 0), ("one_obstacle_sac", 1)], tmp_path, TINY, repro.Stages(2), 2)
    assert [r.name for r in runs] == ["one_obstacle-seed0", "one_obstacle_sac-seed1"]
    from mjrisk.learn.config import TrainConfig

    assert all(TrainConfig.load(r / "config.toml").threads == 1 for r in runs)
    assert all((r / "policy.pt").exists() for r in runs)


def test_parallel_training_reuses_finished_runs(tmp_path, capsys):
    repro._train_all([("one_obstacle_sac", 0)], tmp_path, TINY, repro.Stages(1), 2)
    capsys.readouterr()
    stages = repro.Stages(1)
    runs = repro._train_all([("one_obstacle_sac", 0)], tmp_path, TINY, stages, 2)
    assert [r.name for r in runs] == ["one_obstacle_sac-seed0"] and stages.total == 0
    err = capsys.readouterr().err
    assert "reusing one_obstacle_sac-seed0" in err and "training" not in err


def test_critic_risk_reads_the_trainers_critic(out):
    """Cross-check against the trainer's own agent and normaliser, resumed from the same checkpoint."""
    import gymnasium as gym
    import numpy as np
    import torch

    from mjrisk.experiments.evaluation import critic_risk
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.trainer import Trainer

    run = out / "runs" / "one_obstacle-seed0"
    trainer = Trainer(TrainConfig.load(run / "config.toml"), run, resume=True, quiet=True)
    obs, _ = gym.make(trainer.config.env_id).unwrapped.reset(seed=0)
    x = torch.tensor(np.r_[trainer.norm.obs(obs), 0.15], dtype=torch.float32)[None]
    with torch.no_grad():
        expected = float(trainer.agent.risk(x, trainer.agent.policy.act(x)))
    assert critic_risk(run, [0.15])[0] == pytest.approx(expected, rel=1e-5)


def test_mean_rows_by_hand():
    a = {"method": "risk_sac", "delta": 0.1, "distance": 8.0, "success": 1.0, "plan_time_s": 1.0, "risk": 0.1,
         "risk_exact": 0.12, "risk_closed_loop": 0.2, "risk_closed_loop_se": 0.03}
    b = a | {"distance": 7.0, "risk_exact": 0.08, "risk_closed_loop": 0.1, "risk_closed_loop_se": 0.04}
    c = a | {"distance": 30.0, "success": 0.0}  # never reached the goal: its length is not a distance
    row = mean_rows([[a], [b], [c]])[0]
    assert row["distance"] == pytest.approx(7.5) and row["distance_std"] == pytest.approx(0.5 ** 0.5)
    assert row["success"] == pytest.approx(2 / 3) and row["seeds"] == 3 and row["seeds_over_bound"] == 2
    assert row["risk_closed_loop_se"] == pytest.approx((0.03 ** 2 * 2 + 0.04 ** 2) ** 0.5 / 3)
    assert "status" not in row
    # Within the bound: only b, on either measure (a exceeds both, c never arrived; b's closed loop 0.1 is not
    # above its 0.1).
    assert row["within_state"] == 1 and row["distance_within_state"] == pytest.approx(7.0)
    assert row["within_closed_loop"] == 1 and row["distance_within_closed_loop"] == pytest.approx(7.0)
    assert "7.00 (1 of 3)" in table_md("t", [row], quick=False)


def test_an_ira_failure_is_shown_as_such():
    rows = mean_rows([[{"method": "ira", "delta": 0.01, "status": "infeasible", "success": 0.0}]])
    assert rows[0]["status"] == "infeasible" and rows[0]["success"] == 0.0
    assert "| ira | 0.01 | | no plan: infeasible |" in table_md("t", rows, quick=False)


def test_a_run_stopped_before_its_first_checkpoint_starts_again(tmp_path, capsys):
    run = tmp_path / "runs" / "one_obstacle_sac-seed0"
    run.mkdir(parents=True)
    (run / "progress.csv").write_text("epoch\n1\n")
    repro._train("one_obstacle_sac", 0, tmp_path, TINY, repro.Stages(1))
    assert "training one_obstacle_sac-seed0" in capsys.readouterr().err and (run / "checkpoint.pt").exists()


def test_a_run_killed_before_its_first_checkpoint_starts_again_keeping_other_files(tmp_path):
    run = tmp_path / "runs" / "one_obstacle_sac-seed0"
    run.mkdir(parents=True)
    (run / "config.toml").write_text("half written")  # what a kill before the first checkpoint leaves
    (run / "progress.csv").write_text("epoch\n")
    (run / "notes.txt").write_text("mine")  # not the run's: never removed
    repro._train("one_obstacle_sac", 0, tmp_path, TINY, repro.Stages(1), threads=1)
    assert (run / "policy.pt").exists() and (run / "notes.txt").read_text() == "mine"


def test_a_second_reproduction_into_the_same_folder_is_refused_at_once(tmp_path):
    from mjrisk._io import FolderInUse, FolderLock

    lock = FolderLock(tmp_path)  # as a first reproduction holds it
    try:
        with pytest.raises(FolderInUse, match="in use by another process"):
            repro.reproduce(tmp_path, quick=True)
    finally:
        lock.release()
    assert list(tmp_path.iterdir()) == []  # nothing trained, nothing written (the lock gone with its holder)


def test_a_reproduction_that_fails_before_writing_leaves_no_folder(tmp_path, monkeypatch):
    def unreachable(*args, **kwargs):
        raise ConnectionError("no Ray cluster at 10.0.0.1:6379")  # as a failed --address does

    monkeypatch.setattr(repro, "_reproduce", unreachable)
    new = tmp_path / "new"
    with pytest.raises(ConnectionError):
        repro.reproduce(new, quick=True, ray="10.0.0.1:6379")
    assert not new.exists()
    kept = tmp_path / "kept"  # a folder that was there before stays, even empty
    kept.mkdir()
    with pytest.raises(ConnectionError):
        repro.reproduce(kept, quick=True, ray="10.0.0.1:6379")
    assert kept.is_dir()
