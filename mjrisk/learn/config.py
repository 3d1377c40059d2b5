"""The training configuration: one typed, frozen dataclass, read from TOML (``training/*.toml``).

Every key is a field below, with its meaning in the field's docstring. Unknown keys and invalid values are
errors that name the key. ``mjrisk train CONFIG --set key=value`` overrides single keys (TOML syntax).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from mjrisk._io import shown
from mjrisk.limits import MAX_EPOCHS, MAX_EVAL_DELTAS, MAX_STEPS_PER_EPOCH, MIN_SIGMA

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DUAL_MEASURES = ("execution", "first_touch")
"""What a ``constraint = "dual"`` probe episode measures ([`TrainConfig.dual_measure`][])."""


class ConfigError(ValueError):
    """A configuration key is unknown or its value is invalid."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Risk-conditioned SAC (and plain SAC) training, with the paper's protocol as defaults."""

    env_id: str = "mjrisk/OneObstacle-Point-v0"
    """A registered mjrisk environment id: a shipped maze (``mjrisk/OneObstacle-Point-v0``, ...) or
    ``mjrisk/Maze-{Point,Dubins}-v0`` with a map of your own (``maze_map`` or ``maze_file``)."""
    maze_map: str = ""
    """The ASCII map of a ``mjrisk/Maze-*-v0`` run, inline (``#`` wall, ``.`` free, ``S`` start, ``G`` goal; a TOML
    multi-line string). Data, never code; the run's ``config.toml`` and ``policy.pt`` carry it. Beside a
    ``mjrisk/RandomMaze-*-v0`` id: the one map every episode keeps, seen through the same perception (a policy
    trained on it plans on other maps too)."""
    maze_file: str = ""
    """A text file holding the ASCII map instead of ``maze_map`` (relative to the config file's folder). It is read
    once, when the config is loaded, into ``maze_map``: a run's resolved config holds the map, not the path."""
    start: tuple[float, ...] = ()
    """The map's fixed start ``[x, y]`` where it has no ``S`` cell (with ``maze_map`` only)."""
    goal: tuple[float, ...] = ()
    """The map's goal ``[x, y]`` where it has no ``G`` cell (with ``maze_map`` only)."""
    maze_size: tuple[int, ...] = ()
    """``mjrisk/RandomMaze-*-v0``: the least and the largest side ``[lo, hi]`` of the maps drawn (empty: the env's
    default, `mjrisk.envs.random_maze.DEFAULT_SIZE`)."""
    maze_families: tuple[str, ...] = ()
    """``mjrisk/RandomMaze-*-v0``: the [`mjrisk.sim.mazegen`][] families the maps are drawn from (empty: the three
    of `FAMILIES`; any of `ALL_FAMILIES`)."""
    movers: tuple[dict, ...] = ()
    """Moving obstacles of every episode: ``[[movers]]`` tables (kind, shape, sizes, speeds, noise:
    `mjrisk.sim.movers.movers_from_config`), placed anew at each reset, seen through the rays and the tracker.
    Data, never code."""
    tracked_movers: int = 4
    """With ``movers``: the nearest movers the observation's tracker reports (offset, velocity, present; padded
    where fewer), `mjrisk.envs.movers`."""
    random_start: bool = True
    """Training episodes start at uniformly random free positions (evaluation always uses the fixed start)."""
    random_goal: bool = False
    """Training episodes draw their goal too (uniformly from the free space, reachable from the start, at least
    ``mjrisk.sim.maze.MIN_SEPARATION`` from it), so the policy serves any goal on the map; evaluation keeps the
    map's goal. Off: the policy is trained for the map's goal alone, and a plan asked for another says so."""
    risk_noise_std: float = 0.5
    """Per-axis std of the position uncertainty that defines the immediate risk (the paper's code: 0.5)."""
    process_noise_std: float = 0.0
    """Gaussian noise on the executed motion during training (the paper: none)."""
    risk_model: str = "state"
    """The immediate risk the critic learns: ``"state"`` (the paper's ``r_b(s')`` of each reached state, exact) or
    ``"swept"`` (``r(s, a)``: the step's motion under the risk noise touches a wall on the way, Monte Carlo
    MuJoCo capsules; what closed-loop execution measures, best with ``process_noise_std = risk_noise_std``)."""
    algo: str = "risk_sac"
    """``"risk_sac"``: risk critic and Delta-conditioned policy; ``"sac"``: plain SAC, no Delta, no risk term."""
    epochs: int = 200
    """Training epochs; each is ``steps_per_epoch`` exploration steps, ``updates_per_epoch`` updates, evaluation."""
    steps_per_epoch: int = 100
    """Environment steps collected per epoch."""
    updates_per_epoch: int = 100
    """Gradient updates per epoch."""
    warmup_steps: int = 100
    """Uniform random actions before the policy acts, and before the first update."""
    batch_size: int = 256
    """Transitions per gradient update."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of every network."""
    lr: float = 3e-4
    """Adam learning rate of the policy, the twin Q critics and the entropy temperature."""
    risk_lr: float = 1e-3
    """Adam learning rate of the risk critic."""
    gamma: float = 0.99
    """Discount of the return (the execution risk is not discounted)."""
    tau: float = 0.005
    """Polyak rate of the target networks."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions."""
    lambda_er: float = 10.0
    """Weight of the risk penalty ``lambda_er * ReLU(Q_er - Delta)`` in the policy loss (0 for plain SAC). The
    penalty is soft: it holds the bound only where lambda_er outweighs what the return gains by the extra risk.
    Measured on OneObstacle (``results/lambda_calibration.json``, 3 seeds each): the paper's 10 exceeded Delta
    in 16 of 24 (seed, Delta) pairs, 100 in none, at about 0.7 x Delta."""
    constraint: str = "penalty"
    """How the policy holds its bound: ``"penalty"`` (the paper's fixed ``lambda_er * ReLU(Q_er - Delta)``) or
    ``"lagrangian"`` (a state-wise multiplier ``lambda(s, Delta) * (Q_er - Delta)`` learned by dual ascent,
    starting at ``lambda_er``; `mjrisk.learn.sac`) or ``"dual"`` (multipliers ``lambda(Delta)`` over the bound,
    starting at ``lambda_er``, raised or lowered by the risk that probe episodes from the start measured;
    `mjrisk.learn.dual`)."""
    lagrange_lr: float = 3e-4
    """Adam learning rate of the multiplier network (``constraint = "lagrangian"``)."""
    lagrange_max: float = 100.0
    """Upper bound of the multiplier (``constraint = "lagrangian"`` or ``"dual"``): the largest exchange rate of risk
    for return."""
    dual_bins: int = 8
    """Knots of ``lambda(Delta)`` over [delta_low, delta_high] (``constraint = "dual"``)."""
    dual_lr: float = 1.0
    """Dual ascent rate (``constraint = "dual"``): each stratum's probes move its knots by up to ``dual_lr`` (the
    measured risk's relative excess over its aim, clipped to [-1, 1]; `mjrisk.learn.dual`)."""
    dual_aim: float = 1.0
    """The multipliers aim the probes' risk at ``dual_aim * Delta`` (``constraint = "dual"``; in (0, 1])."""
    dual_probes: int = 1
    """Probe episodes a stratum of the bound's range runs each epoch, at one bound drawn in it
    (``constraint = "dual"``); the knots move by the relative excess of their mean risk. The excess is clipped to
    [-1, 1], so from one probe the multipliers hold the probes' median risk near the aim, and where the probes'
    risks are skewed (most clear of the walls, a few touching one) the mean, which the bound is about, stays
    above it. The mean of more probes is less skewed and moves the fixed point toward the mean
    (`mjrisk.learn.dual`)."""
    dual_measure: str = "execution"
    """What a probe measures (``constraint = "dual"``): ``"execution"``, its execution risk
    ``1 - prod(1 - r_t)`` over the steps it took (the paper's risk measure), or ``"first_touch"`` (swept risk model,
    ``process_noise_std = risk_noise_std``): the sum of its steps' swept risks up to its first touch of a wall, an
    unbiased estimate of the probability that a noisy execution touches one, the closed-loop risk. The execution
    risk overestimates that: a probe goes on after a touch, and the product counts the risk of motions that start
    at the wall (`mjrisk.learn.trainer.evaluate_episode`)."""
    policy_average: int = 0
    """Export the average of the policy's weights over about the last ``policy_average`` epochs (moved once an
    epoch at the rate ``max(1 / policy_average, 1 / epoch)``: the running mean of every epoch so far until then);
    0 exports the last epoch's weights (the paper's). The evaluation episodes in ``progress.csv`` and the probes of
    ``constraint = "dual"`` run the last epoch's policy, the one the updates move."""
    risk_ensemble: int = 1
    """Risk critics trained side by side (independent initialisations, one batched forward); 1 is the paper's."""
    risk_pessimism: float = 0.0
    """``k`` of the pessimistic risk estimate ``mean + k * std`` over the ``risk_ensemble`` members that the
    policy sees (needs ``risk_ensemble >= 2`` when > 0)."""
    delta_low: float = 0.05
    """Lower end of the per-episode risk bound distribution U[delta_low, delta_high]."""
    delta_high: float = 0.4
    """Upper end of the per-episode risk bound distribution."""
    budget: str = "fixed"
    """``"fixed"``: the policy sees the episode's Delta; ``"remaining"``: the remaining budget (RiskBound)."""
    risk_target: str = "bootstrap"
    """Risk-critic target: ``"bootstrap"`` (r' + (1 - r') Q_er_target(s', a'), time-outs bootstrapping) or
    ``"mc"`` (risk-to-go computed backward over each finished episode, time-outs included). The default was
    chosen by measured calibration on OneObstacle (``benchmarks/calibrate_runs.py --key risk_target``, one seed
    each, Delta = 0.05 ... 0.40): bootstrap exceeded the bound at 2 of 8 Deltas (mean risk/Delta 1.00), mc at 4 of 8
    (mean risk/Delta 1.13), so bootstrap keeps the constraint more often at the same tightness."""
    target_entropy: float | None = None
    """Entropy target of the temperature tuning; ``None`` means ``-|A|``."""
    eval_deltas: tuple[float, ...] = (0.1, 0.2, 0.3)
    """Risk bounds of the deterministic evaluation episodes from the fixed start, each epoch (plain SAC: one)."""
    checkpoint_every: int = 20
    """Epochs between checkpoints (the last epoch always writes one)."""
    seed: int = 0
    """Seed of every random number generator (environment, buffer, networks, exploration)."""
    init_from: str = ""
    """Start from another run's networks instead of fresh ones (`mjrisk.learn.warm_start`): the run folder (or its
    ``checkpoint.pt``) of a run in the same environment with the same networks, whose policy, critics, risk
    critic and temperature this run starts from (not its multipliers, optimisers or buffer). ``{seed}`` stands
    for this run's seed; a relative path is relative to the folder that holds this run, so
    ``"two_rooms_dubins_dual-seed{seed}"`` names the sibling run of the same seed. Empty: fresh networks."""
    device: str = "cpu"
    """Where the networks, the replay buffer and the updates live: ``"cpu"`` or ``"cuda"`` (``"cuda:N"``). The
    environment steps on the CPU; the trainer synchronises with the device once per environment step (the
    action) and once per epoch (the losses), never within the updates. Results differ between devices."""
    threads: int = 0
    """torch intra-op threads. 0 (the default): before every epoch, the CPUs this process may use less those other
    processes kept busy during the last one (`mjrisk.learn.cpu`), so a busy machine slows training in proportion
    rather than stalling it; N >= 1: always N. Results do not depend on the count where MKL's strict
    reproducible mode is on (checked at start; otherwise auto keeps one count). A performance setting, not part
    of a run's identity: a run may be resumed or reused with another count ([`same_run`][])."""

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, values: dict[str, Any], *, source: str = "config", base: Path | None = None) -> TrainConfig:
        """``values`` checked key by key; a ``maze_file`` (relative to ``base``, default the working folder) is read
        into ``maze_map``."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {', '.join(unknown)}; known keys: {', '.join(fields)}")
        kwargs = {name: _coerce(name, fields[name], value, source) for name, value in values.items()}
        if kwargs.get("maze_file"):
            if kwargs.get("maze_map"):
                raise ConfigError(f"{source}: give maze_map or maze_file, not both")
            kwargs["maze_map"] = read_maze_file(kwargs.pop("maze_file"), base=base, source=source)
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, text: str, *, source: str = "config") -> TrainConfig:
        """The config that `to_toml` wrote (a run's ``config.toml``, a checkpoint's ``config``)."""
        try:
            values = tomllib.loads(text)
        except (tomllib.TOMLDecodeError, TypeError) as err:
            raise ConfigError(f"{source}: not valid TOML: {err}") from None
        return cls.from_dict(values, source=source)

    @classmethod
    def load(cls, path: str | Path, overrides: list[str] | None = None) -> TrainConfig:
        """Read a TOML file, then apply ``key=value`` overrides (values in TOML syntax; bare words are strings)."""
        path = Path(path)
        try:
            values = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path}: not valid TOML: {err}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not UTF-8 text, so not a TOML config") from None
        for item in overrides or []:
            key, sep, raw = item.partition("=")
            if not sep or not key.strip():
                raise ConfigError(f"--set {item!r}: expected key=value")
            values[key.strip()] = parse_value(raw.strip())
        return cls.from_dict(values, source=str(path), base=path.parent)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    def to_toml(self) -> str:
        lines = []
        for key, value in self.to_dict().items():
            if value is None:
                continue  # TOML has no null: an absent key means the default (None)
            lines.append(f"{key} = {toml_value(value)}")
        return "\n".join(lines) + "\n"

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def same_run(self, other: TrainConfig) -> bool:
        """Whether ``other`` describes the same run: every key equal except ``threads`` (a performance setting)."""
        return self.replace(threads=other.threads) == other

    def env_kwargs(self) -> dict[str, Any]:
        """The keywords beside ``env_id`` that make this run's map (`mjrisk.envs.registration.env_kwargs`)."""
        from mjrisk.envs.registration import env_kwargs

        return env_kwargs(self.env_id, maze_map=self.maze_map, start=self.start, goal=self.goal,
                          maze_size=self.maze_size, maze_families=self.maze_families)

    def mover_kwargs(self) -> dict[str, Any]:
        """The env keywords of the run's movers (none without ``movers``)."""
        return {"movers": [dict(t) for t in self.movers], "tracked_movers": self.tracked_movers} if self.movers \
            else {}

    @property
    def map_conditioned(self) -> bool:
        """Whether the run's policy perceives its map (``mjrisk/RandomMaze-*-v0``): one for any map, trained on
        maps drawn per episode or on the one ``maze_map``."""
        from mjrisk.envs.registration import draws_maps

        return draws_maps(self.env_id)

    @property
    def conditioned(self) -> bool:
        """Whether the networks take the risk bound as an input."""
        return self.algo == "risk_sac"


