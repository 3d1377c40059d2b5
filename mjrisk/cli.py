"""The ``mjrisk`` command line: ``scenes``, ``render``, ``train``, ``eval``, ``ira``, ``reproduce``."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from pathlib import Path

from mjrisk._io import check_output_file, shown, write_json  # standard library only: no start-up cost
from mjrisk.limits import MAX_ROLLOUTS, MAX_STEPS


def _cmd_scenes(args: argparse.Namespace) -> int:
    import mjrisk
    from mjrisk.sim.maze import MAPS, get_maze
    from mjrisk.sim.vehicles import VEHICLE_TYPES

    print("mazes:")
    for name in MAPS:
        m = get_maze(name)
        print(f"  {name:<12} {m.shape[0]}x{m.shape[1]} cells, {len(m.wall_boxes())} wall boxes, "
              f"start {m.start}, goal {m.goal}")
    print("vehicles:")
    for name, cls in VEHICLE_TYPES.items():
        low, high = cls.action_low, cls.action_high
        bounds = " x ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(low, high))
        print(f"  {name:<12} state {', '.join(cls.state_labels)}; action {bounds}")
    print("environment ids:")
    for env_id in mjrisk.env_ids():
        print(f"  {env_id}")
    return 0


# ---------------------------------------------------------------------- argument types (usage errors exit 2)
def _parsed(text: str, kind, ok, what: str):
    """``kind(text)`` where ``ok`` accepts it, else the usage error ``must be WHAT``."""
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {shown(text)}")
    return value


def _positive_int(text: str) -> int:
    return _parsed(text, int, lambda v: v >= 1, "a positive integer")


def _fps(text: str) -> float:
    return _parsed(text, float, lambda v: 0.1 <= v <= 240.0, "a frame rate in [0.1, 240]")


def _seed(text: str) -> int:
    return _parsed(text, int, lambda v: 0 <= v < 2**63, "an integer in [0, 2**63)")


def _count(most: int):
    """An argument type: an integer in ``[1, most]`` (a ceiling far above any use, so a mistyped count is an error
    instead of hours or a memory error)."""
    def parse(text: str) -> int:
        return _parsed(text, int, lambda v: 1 <= v <= most, f"an integer in [1, {most:,}]")
    return parse


def _positive_float(text: str) -> float:
    return _parsed(text, float, lambda v: math.isfinite(v) and v > 0.0, "a finite number > 0")


def _finite(text: str) -> float:
    return _parsed(text, float, math.isfinite, "a finite number")


def _bound(text: str) -> float:
    return _parsed(text, float, lambda v: math.isfinite(v) and 0.0 <= v <= 1.0, "a risk bound in [0, 1]")


def _open_bound(text: str) -> float:
    return _parsed(text, float, lambda v: 0.0 < v < 1.0, "in (0, 1)")  # NaN fails the comparison


VIDEO_SUFFIXES = (".mp4", ".gif")


def _output_path(*suffixes: str):
    """An argument type: a path ending in one of ``suffixes``."""
    def parse(text: str) -> str:
        if Path(text).suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"must end in {' or '.join(suffixes)}, got {text!r}")
        return text
    return parse


_video_path = _output_path(*VIDEO_SUFFIXES)


def _check_video_folder(video: str, flag: str, *, made_here: Path | None = None) -> None:
    """Before any work: the video's folder exists (or is ``made_here``, the run folder); a mistyped folder is
    not created."""
    folder = Path(video).parent
    if not folder.is_dir() and (made_here is None or folder.resolve() != made_here.resolve()):
        raise ValueError(f"{flag} {video}: the folder {str(folder)!r} does not exist")
    if folder.is_dir():
        check_output_file(video, flag)  # writable, and not a folder, FIFO or device


def _check_map_flag(env_id: str, maze_map: str | None) -> None:
    """``--maze-map`` against the kind of ``env_id``, in the words every command uses: a custom maze
    (``Maze-*``) needs one, a drawn-map env (``RandomMaze-*``) keeps one for every episode or draws a map per
    episode, a shipped maze has its own."""
    from mjrisk.envs.registration import draws_maps

    if "/Maze-" in env_id and maze_map is None:
        raise ValueError(f"{env_id} needs a map: --maze-map FILE (a custom ASCII maze)")
    if "/Maze-" not in env_id and not draws_maps(env_id) and maze_map is not None:
        raise ValueError(f"--maze-map applies to mjrisk/Maze-*-v0 (a custom maze) and mjrisk/RandomMaze-*-v0 (drawn "
                         f"maps, or the one given); {env_id} is a shipped maze with its own map")


def _check_env_id(env_id: str, flag: str = "--env") -> None:
    """Only ids that mjrisk registers: gymnasium would import the module named in any other."""
    import mjrisk

    if env_id not in mjrisk.env_ids():
        hint = f" (did you mean mjrisk/{env_id}-v0?)" if f"mjrisk/{env_id}-v0" in mjrisk.env_ids() else \
            f" (did you mean mjrisk/{env_id}?)" if f"mjrisk/{env_id}" in mjrisk.env_ids() else ""
        raise ValueError(f"{flag} {shown(env_id)} is not an mjrisk environment{hint}; see `mjrisk scenes`")


def _cmd_train(args: argparse.Namespace) -> int:
    from mjrisk.learn.config import ConfigError, TrainConfig, resolve_config
    from mjrisk.learn.trainer import TrainingError, open_run

    if args.seeds is not None:
        return _train_seeds(args)
    if args.jobs is not None:
        raise ConfigError("--jobs applies to --seeds (several runs at once)")
    if args.resume is not None:
        run_dir = Path(args.resume)
        if not (run_dir / "config.toml").exists():
            raise TrainingError(f"cannot resume {run_dir}: it holds no training state (config.toml)")
        if args.config is not None or args.seed is not None:
            raise ConfigError("--resume continues a run with its own config: drop CONFIG and --seed")
        if args.out is not None:
            raise ConfigError("--resume writes the run where it is (RUN): drop --out")
        if any(item.partition("=")[0].strip() != "epochs" for item in args.set):
            raise ConfigError("--resume continues a run with its own config: --set takes only epochs=N there "
                              "(to extend the run)")
        config = TrainConfig.load(run_dir / "config.toml", args.set)
        if args.video:
            _check_video_folder(args.video, "--video")
        trainer = open_run(config, run_dir)  # stopped before its first checkpoint: started again
    else:
        if args.config is None:
            raise ConfigError("give a CONFIG (a .toml file or a shipped name such as one_obstacle) or --resume")
        path = resolve_config(args.config)
        overrides = list(args.set) + ([f"seed={args.seed}"] if args.seed is not None else [])
        config = TrainConfig.load(path, overrides)
        run_dir = Path(args.out) if args.out else Path("runs") / f"{path.stem}-seed{config.seed}"
        if args.video:
            _check_video_folder(args.video, "--video", made_here=run_dir)
        trainer = open_run(config, run_dir)  # the same command after a kill goes on (a run of another config: refused)
    print(f"training {config.env_id} ({config.algo}, {config.epochs} epochs) into {run_dir}", file=sys.stderr)
    trainer.train()
    print(f"done: {run_dir}/policy.pt, {run_dir}/progress.csv")
    if args.video:
        return _cmd_render(argparse.Namespace(
            env=None, policy=str(run_dir), delta=args.delta, out=args.video, seed=0, steps=None, fps=4.0,
            width=480, height=480, maze_map=None, certify="state", start=None, goal=None, movers=None))
    return 0


def _train_seeds(args: argparse.Namespace) -> int:
    """``train CONFIG --seeds 0-2``: one run folder per seed, ``--jobs`` runs at a time ([`mjrisk.learn.pool`][]); the
    same command again finishes what it finds (each seed's run resumed, or started again, [`open_run`][])."""
    from mjrisk.experiments.sweep import parse_seeds
    from mjrisk.learn.config import ConfigError, TrainConfig, resolve_config
    from mjrisk.learn.cpu import usable_cpus
    from mjrisk.learn.pool import run_pool, threads_per_job, train_run
    from mjrisk.learn.trainer import describe_folder

    if args.seed is not None or args.resume is not None or args.video:
        raise ConfigError("--seeds trains (or finishes) one run per seed: drop --seed, --resume and --video "
                          "(render a run afterwards)")
    if args.config is None:
        raise ConfigError("give a CONFIG (a .toml file or a shipped name such as one_obstacle) with --seeds")
    path = resolve_config(args.config)
    seeds = parse_seeds(args.seeds)
    cpus = usable_cpus()
    pinned = TrainConfig.load(path, list(args.set)).threads  # the config's or --set's: 0 follows the free CPUs
    if pinned and args.jobs and min(args.jobs, len(seeds)) * pinned > cpus:
        raise ConfigError(f"--jobs {args.jobs} with threads = {pinned}: {min(args.jobs, len(seeds)) * pinned} torch "
                          f"threads on {cpus} CPUs oversubscribe them (each job slows badly); give --jobs x threads "
                          f"<= {cpus}, or drop --jobs")
    jobs = args.jobs or min(len(seeds), max(1, cpus // pinned) if pinned else cpus)
    parent = Path(args.out) if args.out else Path("runs")
    threads = [] if pinned else [f"threads={threads_per_job(jobs)}"]
    calls = []
    for seed in seeds:
        config = TrainConfig.load(path, list(args.set) + threads + [f"seed={seed}"])
        run_dir = parent / f"{path.stem}-seed{seed}"
        describe_folder(run_dir, config)  # a run of another config there: refused before any seed trains
        calls.append((config, run_dir))
    print(f"training {config.env_id} ({config.algo}, {config.epochs} epochs), seeds {', '.join(map(str, seeds))}, "
          f"{jobs} at a time, into {parent}/{path.stem}-seed<N>", file=sys.stderr)
    run_pool(train_run, calls, jobs, on_done=lambda call, run: print(f"done: {run}/policy.pt", flush=True))
    return 0


def _print_rows(rows: list[dict], keys: list[str]) -> None:
    print("  ".join(f"{k:>14}" for k in keys))
    for row in rows:
        cells = []
        for k in keys:
            v = row.get(k, "")
            cells.append(f"{v:>14.4f}" if isinstance(v, float) else f"{v!s:>14}")
        print("  ".join(cells))


def _write_json(obj, path: str) -> None:
    out = Path(path)
    write_json(obj, out)
    print(f"wrote {out}")


def _cmd_eval(args: argparse.Namespace) -> int:
    from mjrisk.experiments.evaluation import evaluate_policy
    from mjrisk.plan.planner import Planner

    if (args.run is None) == (args.pretrained is None):
        raise ValueError("give a run directory / policy.pt, or --pretrained NAME (one of them)")
    if args.json:
        check_output_file(args.json, "--json")  # before minutes of evaluation, not after
    planner = Planner.load(args.run) if args.run is not None else Planner.pretrained(args.pretrained)
    if args.maze_map is not None:  # a map-conditioned policy only; it says so otherwise
        planner.use_maze(_read_map(args.maze_map), start=args.start, goal=args.goal)
    elif args.start is not None or args.goal is not None:
        raise ValueError("--start and --goal place the start and goal on --maze-map FILE (a map-conditioned policy "
                         "plans on it); give the map too")
    elif planner.map_conditioned:
        _say_drawn_map(planner)
    certify = None if args.certify == "none" else args.certify
    print(f"evaluating {planner.env_id} at Delta {args.deltas}: a plan, {args.repeats} timed repeats and "
          f"{args.rollouts} closed-loop executions each ...", file=sys.stderr)

    def progress(row: dict) -> None:
        print(f"  Delta {row['delta']:g}: {row['certification']}, distance {row['distance']:.3f}, "
              f"{row['plan_time_s']:.3f} s a plan, closed loop {row['risk_closed_loop']:.3f}", file=sys.stderr,
              flush=True)

    rows = evaluate_policy(planner, args.deltas, repeats=args.repeats, rollouts=args.rollouts, seed=args.seed,
                           certify=certify, ceiling=args.ceiling, on_row=progress, max_steps=args.steps)
    for row in rows:  # mark every risk above its bound
        row["over_bound"] = ",".join(k for k in ("risk", "risk_exact", "risk_closed_loop")
                                     if row.get(k, 0.0) > row["delta"]) or "-"
    _print_rows(rows, ["delta", "certification", "conditioned_delta", "success", "distance", "plan_time_s",
                       "risk", "risk_exact", "risk_closed_loop", "risk_closed_loop_se", "over_bound"])
    for row in rows:
        if row["reason"]:
            print(f"Delta {row['delta']:g}: {row['certification']}: {row['reason']}")
    print("risk: the paper-way state risk 1 - prod(1 - r_b) of the plan's states, 500-sample Monte Carlo r_b; "
          "risk_exact: the same with the closed-form r_b; risk_closed_loop: the fraction of noisy executions "
          "whose swept disc touches a wall anywhere on the way (a larger measure: touches between states count); "
          "over_bound names the columns above Delta.")
    print({"state": "certify=state: a certified row's risk_exact <= Delta is the certificate; risk may exceed it "
                    "by Monte Carlo noise, and risk_closed_loop is another measure, which it does not bound.",
           "closed_loop": "certify=closed_loop: a certified row's risk_closed_loop is bounded (95 %, for the "
                          "search) on the certificate's own executions; the column is fresh ones, within Delta "
                          "up to their standard error.",
           "none": "certify=none: the raw policy's plans; nothing is certified."}[args.certify])
    if args.json:
        _write_json({"env": planner.env_id, "policy": str(args.run or f"pretrained:{args.pretrained}"),
                     "maze": planner.maze.to_dict(), "rows": rows}, args.json)
    return 0


def _where(maze) -> str:
    """A map in a line: its name, size, start and goal."""
    return (f"{maze.name}, {maze.shape[0]} x {maze.shape[1]} cells, start ({maze.start[0]:.3f}, {maze.start[1]:.3f}), "
            f"goal ({maze.goal[0]:.3f}, {maze.goal[1]:.3f})")


def _say_drawn_map(planner) -> None:
    """On stderr: which map a map-conditioned planner given no ``--maze-map`` plans on."""
    from mjrisk.plan.planner import DRAWN_MAP_SEED

    print(f"{planner.env_id} plans on any map; without --maze-map, on the one its env draws with seed "
          f"{DRAWN_MAP_SEED}: {_where(planner.maze)}", file=sys.stderr)


def _read_movers(name: str) -> list:
    """The ``[[movers]]`` tables of the TOML file ``--movers FILE`` (a regular file of UTF-8 text, bounded in size,
    read as data, never code) and checked ([`mjrisk.sim.movers.movers_from_config`][])."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    from mjrisk.learn.config import read_maze_file
    from mjrisk.sim.movers import movers_from_config

    text = read_maze_file(name, source="", key="--movers", kind="a movers file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"--movers {name!r}: not a TOML file ({err})") from None
    if set(data) != {"movers"}:
        raise ValueError(f"--movers {name!r}: the file holds [[movers]] tables and nothing else, got keys "
                         f"{sorted(data)}")
    movers_from_config(data["movers"])  # a MoverError (a ValueError) names movers[i].key
    return data["movers"]


def _read_map(name: str) -> str:
    """The text of ``--maze-map FILE`` (a regular file of UTF-8 text, bounded in size)."""
    from mjrisk.learn.config import read_maze_file

    return read_maze_file(name, source="", key="--maze-map")


DEFAULT_IRA_ENV = "mjrisk/OneObstacle-Point-v0"


def _cmd_ira(args: argparse.Namespace) -> int:
    from mjrisk.envs.registration import env_kwargs
    from mjrisk.experiments.evaluation import evaluate_ira

    env_data = {}
    if args.policy is not None:  # the map (and its start and goal) of a trained run
        from mjrisk.plan.planner import Planner

        if args.maze_map is not None or args.env != DEFAULT_IRA_ENV:
            raise ValueError("--policy: IRA plans on the policy's own map; drop --env and --maze-map")
        planner = Planner.from_spec(args.policy)
        args.env, env_data = planner.env_id, {k: v for k, v in planner.env_kwargs.items() if k != "risk_noise_std"}
        noise = {"risk_noise_std": float(planner.meta["risk_noise_std"])}  # IRA plans for the policy's noise
        if planner.map_conditioned:  # the map the policy plans on, never the env's placeholder
            maze = planner.maze
            env_data = {"maze_map": maze.to_ascii(), "start": maze.start, "goal": maze.goal}
            print(f"IRA on the map {args.policy} plans on: {_where(maze)}", file=sys.stderr)
    _check_env_id(args.env)
    if args.policy is None:
        _check_map_flag(args.env, args.maze_map)
    if "-Point-" not in args.env:
        raise ValueError(f"--env {args.env}: IRA plans for the point mass only (a *-Point-v0 id)")
    if args.json:
        check_output_file(args.json, "--json")
    from mjrisk.envs.registration import draws_maps

    if draws_maps(args.env) and args.policy is None and args.maze_map is None:
        raise ValueError(f"--env {args.env} draws a new map every episode, and IRA plans on one: give --maze-map "
                         "FILE (the map it plans on), or --policy pretrained:RandomMaze-Point for the map that "
                         "policy plans on")
    if args.maze_map is not None:
        env_data["maze_map"] = _read_map(args.maze_map)
    for key in ("start", "goal"):
        if getattr(args, key) is not None:
            env_data[key] = tuple(getattr(args, key))
    env_data = env_kwargs(args.env, **env_data)  # a Maze-* id needs a map; a shipped one takes none
    if args.policy is not None:
        env_data |= noise
    print(f"IRA on {args.env}: solving MILPs (iterative risk allocation) for Delta {args.deltas}, {args.repeats} "
          "timed repeats each ...", file=sys.stderr)
    def progress(row: dict) -> None:
        done = f"{row['status']}, {row['iterations']} iterations" + (
            f", distance {row['distance']:.3f}, {row['plan_time_s']:.3f} s a plan" if "distance" in row else "")
        print(f"  Delta {row['delta']:g}: {done}", file=sys.stderr, flush=True)

    rows = evaluate_ira(args.env, args.deltas, repeats=args.repeats, rollouts=args.rollouts, seed=args.seed,
                        n_waypoints=args.waypoints, alpha=args.alpha, max_iter=args.max_iter,
                        time_limit=args.time_limit, env_kwargs=env_data, on_row=progress)
    _print_rows(rows, ["delta", "status", "iterations", "distance", "plan_time_s", "risk", "risk_exact",
                       "risk_closed_loop"])
    if args.json:
        _write_json({"env": args.env, "rows": rows}, args.json)
    return 0 if all(r["status"] == "optimal" for r in rows) else 1


def _cmd_plan(args: argparse.Namespace) -> int:
    """``mjrisk plan``: the classical planner (no training) on a map, optionally among movers, certified."""
    from mjrisk.sim.maze import MAPS, Maze

    if args.out is not None:
        check_output_file(args.out, "--out")
    if args.maze_map in MAPS:
        from mjrisk.sim.maze import get_maze

        maze = get_maze(args.maze_map)
        maze = maze if args.start is None and args.goal is None else maze.with_points(
            tuple(args.start or maze.start), tuple(args.goal or maze.goal))
    else:
        maze = Maze.from_ascii(_read_map(args.maze_map), name=Path(args.maze_map).stem,
                               start=None if args.start is None else tuple(args.start),
                               goal=None if args.goal is None else tuple(args.goal))
    movers = None
    if args.movers is not None:
        movers = _place_movers(args, _read_movers(args.movers), maze)
    kwargs = dict(sigma=args.sigma, cells_per_step=args.cells_per_step)
    if args.certify == "closed_loop":
        from mjrisk.plan.tracked import certify_tracked

        found = certify_tracked(maze, args.delta, movers=movers, rollouts=args.rollouts, seed=args.seed, **kwargs)
    elif movers is not None:
        from mjrisk.plan.spacetime import plan_spacetime

        found = plan_spacetime(maze, args.delta, movers, **kwargs)
    else:
        from mjrisk.plan.lattice import plan_lattice

        found = plan_lattice(maze, args.delta, **kwargs)
    print(f"on {_where(maze)}" + ("" if movers is None else f", among {len(movers.specs)} movers"))
    print(found)
    if args.out is not None and args.out.lower().endswith(".png"):
        import gymnasium as gym

        import mjrisk  # noqa: F401  (registers the ids)
        from mjrisk.envs.rendering import caption, write_image

        plan = found.plan
        env = gym.make("mjrisk/Maze-Point-v0", maze_map=maze.to_ascii(), start=maze.start, goal=maze.goal,
                       render_mode="rgb_array", width=args.width, height=args.height,
                       **({} if args.movers is None else {"movers": _read_movers(args.movers)}))
        env.reset(seed=args.seed, options=None if movers is None else {"movers": movers})
        risk = f"{plan.measure} risk {plan.risk:.3f}" if plan.certified else plan.status
        frame = caption(env.unwrapped.render_path(plan.positions), f"lattice: Delta {plan.delta:g}  {plan.status}  "
                        f"{risk}  distance {plan.distance:.2f}")
        env.close()
        print(f"wrote {write_image(frame, args.out)}")
    elif args.out is not None:
        found.plan.save(args.out)
        print(f"wrote {args.out}")
    return 0 if found.plan.certified else 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mjrisk.experiments.reproduce import reproduce
    from mjrisk.learn.cpu import usable_cpus

    ray = args.address if args.address else "local" if args.ray else None
    jobs = args.jobs if args.jobs or ray is not None else usable_cpus()  # Ray: the cluster's CPUs by default
    out = reproduce(args.out, quick=args.quick, jobs=jobs, ray=ray)
    print(f"wrote the tables, calibration, figures and videos into {out}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mjrisk.experiments.sweep import parse_grid, parse_seeds, sweep

    grid, seeds = parse_grid(args.grid), parse_seeds(args.seeds)

    out = sweep(args.config, grid, seeds, args.out, address=args.address, max_concurrent=args.max_concurrent,
                resume=args.resume, cpus_per_trial=args.cpus_per_trial)
    print(json.loads((out / "sweep.json").read_text())["table"], end="")
    print(f"wrote {out / 'sweep.csv'} and {out / 'sweep.json'}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import mjrisk  # noqa: F401  (registers the ids)
    from mjrisk.envs.rendering import record_rollout, write_image, write_video
    from mjrisk.plan.policies import POLICIES
    from mjrisk.risk.state import execution_risk

    _check_video_folder(args.out, "--out")
    tables = None if getattr(args, "movers", None) is None else _read_movers(args.movers)
    placed = None  # the movers a trained policy plans among
    kwargs = {"render_mode": "rgb_array", "width": args.width, "height": args.height}
    if tables is not None:
        kwargs["movers"] = tables
    if args.env is not None:
        _check_env_id(args.env)
        _check_map_flag(args.env, args.maze_map)
    if args.maze_map is not None:
        kwargs["maze_map"] = _read_map(args.maze_map)
    if args.steps is not None:  # the episode's TimeLimit (100 steps as registered) never cuts the rollout short
        kwargs["max_episode_steps"] = args.steps
    if args.policy in POLICIES:
        args.env = args.env or "mjrisk/OneObstacle-Point-v0"
        if args.maze_map is not None:  # a map without S / G takes its start and goal where the env is made
            kwargs |= {key: tuple(getattr(args, key)) for key in ("start", "goal") if getattr(args, key) is not None}
        env = gym.make(args.env, **kwargs)
        policy = POLICIES[args.policy](env.unwrapped, seed=args.seed)
    else:
        from mjrisk.plan.policies import TrainedPolicy

        if not args.policy.startswith("pretrained:") and not Path(args.policy).exists():
            from mjrisk.plan.planner import pretrained_names

            raise ValueError(f"--policy {args.policy!r}: not {', '.join(POLICIES)}, pretrained:NAME ("
                             f"{', '.join(pretrained_names())}) or a run folder / policy.pt that exists")
        certify = None if getattr(args, "certify", "state") == "none" else getattr(args, "certify", "state")
        from mjrisk.plan.planner import Planner

        maze_text = kwargs.pop("maze_map", None)
        planner = Planner.from_spec(args.policy)
        if maze_text is not None:  # a map-conditioned policy's map (a one-map policy refuses it by name)
            planner.use_maze(maze_text, start=args.start, goal=args.goal)
        placed = None if tables is None else _place_movers(args, tables, planner.maze)
        picture = args.out.lower().endswith(".png")  # the picture is the plan: --steps is its horizon
        policy = TrainedPolicy(planner, args.delta, certify=certify, start=args.start, goal=args.goal,
                               movers=placed, max_steps=args.steps if picture else None)
        sampled = policy.plan is not None and policy.plan.certified and policy.plan.sampled
        print(f"{args.policy} at Delta {args.delta}: {policy.status}"
              + (" (a plan sampled from the policy, executed by tracking its path)" if sampled else
                 f", executing with conditioned Delta' = {policy.delta:.4f}" if policy.status == "certified" else
                 " (the raw policy is shown, not presented as within the bound)" if certify else "")
              + (f"; {policy.plan.reason}" if policy.plan is not None and policy.plan.reason else ""))
        env_id = policy.planner.env_id if args.env is None else args.env
        if env_id != policy.planner.env_id:
            raise ValueError(f"the policy {args.policy} was trained on {policy.planner.env_id}; --env asks for "
                             f"{env_id} (drop --env to use the policy's)")
        if policy.planner.map_conditioned:
            kwargs["maze"] = policy.planner.maze  # the map it planned on
            if maze_text is None:
                _say_drawn_map(policy.planner)
        # no --steps: episodes as long as its plan's horizon (from the map's route; 100 on the shipped maps)
        kwargs.setdefault("max_episode_steps", policy.planner.horizon(args.start, args.goal))
        env = policy.planner.make_env(**kwargs)
        args.env = env_id
        label = "" if certify is None and policy.status == "uncertified" else \
            "certified" if policy.status == "certified" else "NOT certified" if certify else "raw (uncertified)"
    options = {k: v for k, v in (("start", args.start), ("goal", args.goal)) if v is not None}
    if args.policy not in POLICIES and placed is not None:
        options["movers"] = placed  # the episode starts among the movers the plan was made among
    if args.out.lower().endswith(".png") and args.policy not in POLICIES and placed is None:
        return _plan_picture(env, policy, args)  # among movers: the execution's last frame, their paths drawn
    frames, info, steps, risks = record_rollout(env, policy, seed=args.seed, max_steps=args.steps,
                                                delta=None if args.policy in POLICIES else args.delta,
                                                options=options or None,
                                                label="" if args.policy in POLICIES else label)
    env.close()
    if args.out.lower().endswith(".png"):  # the rollout's last frame: its whole trail
        out, what = write_image(frames[-1], args.out), f"step {steps} of the rollout"
    else:
        out, what = write_video(frames, args.out, fps=args.fps), f"{len(frames)} frames"
    print(f"{args.env}: {steps} steps, success={info['is_success']}, path length {info['path_length']:.2f}, "
          f"execution risk {execution_risk(risks):.3f}")
    print(f"wrote {out} ({what})")
    return 0


def _place_movers(args: argparse.Namespace, tables: list, maze):
    """The movers of ``tables`` placed (seeded by ``--seed``) on ``maze``, the map a trained policy plans on, away
    from the start and goal."""
    import numpy as np

    from mjrisk.sim.movers import Movers

    start = maze.start if args.start is None else tuple(args.start)
    goal = maze.goal if args.goal is None else tuple(args.goal)
    movers = Movers.from_config(tables)
    movers.reset(np.random.default_rng([0x6D6F76, args.seed]), maze, avoid=(start, goal), avoid_radius=1.2)
    return movers


def _plan_picture(env, policy, args: argparse.Namespace) -> int:
    """``render --out FILE.png`` of a trained policy: its plan for ``--delta`` drawn on the map it was planned on,
    captioned with Delta, the certificate's verdict, the risk (and its measure) and the distance."""
    from mjrisk.envs.rendering import caption, write_image

    plan = policy.plan if policy.plan is not None else policy.planner.plan(
        start=args.start, goal=args.goal, delta=args.delta, certify=None, max_steps=getattr(args, "steps", None))
    env.reset(seed=args.seed, options={"start": tuple(plan.positions[0]), "goal": plan.goal})
    risk = f"{plan.measure} risk {'>= ' if plan.risk_stopped else ''}{plan.risk:.3f}"
    text = f"Delta {plan.delta:g}  {plan.status}  {risk}  distance {plan.distance:.2f}"
    frame = caption(env.unwrapped.render_path(plan.positions), text)
    env.close()
    out = write_image(frame, args.out)
    print(f"{args.env}: {plan}")
    print(f"wrote {out} (the plan on {plan.maze.name if plan.maze is not None else args.env})")
    return 0


class _Parser(argparse.ArgumentParser):
    """Usage errors are one line naming the argument (``--help`` shows the usage), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_points(p: argparse.ArgumentParser, *, start: str, goal: str) -> None:
    """``--start X Y`` and ``--goal X Y`` with their help texts."""
    for flag, text in (("--start", start), ("--goal", goal)):
        p.add_argument(flag, type=_finite, nargs=2, default=None, metavar=("X", "Y"), help=text)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjrisk", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list the shipped mazes, vehicles and environment ids")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("train", help="train risk-conditioned (or plain) SAC from a TOML config")
    p.add_argument("config", nargs="?", default=None,
                   help="a .toml file, or a shipped config name (one_obstacle, two_rooms_dubins, ...)")
    p.add_argument("--seed", type=_seed, default=None, help="overrides the config's seed")
    p.add_argument("--out", default=None,
                   help="run directory (default runs/<config>-seed<N>); with --seeds, the folder of the runs. A "
                        "folder holding this config's run goes on: resumed from its checkpoint, or started again "
                        "where it stopped before the first")
    p.add_argument("--seeds", default=None, metavar="SEEDS",
                   help="train several seeds, a range 0-2 or a list 0,3,5, each into <out>/<config>-seed<N> "
                        "(--out default runs), --jobs at a time")
    p.add_argument("--jobs", type=_count(256), default=None,
                   help="with --seeds: runs at once, each in its own process (default: the CPUs, at most one "
                        "per seed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (TOML syntax), repeatable")
    p.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="continue the run in RUN_DIR exactly; with --set epochs=N, extend it to N epochs (as if "
                        "trained for N from the start)")
    p.add_argument("--video", type=_video_path, default=None,
                   help="after training, write the policy's rollout video here (.mp4 or .gif)")
    p.add_argument("--delta", type=_bound, default=0.2, help="risk bound of the video's rollout")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("eval", help="score a trained policy: distance, planning time, paper-way and closed-loop risk")
    p.add_argument("run", nargs="?", default=None, help="run directory or policy.pt")
    p.add_argument("--pretrained", default=None, help="a policy shipped with mjrisk, e.g. OneObstacle-Point")
    p.add_argument("--deltas", type=_bound, nargs="+", default=[0.1, 0.2, 0.3], help="risk bounds in [0, 1]")
    p.add_argument("--repeats", type=_count(1000), default=20, help="planning-time repeats (median, after a warm-up)")
    p.add_argument("--rollouts", type=_count(MAX_ROLLOUTS), default=500, help="closed-loop Monte Carlo rollouts")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the Monte Carlo risk and closed-loop noise")
    p.add_argument("--certify", choices=["state", "closed_loop", "none"], default="state",
                   help="plan certification (default state: the plan's exact state risk <= Delta; closed_loop: a "
                        "Clopper-Pearson bound on closed-loop touches <= Delta, 95%% for the whole search; none: "
                        "the raw policy)")
    p.add_argument("--ceiling", type=_bound, default=None,
                   help="the largest bound a certification search may condition the policy on, above Delta where "
                        "the plan for Delta passes (default 1; 0: never above Delta)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows here (JSON)")
    p.add_argument("--steps", type=_count(MAX_STEPS), default=None, metavar="N",
                   help="the planner's max_steps: each rollout of the policy, and each closed-loop execution, takes "
                        "at most N steps (default: from the map, twice the shortest free route's length plus 20, at "
                        "least 100); a plan cut short says 'step limit reached' in its reason")
    p.add_argument("--maze-map", default=None, metavar="FILE",
                   help="a map-conditioned policy (RandomMaze-*) plans on this ASCII map, at its S and G (or "
                        "--start, --goal)")
    _add_points(p, start="with --maze-map: the start, where the map has no S (or in place of it)",
                goal="with --maze-map: the goal, where the map has no G (or in place of it)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("ira", help="plan with the IRA chance-constrained MILP baseline (point mass)")
    p.add_argument("--env", default=DEFAULT_IRA_ENV,
                   help="a point-mass environment id (see `mjrisk scenes`); mjrisk/Maze-Point-v0 with --maze-map")
    p.add_argument("--maze-map", default=None,
                   help="ASCII map file: for mjrisk/Maze-Point-v0, or the one map mjrisk/RandomMaze-Point-v0 keeps")
    _add_points(p, start="the start, where the map has no S",
                goal="the goal, where the map has no G")
    p.add_argument("--policy", default=None,
                   help="plan on the map of this trained run / policy.pt / pretrained:NAME (its start and goal)")
    p.add_argument("--deltas", "--delta", dest="deltas", type=_open_bound, nargs="+", default=[0.2],
                   help="risk bounds in (0, 1), as eval's --deltas")
    p.add_argument("--waypoints", type=_count(200), default=10, help="waypoints (steps) of the path")
    p.add_argument("--alpha", type=_open_bound, default=0.5, help="IRA's risk reallocation rate, in (0, 1)")
    p.add_argument("--max-iter", type=_count(1000), default=30, help="IRA iterations at most")
    p.add_argument("--time-limit", type=_positive_float, default=10.0, help="seconds per MILP")
    p.add_argument("--repeats", type=_count(1000), default=20, help="planning-time repeats (median)")
    p.add_argument("--rollouts", type=_count(MAX_ROLLOUTS), default=500, help="closed-loop Monte Carlo rollouts")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the Monte Carlo risk and closed-loop noise")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows here (JSON)")
    p.set_defaults(func=_cmd_ira)

    p = sub.add_parser("plan", help="plan with the classical risk-bounded planner (point mass, no training): "
                                    "certified, on any map, among movers too")
    p.add_argument("--maze-map", required=True, metavar="FILE",
                   help="an ASCII map file (# wall, . free, S start, G goal), or a shipped map's name")
    _add_points(p, start="the start, where the map has no S (or another)", goal="the goal, where the map has no G")
    p.add_argument("--delta", type=_open_bound, default=0.1, help="the risk bound, in (0, 1)")
    p.add_argument("--certify", choices=["state", "closed_loop"], default="state",
                   help="state: the plan's exact paper-way risk (among movers: each state at its time against their "
                        "predicted positions); closed_loop: the plan tracked in noisy executions, touches between "
                        "states counted, movers' motion drawn anew each time (Clopper-Pearson, 95 %%)")
    p.add_argument("--movers", default=None, metavar="FILE",
                   help="a TOML file of [[movers]] tables: plan among moving obstacles, placed by --seed")
    p.add_argument("--cells-per-step", type=_count(8), default=2,
                   help="lattice states per unit of a step (spacing 1/N): finer finds shorter plans, at N^4 the cost")
    p.add_argument("--sigma", type=_positive_float, default=0.5, help="the risk model's position noise std")
    p.add_argument("--rollouts", type=_count(MAX_ROLLOUTS), default=1000,
                   help="closed-loop executions per try (--certify closed_loop)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the movers' placement and the executions")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="write the plan: FILE.json (positions, actions, certificate, the map) or FILE.png (a picture)")
    p.add_argument("--width", type=_count(1024), default=480, help="picture width in pixels")
    p.add_argument("--height", type=_count(1024), default=480, help="picture height in pixels")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("reproduce", help="train (or reuse runs) and write the paper's tables, figures and videos")
    p.add_argument("--out", required=True, help="output folder (its runs/ are reused or resumed)")
    p.add_argument("--quick", action="store_true", help="reduced budgets: minutes, and every output says so")
    p.add_argument("--jobs", type=_count(256), default=None,
                   help="train this many runs at once, each in its own process with its share of the CPUs "
                        "(default: the CPUs this process may use; with Ray, as many as the cluster's CPUs)")
    p.add_argument("--ray", action="store_true",
                   help="train the runs as Ray tasks on this machine, one CPU each (mjrisk[ray]; with --jobs, at "
                        "most that many at once)")
    p.add_argument("--address", default=None,
                   help="train the runs as Ray tasks on this Ray cluster (HEAD:6379; mjrisk[ray])")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("sweep", help="train a grid of config values x seeds as Ray Tune trials (mjrisk[ray])")
    p.add_argument("config", help="a .toml file, or a shipped config name (one_obstacle, ...)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a config key and its values (TOML syntax), repeatable: the trials are every combination")
    p.add_argument("--seeds", default="0", help="seeds of each grid point: a range 0-2 or a list 0,3,5 (default 0)")
    p.add_argument("--out", required=True, help="the sweep's folder: trials/NAME run folders, sweep.csv, sweep.json")
    p.add_argument("--address", default=None,
                   help="join this Ray cluster (HEAD:6379); default: start Ray here with this machine's CPUs")
    p.add_argument("--max-concurrent", type=_positive_int, default=None, help="trials running at once, at most")
    p.add_argument("--cpus-per-trial", type=_positive_int, default=1, help="CPUs (and torch threads) of a trial")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: finished trials are kept")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("render", help="write a rollout video, rendered offscreen")
    p.add_argument("--env", default=None,
                   help="environment id (see `mjrisk scenes`); default: the policy's, or OneObstacle-Point")
    p.add_argument("--policy", default="straight",
                   help="random, straight, a trained run directory / policy.pt, or pretrained:NAME")
    p.add_argument("--delta", type=_bound, default=0.2, help="risk bound for a trained policy")
    p.add_argument("--certify", choices=["state", "closed_loop", "none"], default="state",
                   help="a trained policy acts with its certified plan's conditioning bound (default state; "
                        "none: the raw policy)")
    p.add_argument("--out", type=_output_path(*VIDEO_SUFFIXES, ".png"), default="rollout.mp4",
                   help="output video, .mp4 or .gif, in a folder that exists; .png: a still picture of the plan (a "
                        "trained policy: the map, the plan, Delta, the verdict and the risk) or of the rollout")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the episode (and of a random policy)")
    p.add_argument("--steps", type=_count(MAX_STEPS), default=None, metavar="N",
                   help="stop after N steps, or at the goal (the episode's 100-step limit does not apply; default: "
                        "the episode's end, 100 steps, and for a trained policy its plan's horizon, from the map: "
                        "twice the shortest free route's length plus 20, at least 100); with --out FILE.png a trained "
                        "policy plans with max_steps N")
    p.add_argument("--fps", type=_fps, default=4.0, help="frames per second, in [0.1, 240]")
    p.add_argument("--width", type=_count(4096), default=480,
                   help="frame width in pixels (at most 1024, the offscreen buffer)")
    p.add_argument("--height", type=_count(4096), default=480,
                   help="frame height in pixels (at most 1024, the offscreen buffer)")
    p.add_argument("--maze-map", default=None,
                   help="ASCII map file: for mjrisk/Maze-*-v0, the one map mjrisk/RandomMaze-*-v0 keeps, or the map a "
                        "map-conditioned policy plans on")
    _add_points(p, start="the episode's start (default: the map's)",
                goal="the episode's goal (default: the map's); a trained policy plans to it")
    p.add_argument("--movers", default=None, metavar="FILE",
                   help="a TOML file of [[movers]] tables (kind, shape, sizes, speeds, noise): moving obstacles, "
                        "placed by --seed; a trained policy plans among them (--certify closed_loop draws their "
                        "motion anew for every execution)")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym

    args = build_parser().parse_args(argv)

    def stop(signum, frame):  # a SIGTERM unwinds like Ctrl-C: temporaries removed, locks released, Ray stopped
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()  # only there can a handler be set
    previous = signal.signal(signal.SIGTERM, stop) if main_thread else None
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"mjrisk {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"mjrisk {args.command}: error: out of memory (a size asked for more than this machine has; lower "
              "the counts)", file=sys.stderr)
        return 2
    except (ValueError, KeyError, OSError, RuntimeError, ImportError, gym.error.Error) as err:
        message = err.args[0] if isinstance(err, KeyError) and err.args else err  # KeyError quotes its text
        print(f"mjrisk {args.command}: error: {message}", file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)  # main() called from Python leaves the caller's handler as it was


if __name__ == "__main__":
    sys.exit(main())
