import ast
import dataclasses
import inspect
import re

import pytest

from mjrisk.learn import config as config_module
from mjrisk.learn.config import ConfigError, TrainConfig, configs_dir, resolve_config
from mjrisk.sim.maze import get_maze


def test_every_key_is_documented_in_the_dataclass():
    tree = ast.parse(inspect.getsource(TrainConfig))
    body = tree.body[0].body
    documented = {body[i].target.id for i in range(len(body) - 1)
                  if isinstance(body[i], ast.AnnAssign) and isinstance(body[i + 1], ast.Expr)
                  and isinstance(body[i + 1].value, ast.Constant) and isinstance(body[i + 1].value.value, str)}
    assert documented == {f.name for f in dataclasses.fields(TrainConfig)}


@pytest.mark.parametrize(("name", "expected"), [
    ("one_obstacle", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "lambda_er": 10.0, "algo": "risk_sac"}),
    ("one_obstacle_fixed_delta", {"delta_low": 0.2, "delta_high": 0.2, "epochs": 200}),
    ("one_obstacle_sac", {"algo": "sac", "lambda_er": 0.0, "epochs": 200}),
    ("two_rooms_dubins", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "lambda_er": 20.0}),
    ("flytrap_big", {"env_id": "mjrisk/FlyTrapBig-Point-v0", "epochs": 1200, "lambda_er": 20.0}),
    ("one_obstacle_lambda100", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "lambda_er": 100.0}),
    ("one_obstacle_lagrangian", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "lambda_er": 10.0,
                                 "constraint": "lagrangian", "risk_model": "state"}),
    ("one_obstacle_swept", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "constraint": "lagrangian",
                            "risk_model": "swept", "process_noise_std": 0.5}),
    ("two_rooms_dubins_lagrangian", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "lambda_er": 20.0,
                                     "constraint": "lagrangian"}),
    ("two_rooms_dubins_swept", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "lambda_er": 20.0,
                                "constraint": "lagrangian", "risk_model": "swept", "process_noise_std": 0.5}),
    ("one_obstacle_dual", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "lambda_er": 10.0,
                           "constraint": "dual", "risk_model": "state", "dual_aim": 0.9, "policy_average": 20}),
    ("one_obstacle_swept_dual", {"env_id": "mjrisk/OneObstacle-Point-v0", "epochs": 200, "constraint": "dual",
                                 "risk_model": "swept", "process_noise_std": 0.5, "dual_aim": 0.9,
                                 "policy_average": 20}),
    ("two_rooms_dubins_dual", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "lambda_er": 20.0,
                               "constraint": "dual", "risk_model": "state", "dual_aim": 0.9, "policy_average": 20,
                               "delta_low": 0.0, "lagrange_max": 400.0}),
    ("two_rooms_dubins_swept_dual", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "lambda_er": 20.0,
                                     "constraint": "dual", "risk_model": "swept", "process_noise_std": 0.5,
                                     "dual_aim": 0.9, "policy_average": 20}),
    ("two_rooms_dubins_swept_dual_warm", {"env_id": "mjrisk/TwoRooms-Dubins-v0", "epochs": 500, "constraint": "dual",
                                          "risk_model": "swept", "process_noise_std": 0.5, "dual_probes": 4,
                                          "dual_measure": "first_touch", "lagrange_max": 400.0, "delta_low": 0.0,
                                          "init_from": "two_rooms_dubins_dual-seed{seed}"}),
])
def test_shipped_configs_follow_the_paper(name, expected):
    c = TrainConfig.load(resolve_config(name))
    for key, value in expected.items():
        assert getattr(c, key) == value
    # the protocol shared by all of them
    assert (c.steps_per_epoch, c.updates_per_epoch, c.warmup_steps, c.batch_size) == (100, 100, 100, 256)
    assert (c.hidden, c.lr, c.risk_lr, c.gamma, c.tau, c.buffer_size) == ((256, 256), 3e-4, 1e-3, 0.99, 0.005,
                                                                        1_000_000)
    assert c.random_start and c.risk_noise_std == 0.5


def test_all_shipped_configs_are_tested():
    assert {p.stem for p in configs_dir().glob("*.toml")} == {
        "one_obstacle", "one_obstacle_fixed_delta", "one_obstacle_sac", "two_rooms_dubins", "flytrap_big",
        "one_obstacle_lambda100", "one_obstacle_lagrangian", "one_obstacle_swept", "two_rooms_dubins_lagrangian",
        "two_rooms_dubins_swept", "one_obstacle_dual", "one_obstacle_swept_dual", "two_rooms_dubins_dual",
        "two_rooms_dubins_swept_dual", "two_rooms_dubins_swept_dual_warm", "random_maze_point",
        "one_obstacle_random_goal", "random_maze_dubins", "one_obstacle_random_goal_warm", "random_maze_point_movers",
        "random_maze_point_all", "random_maze_point_all_mid", "random_maze_dubins_swept",
        "random_maze_point_lofo_corridors", "random_maze_point_all_warm", "random_maze_point_all_small",
        "random_maze_point_lofo_rooms"}