def configs_dir() -> Path:
    """The shipped experiment configs (``training/`` in the checkout, ``mjrisk/configs`` in the wheel)."""
    package = Path(__file__).resolve().parents[1]  # mjrisk/
    packaged = package / "configs"
    return packaged if packaged.is_dir() else package.parent / "training"


def resolve_config(name_or_path: str | Path) -> Path:
    """A config file path, or the shipped config of that name (``one_obstacle`` -> ``one_obstacle.toml``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = configs_dir() / f"{path.stem}.toml"
    if shipped.is_file() and path.suffix in ("", ".toml") and len(path.parts) == 1:
        return shipped
    names = ", ".join(sorted(p.stem for p in configs_dir().glob("*.toml")))
    raise ConfigError(f"no config {str(name_or_path)!r}: not a file, nor a shipped config ({names})")


#: The largest map file read (a 64 x 64 map, the largest mjrisk builds, is about 4 KiB).
MAX_MAZE_FILE_BYTES = 64 * 1024


def read_maze_file(name: str, *, base: Path | None = None, source: str = "config", key: str = "maze_file",
                   kind: str = "an ASCII map") -> str:
    """The text of the map file ``name`` (relative to ``base``): a regular file of UTF-8 text, read as data.
    Errors name ``source`` and ``key``, the argument that gave the file, and say it is not ``kind`` (another small
    text file read the same way: a movers file)."""
    what = f"{source}: {key} {name!r}" if source else f"{key} {name!r}"
    path = Path(name) if base is None or Path(name).is_absolute() else base / name
    if not path.is_file():
        raise ConfigError(f"{what}: {path} is not a regular file")
    with open(path, "rb") as f:
        raw = f.read(MAX_MAZE_FILE_BYTES + 1)
    if len(raw) > MAX_MAZE_FILE_BYTES:
        raise ConfigError(f"{what}: larger than {MAX_MAZE_FILE_BYTES} bytes, so not {kind}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what}: not UTF-8 text, so not {kind}") from None


def parse_value(raw: str) -> Any:
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def toml_value(value: Any) -> str:
    """``value`` (a config value) in TOML syntax, as ``--set KEY=VALUE`` and ``config.toml`` take it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string: quotes, backslashes, controls escaped
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (the keys of a mover's table are bare words)
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _coerce(name: str, field: dataclasses.Field, value: Any, source: str) -> Any:
    kind = field.type if isinstance(field.type, str) else str(field.type)

    def bad(expected: str) -> ConfigError:
        return ConfigError(f"{source}: {name} must be {expected}, got {value!r}")

    if kind.startswith("tuple[dict"):  # tables of plain values, checked by their reader
        if not (isinstance(value, (list, tuple)) and all(isinstance(v, dict) for v in value)):
            raise bad("a list of tables ([[movers]])")
        from mjrisk.sim.movers import MoverError, movers_from_config

        try:
            movers_from_config(list(value))
        except MoverError as err:
            raise ConfigError(f"{source}: {err}") from None
        return tuple(dict(v) for v in value)

    if kind.startswith("tuple"):
        if not isinstance(value, (list, tuple)):
            raise bad("a list")
        if "str" in kind:
            if not all(isinstance(v, str) for v in value):
                raise bad("a list of strings")
            return tuple(value)
        inner = "int" if "int" in kind else "float"
        return tuple(_number(name, v, inner, source) for v in value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if kind == "int":
        return _number(name, value, "int", source)
    if kind == "float":
        return _number(name, value, "float", source)
    if kind == "float | None":
        return None if value is None else _number(name, value, "float", source)
    raise AssertionError(f"unhandled config type {kind} for {name}")  # pragma: no cover


def _number(name: str, value: Any, kind: str, source: str) -> int | float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{source}: {name} must be a number, got {value!r}")
    if kind == "int":
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{source}: {name} must be an integer, got {value!r}")
        return int(value)
    return float(value)


def _validate(c: TrainConfig) -> None:
    def need(ok: bool, key: str, what: str) -> None:
        if not ok:
            raise ConfigError(f"{key} {what}, got {shown(getattr(c, key))}")

    import gymnasium as gym

    from mjrisk.envs.registration import env_ids, register_envs

    register_envs()

    need(c.env_id in env_ids() and c.env_id in gym.registry, "env_id",
         f"must be an environment mjrisk registers ({', '.join(env_ids())})")
    try:
        c.env_kwargs()
    except ValueError as err:
        raise ConfigError(str(err)) from None
    need(c.algo in ("risk_sac", "sac"), "algo", "must be 'risk_sac' or 'sac'")
    need(c.budget in ("fixed", "remaining"), "budget", "must be 'fixed' or 'remaining'")
    need(c.risk_target in ("bootstrap", "mc"), "risk_target", "must be 'bootstrap' or 'mc'")
    need(c.risk_model in ("state", "swept"), "risk_model", "must be 'state' or 'swept'")
    need(c.constraint in ("penalty", "lagrangian", "dual"), "constraint", "must be 'penalty', 'lagrangian' or 'dual'")
    for key in ("lagrange_lr", "lagrange_max", "dual_lr"):
        need(math.isfinite(getattr(c, key)) and getattr(c, key) > 0, key, "must be a finite number > 0")
    if c.constraint == "lagrangian" and c.conditioned:
        need(0.0 < c.lambda_er < c.lagrange_max, "lambda_er",
             f"(the initial multiplier) must be in (0, lagrange_max = {c.lagrange_max}) with constraint='lagrangian'")
    if c.constraint == "dual" and c.conditioned:
        need(c.lambda_er <= c.lagrange_max, "lambda_er",
             f"(the initial multiplier) must be <= lagrange_max = {c.lagrange_max} with constraint='dual'")
    need(c.dual_bins >= 1, "dual_bins", "must be an integer >= 1")
    need(c.policy_average >= 0, "policy_average", "must be an integer >= 0 (epochs; 0: no average)")
    need(0.0 < c.dual_aim <= 1.0, "dual_aim", "must be in (0, 1]")
    need(c.dual_probes >= 1, "dual_probes", "must be an integer >= 1")
    need(c.dual_measure in DUAL_MEASURES, "dual_measure", f"must be one of {', '.join(map(repr, DUAL_MEASURES))}")
    if c.dual_measure == "first_touch":
        need(c.risk_model == "swept", "dual_measure", "'first_touch' needs risk_model = 'swept' (the risk of a motion, "
             "which a touch ends)")
        need(c.process_noise_std == c.risk_noise_std, "dual_measure",
             f"'first_touch' needs process_noise_std = risk_noise_std (the swept risk's noise is the executed one's; "
             f"they are {c.process_noise_std} and {c.risk_noise_std})")
    need(c.risk_ensemble >= 1, "risk_ensemble", "must be an integer >= 1")
    need(math.isfinite(c.risk_pessimism) and c.risk_pessimism >= 0.0, "risk_pessimism", "must be a finite number >= 0")
    need(c.risk_pessimism == 0.0 or c.risk_ensemble >= 2, "risk_pessimism",
         "needs risk_ensemble >= 2 (a spread over members)")
    for key in ("epochs", "steps_per_epoch", "batch_size", "buffer_size", "checkpoint_every"):
        need(getattr(c, key) > 0, key, "must be > 0")
    need(c.epochs <= MAX_EPOCHS, "epochs", f"must be at most {MAX_EPOCHS:,}")
    for key in ("steps_per_epoch", "updates_per_epoch", "warmup_steps", "batch_size"):
        need(getattr(c, key) <= MAX_STEPS_PER_EPOCH, key, f"must be at most {MAX_STEPS_PER_EPOCH:,}")
    need(len(c.eval_deltas) <= MAX_EVAL_DELTAS, "eval_deltas", f"must hold at most {MAX_EVAL_DELTAS} bounds")
    for key in ("updates_per_epoch", "warmup_steps", "seed", "threads"):
        need(getattr(c, key) >= 0, key, "must be >= 0")
    need(c.seed < 2**63, "seed", "must be < 2**63 (torch's generators take 64-bit seeds)")
    need(c.device == "cpu" or c.device == "cuda" or (c.device.startswith("cuda:") and c.device[5:].isdigit()),
         "device", "must be 'cpu', 'cuda' or 'cuda:N'")
    need(len(c.hidden) > 0 and all(h > 0 for h in c.hidden), "hidden", "must be a non-empty list of sizes > 0")
    for key in ("lr", "risk_lr", "tau", "risk_noise_std"):
        need(math.isfinite(getattr(c, key)) and getattr(c, key) > 0, key, "must be a finite number > 0")
    need(c.risk_noise_std >= MIN_SIGMA, "risk_noise_std",
         f"must be >= {MIN_SIGMA:g} (below it the risk is a step the estimators do not resolve)")
    need(0.0 <= c.process_noise_std < math.inf, "process_noise_std", "must be >= 0")
    need(0.0 <= c.gamma <= 1.0, "gamma", "must be in [0, 1]")
    from mjrisk.limits import MAX_MOVERS

    need(0 <= c.tracked_movers <= MAX_MOVERS, "tracked_movers", f"must be in [0, {MAX_MOVERS}]")
    need(c.tau <= 1.0, "tau", "must be in (0, 1]")
    need(math.isfinite(c.lambda_er) and c.lambda_er >= 0.0, "lambda_er", "must be a finite number >= 0")
    need(0.0 <= c.delta_low <= 1.0, "delta_low", "must be in [0, 1]")
    need(0.0 <= c.delta_high <= 1.0, "delta_high", "must be in [0, 1]")
    need(c.delta_low <= c.delta_high, "delta_high", f"must be >= delta_low ({c.delta_low})")
    need(len(c.eval_deltas) > 0 and all(0.0 <= d <= 1.0 for d in c.eval_deltas), "eval_deltas",
         "must be a non-empty list of bounds in [0, 1]")
    need(c.target_entropy is None or math.isfinite(c.target_entropy), "target_entropy", "must be finite or absent")