def test_the_all_families_config_is_the_map_conditioned_one_on_every_family():
    from mjrisk.sim.mazegen import ALL_FAMILIES

    c = TrainConfig.load(resolve_config("random_maze_point_all"))
    general = TrainConfig.load(resolve_config("random_maze_point"))
    assert tuple(c.maze_families) == ALL_FAMILIES and tuple(c.maze_size) == (8, 24)
    assert c.replace(maze_families=general.maze_families, maze_size=general.maze_size) == general


def test_the_mid_size_all_families_config_is_the_all_families_one_at_8_to_16():
    c = TrainConfig.load(resolve_config("random_maze_point_all_mid"))
    every = TrainConfig.load(resolve_config("random_maze_point_all"))
    assert tuple(c.maze_size) == (8, 16) and c.threads == 1
    assert c.replace(maze_size=every.maze_size, threads=every.threads) == every


def test_the_leave_corridors_out_config_is_the_shipped_recipe_without_corridors():
    from mjrisk.sim.mazegen import FAMILIES

    c = TrainConfig.load(resolve_config("random_maze_point_lofo_corridors"))
    general = TrainConfig.load(resolve_config("random_maze_point"))
    assert not general.maze_families and FAMILIES == ("rooms", "blocks", "corridors")  # the shipped one: the default
    assert tuple(c.maze_families) == ("rooms", "blocks")
    assert c.replace(maze_families=general.maze_families, threads=general.threads) == general


def test_the_leave_rooms_out_config_is_the_leave_corridors_out_one_on_blocks_and_corridors():
    c = TrainConfig.load(resolve_config("random_maze_point_lofo_rooms"))
    other = TrainConfig.load(resolve_config("random_maze_point_lofo_corridors"))
    assert tuple(c.maze_families) == ("blocks", "corridors")
    assert c.replace(maze_families=other.maze_families) == other


def test_the_small_all_families_config_is_the_mid_one_at_the_shipped_sizes():
    c = TrainConfig.load(resolve_config("random_maze_point_all_small"))
    mid = TrainConfig.load(resolve_config("random_maze_point_all_mid"))
    general = TrainConfig.load(resolve_config("random_maze_point"))
    assert tuple(c.maze_size) == tuple(general.maze_size) == (8, 12)
    assert c.replace(maze_size=mid.maze_size) == mid


def test_the_warm_all_families_config_starts_from_the_shipped_recipe_s_run():
    c = TrainConfig.load(resolve_config("random_maze_point_all_warm"))
    mid = TrainConfig.load(resolve_config("random_maze_point_all_mid"))
    assert c.init_from == "random_maze_point-seed{seed}" and c.epochs == 300
    assert c.replace(init_from=mid.init_from, epochs=mid.epochs) == mid


def test_the_swept_car_config_is_the_map_conditioned_car_on_the_closed_loop_measure():
    c = TrainConfig.load(resolve_config("random_maze_dubins_swept"))
    car = TrainConfig.load(resolve_config("random_maze_dubins"))
    warm = TrainConfig.load(resolve_config("two_rooms_dubins_swept_dual_warm"))
    assert (c.risk_model, c.process_noise_std, c.dual_measure, c.dual_probes) == (
        warm.risk_model, warm.process_noise_std, warm.dual_measure, warm.dual_probes) == ("swept", 0.5,
                                                                                           "first_touch", 4)
    assert c.replace(risk_model=car.risk_model, process_noise_std=car.process_noise_std,
                     dual_measure=car.dual_measure, dual_probes=car.dual_probes, threads=car.threads) == car


def test_the_movers_config_is_the_map_conditioned_one_among_movers():
    c = TrainConfig.load(resolve_config("random_maze_point_movers"))
    general = TrainConfig.load(resolve_config("random_maze_point"))
    assert c.movers and c.tracked_movers == 4 and not general.movers
    assert {t["kind"] for t in c.movers} == {"constant_velocity", "random_walk"}  # no patrol: its waypoints are a map's
    assert c.mover_kwargs()["movers"] == [dict(t) for t in c.movers]
    assert c.replace(movers=(), epochs=general.epochs) == general


def test_the_random_goal_config_is_the_dual_one_with_random_goals():
    c = TrainConfig.load(resolve_config("one_obstacle_random_goal"))
    dual = TrainConfig.load(resolve_config("one_obstacle_dual"))
    assert c.random_goal and not dual.random_goal
    assert c.replace(random_goal=False, epochs=dual.epochs) == dual


def test_the_warm_random_goal_config_fine_tunes_the_map_conditioned_run_on_one_map():
    c = TrainConfig.load(resolve_config("one_obstacle_random_goal_warm"))
    general = TrainConfig.load(resolve_config("random_maze_point"))
    assert c.init_from == "random_maze_point-seed{seed}" and c.random_goal and c.random_start
    assert c.maze_map.strip() == get_maze("OneObstacle").to_ascii() and (c.start, c.goal) == ((2.0, 5.0), (9.0, 5.0))
    for key in ("env_id", "algo", "hidden", "budget", "risk_ensemble", "constraint", "lambda_er", "dual_aim",
                "delta_low", "delta_high", "lagrange_max"):  # what a warm start needs the same, and the constraint
        assert getattr(c, key) == getattr(general, key), key


def test_the_map_conditioned_config_draws_maps():
    c = TrainConfig.load(resolve_config("random_maze_point"))
    assert c.map_conditioned and c.env_id == "mjrisk/RandomMaze-Point-v0" and c.constraint == "dual"
    assert c.env_kwargs() == {"maze_size": [8, 12]}
    for override, message in (("maze_size=[4, 9]", "maze_size"), ("maze_families=['caves']", "maze_families"),
                              ("maze_families=[1]", "maze_families must be a list of strings"),
                              ("maze_map='S.....G'", "maze_size and maze_map"),
                              ("start=[1.5, 1.5]", "start applies to mjrisk/RandomMaze-Point-v0 only with maze_map")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            TrainConfig.load(resolve_config("random_maze_point"), [override])
    with pytest.raises(ConfigError, match="maze_size applies to mjrisk/RandomMaze"):
        TrainConfig.load(resolve_config("one_obstacle"), ["maze_size=[8, 9]"])


@pytest.mark.parametrize(("override", "key"), [
    ("lambda_er=-1", "lambda_er"), ("delta_low=-0.1", "delta_low"), ("delta_high=1.5", "delta_high"),
    ("epochs=0", "epochs"), ("env_id='mjrisk/Nope-v0'", "env_id"), ("algo='ppo'", "algo"),
    ("hidden=[]", "hidden"), ("batch_size=2.5", "batch_size"), ("random_start=1", "random_start"),
    ("gamma=2", "gamma"), ("eval_deltas=[1.2]", "eval_deltas"), ("budget='some'", "budget"),
    ("risk_target='td'", "risk_target"), ("lr=0", "lr"), ("delta_low=0.5", "delta_high"),
    ("risk_model='corner'", "risk_model"), ("constraint='hard'", "constraint"), ("lagrange_lr=0", "lagrange_lr"),
    ("dual_aim=1.2", "dual_aim"), ("dual_bins=0", "dual_bins"),
    ("lagrange_max=inf", "lagrange_max"), ("risk_ensemble=0", "risk_ensemble"),
    ("risk_ensemble=2.5", "risk_ensemble"), ("risk_pessimism=-1", "risk_pessimism"),
    ("risk_pessimism=1", "risk_pessimism"),  # a spread needs risk_ensemble >= 2
])
def test_invalid_values_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key):
        TrainConfig.load(resolve_config("one_obstacle"), [override])


def test_unknown_keys_are_refused(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('epochs = 3\nlamda_er = 1.0\n')
    with pytest.raises(ConfigError, match="unknown key.*lamda_er"):
        TrainConfig.load(path)
    path.write_text("epochs = [\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        TrainConfig.load(path)
    path.write_bytes(b"epochs = 3\n# \x80\n")  # before: a bare codec message naming no file
    with pytest.raises(ConfigError, match=f"{path}: not UTF-8"):
        TrainConfig.load(path)
    with pytest.raises(ConfigError, match="expected key=value"):
        TrainConfig.load(resolve_config("one_obstacle"), ["epochs"])


def test_overrides_and_round_trip(tmp_path):
    c = TrainConfig.load(resolve_config("one_obstacle"), ["epochs=7", "hidden=[32, 16]", "budget=remaining"])
    assert c.epochs == 7 and c.hidden == (32, 16) and c.budget == "remaining"
    path = tmp_path / "resolved.toml"
    path.write_text(c.to_toml())
    assert TrainConfig.load(path) == c
    assert config_module.parse_value("remaining") == "remaining" and config_module.parse_value("0.5") == 0.5


def test_resolve_config_errors():
    with pytest.raises(ConfigError, match="one_obstacle"):
        resolve_config("no_such_config")


def test_from_toml_reads_what_to_toml_writes_and_names_bad_text():
    config = TrainConfig(init_from="two_rooms_dubins_dual-seed{seed}", hidden=(16, 8), seed=4)
    assert TrainConfig.from_toml(config.to_toml()) == config
    with pytest.raises(ConfigError, match="run/checkpoint.pt: not valid TOML"):
        TrainConfig.from_toml("epochs = ", source="run/checkpoint.pt")
