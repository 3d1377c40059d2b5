"""Closed loop: the policy (or any controller) executed under noise, all rollouts at once.

The paper-way risk scores the states of a planned path; a robot executes the plan with noise and sweeps the
space between states. [`simulate`][] executes a controller many times at once with the vehicles' kinematics
(numpy, no MuJoCo), and [`closed_loop_risk`][] measures the fraction of noisy executions whose swept disc
touches a wall ([`mjrisk.risk.swept.segments_touch_walls`][]), or, with ``swept=False``, that reach a state in
collision (what the paper-way risk measures). [`policy_controller`][] puts a trained planner in the loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from mjrisk.envs.wrappers import remaining_budget
from mjrisk.risk.state import ExactRisk
from mjrisk.risk.swept import segments_touch_walls
from mjrisk.sim.maze import Maze
from mjrisk.sim.mover_touch import vehicle_touches
from mjrisk.sim.vehicles import VEHICLE_TYPES, DubinsCar, PointMass


@dataclasses.dataclass(frozen=True)
class Rollouts:
    """What [`simulate`][] executed: ``R`` rollouts of at most ``T`` steps, all starting together."""

    positions: np.ndarray  # (R, T + 1, 2); a rollout's positions stay where it ended
    actions: np.ndarray  # (R, T, A) the controller's actions (0 after the rollout ended)
    steps: np.ndarray  # (R,) steps each rollout took
    touched: np.ndarray  # (R,) it touched a wall or a mover (and ended there)
    reached: np.ndarray  # (R,) it reached the goal region without touching
    stopped: bool = False  # every rollout was stopped once more than ``stop_touches`` had touched a wall
    touched_mover: np.ndarray | None = None  # (R,) of ``touched``, those that touched a mover (with movers)
    movers: np.ndarray | None = None  # (R, T + 1, M, 2) each rollout's movers, where simulated with movers


def simulate(maze: Maze, controller, *, start: Sequence[float], goal: Sequence[float], goal_radius: float,
             sigma: float, vehicle: str = "point", radius: float = 0.1, rollouts: int = 500, max_steps: int = 100,
             swept: bool = True, rng: np.random.Generator | None = None,
             stop_touches: int | None = None, movers=None) -> Rollouts:
    """Execute ``controller`` ``rollouts`` times from ``start``, all rollouts advancing together.

    Each step the ``controller(indices (L,), positions (L, 2), headings (L,), speeds (L,), step) -> actions (L, A)``
    acts on the ``L`` live rollouts; the vehicle moves by its kinematics plus a Gaussian displacement of std
    ``sigma`` per axis and step (as an environment's ``process_noise_std``; 0 for noise-free rollouts). A rollout
    ends at its first wall touch (exact swept-disc test; ``swept=False``: a reached state in collision), on
    reaching the goal region, or after ``max_steps``. With ``stop_touches``, every rollout stops as soon as more
    than that many have touched (a test that such a count decides need not run on; ``Rollouts.stopped``). A
    controller that says which vehicle it steers (``controller.vehicle``, as [`policy_controller`][] and
    [`waypoint_tracker`][] do) must steer ``vehicle``: a ``ValueError`` names the one to pass.

    ``movers``: a placed [`Movers`][mjrisk.sim.movers.Movers] (one copy: the scene's movers as they stand at the
    start). Every rollout starts from that state and draws its own motion from the movers' models (the same
    ``rng``), and ends at its first touch of a mover during a step as at a wall's (exact for the two linear
    motions of the step, [`mjrisk.sim.mover_touch.vehicle_touches`][]). A controller with ``sees_movers``
    gets each live rollout's movers as ``movers=(positions (L, M, 2), velocities (L, M, 2))``.
    """
    if vehicle not in ("point", "dubins"):
        raise ValueError(f"vehicle must be 'point' or 'dubins', got {vehicle!r}")
    made_for = getattr(controller, "vehicle", None)  # the controllers made here say which vehicle they steer
    if made_for is not None and made_for != vehicle:
        raise ValueError(f"the controller steers the {made_for!r} vehicle, but simulate was asked to move the "
                         f"{vehicle!r} one; pass vehicle={made_for!r}")
    sized = getattr(controller, "rollouts", None)
    if sized is not None and sized != rollouts:
        raise ValueError(f"the controller was made for {sized} executions, and simulate was asked for {rollouts}: "
                         f"make it for as many (planner.executor(plan, rollouts={rollouts})) or pass "
                         f"rollouts={sized}")
    rng = np.random.default_rng() if rng is None else rng
    pos = np.tile(np.asarray(start, dtype=np.float64), (rollouts, 1))
    car = DubinsCar
    theta, speed = np.full(rollouts, car.initial_theta), np.full(rollouts, car.initial_speed)
    live = np.ones(rollouts, dtype=bool)
    touched = np.zeros(rollouts, dtype=bool)
    reached = np.zeros(rollouts, dtype=bool)
    steps = np.zeros(rollouts, dtype=np.int64)
    path = np.empty((rollouts, max_steps + 1, 2))
    path[:, 0] = pos
    actions = np.zeros((rollouts, max_steps, 2))
    g = np.asarray(goal, dtype=np.float64)
    stopped = False
    scene = None if movers is None else _MoverRollouts(movers, rollouts, max_steps, radius)
    sees = scene is not None and getattr(controller, "sees_movers", False)
    for step in range(max_steps):
        idx = np.nonzero(live)[0]
        stopped = len(idx) > 0 and stop_touches is not None and int(touched.sum()) > stop_touches
        if len(idx) == 0 or stopped:
            path[:, step + 1:] = pos[:, None]
            if scene is not None:
                scene.hold(step)
            break
        if sees:
            a = controller(idx, pos[idx], theta[idx], speed[idx], step, movers=scene.now(idx))
        else:
            a = controller(idx, pos[idx], theta[idx], speed[idx], step)
        a = np.asarray(a, dtype=np.float64)
        if vehicle == "point":
            a = v = np.clip(a, PointMass.action_low, PointMass.action_high)
        else:
            a = np.clip(a, car.action_low, car.action_high)
            th = theta[idx] + a[:, 0]
            theta[idx] = np.arctan2(np.sin(th), np.cos(th))
            speed[idx] = np.clip(speed[idx] + a[:, 1], 0.0, car.max_speed)
            v = speed[idx, None] * np.stack([np.cos(theta[idx]), np.sin(theta[idx])], axis=1)
        new = pos[idx] + v + rng.normal(0.0, sigma, size=(len(idx), 2))
        hit = (segments_touch_walls(maze, pos[idx], new, radius) if swept
               else maze.disc_collides(new, radius))
        if scene is not None:
            hit = hit | scene.step(rng, step, idx, pos[idx], new)
        pos[idx] = new
        path[:, step + 1] = pos
        actions[idx, step] = a
        steps[idx] += 1
        touched[idx[hit]] = True
        done = ~hit & (np.hypot(new[:, 0] - g[0], new[:, 1] - g[1]) < goal_radius)
        reached[idx[done]] = True
        live[idx[hit | done]] = False
    if scene is None:
        return Rollouts(path, actions, steps, touched, reached, stopped)
    return Rollouts(path, actions, steps, touched, reached, stopped, touched_mover=scene.touched,
                    movers=scene.path)


class _MoverRollouts:
    """The movers of [`simulate`][]'s rollouts: ``rollouts`` copies of the scene's movers from their state now,
    each moving on its own draws; the touches of each rollout's vehicle, and each rollout's movers' path."""

    def __init__(self, movers, rollouts: int, max_steps: int, radius: float):
        from mjrisk.sim.movers import shape_arrays

        self.movers = movers.copies(rollouts)
        disc, sizes = shape_arrays([spec.shape for spec in movers.specs])
        self.disc = np.array(disc, dtype=bool)
        self.sizes = np.array(sizes, dtype=np.float64).reshape(-1, 2)
        self.radius = radius
        self.path = np.empty((rollouts, max_steps + 1, len(disc), 2))
        self.path[:, 0] = self.movers.positions
        self.touched = np.zeros(rollouts, dtype=bool)

    def now(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.movers.positions[idx], self.movers.velocities[idx]

    def step(self, rng: np.random.Generator, step: int, idx: np.ndarray, p0: np.ndarray, p1: np.ndarray
             ) -> np.ndarray:
        """Every copy one step on; whether each live rollout's vehicle (``p0 -> p1``) touched one of its movers."""
        before = self.movers.positions
        self.movers.step(rng)
        after = self.movers.positions
        self.path[:, step + 1] = after
        if not len(self.disc):
            return np.zeros(len(idx), dtype=bool)
        hit = vehicle_touches(p0, p1, before[idx], after[idx], self.disc, self.sizes, self.radius).any(axis=1)
        self.touched[idx[hit]] = True
        return hit

    def hold(self, step: int) -> None:
        """The rollouts ended at ``step``: their movers' path stays where it is."""
        self.path[:, step + 1:] = self.path[:, step:step + 1]


def closed_loop_risk(maze: Maze, controller, *, rollouts: int = 500, **kw) -> dict[str, float]:
    """The fraction of ``rollouts`` noisy executions ([`simulate`][], same arguments) that touch a wall, with
    its standard error. The evaluators pass the risk model's sigma, so the noise executed is the noise the risk
    bounds. ``swept=False`` tests the reached states only, which is what the paper-way risk measures; touches
    between states make the swept figure the larger one."""
    out = simulate(maze, controller, rollouts=rollouts, **kw)
    p = float(out.touched.mean())
    return {"risk_closed_loop": p, "risk_closed_loop_se": float(np.sqrt(p * (1 - p) / rollouts)),
            "touches": float(out.touched.sum()),
            "closed_loop_success": float(out.reached.mean()), "rollouts": float(rollouts)}


@dataclasses.dataclass(frozen=True)
class Controller:
    """A batched closed-loop controller, what `mjrisk.Planner.executor` returns and [`simulate`][] (and
    [`closed_loop_risk`][]) runs: ``controller(indices (L,), positions (L, 2), headings (L,), speeds (L,),
    step) -> actions (L, A)`` for the ``L`` rollouts still running (their indices among all), in the vehicle's
    action units. ``vehicle`` is the vehicle it steers (``"point"`` or ``"dubins"``; [`simulate`][] refuses
    another), ``kind`` what steers it (``"policy"``: a trained policy conditioned on a bound; ``"tracker"``: a
    waypoint tracker of a path) and ``description`` the same in words. ``rollouts``: the executions it keeps
    state for (a policy's remaining budgets; [`simulate`][] refuses another count), ``None`` for any."""

    act: Callable[..., np.ndarray]
    vehicle: str
    kind: str
    description: str
    rollouts: int | None = None
    sees_movers: bool = False  # it takes movers=(positions, velocities) of each live rollout (simulate's movers)

    def __call__(self, idx, pos, theta, speed, step, **seen) -> np.ndarray:
        return self.act(idx, pos, theta, speed, step, **seen)


def policy_controller(planner, delta, *, goal: Sequence[float], vehicle: str, rollouts: int,
                      exact: ExactRisk | None = None, generator=None, mean: np.ndarray | None = None,
                      observe=None, sees_movers: bool = False):
    """A [`simulate`][] controller that runs ``planner`` (a `mjrisk.Planner`) conditioned on ``delta``
    (one bound, or one per rollout ``(R,)``) for ``rollouts`` rollouts: its deterministic actions, or with a
    ``torch.Generator`` actions sampled from the policy's distribution, except for the rollouts that the mask
    ``mean`` ``(R,)`` marks, which take the deterministic action. A policy trained with ``budget =
    "remaining"`` sees each rollout's remaining budget, updated with the exact immediate risk ``exact`` of each
    state reached. ``observe(positions, headings, speeds, goal) -> (L, obs_dim)`` builds the observations (an
    env's [`batch_observation`][mjrisk.envs.env.MazeEnv.batch_observation]; default: the fixed-map envs' layout)."""
    remaining = np.broadcast_to(np.asarray(delta, dtype=np.float64), (rollouts,)).copy()
    g = np.asarray(goal, dtype=np.float64)
    follows_budget = planner.meta.get("budget") == "remaining"
    if follows_budget and exact is None:
        raise ValueError("a remaining-budget policy needs the exact risk estimator")

    def controller(idx, pos, theta, speed, step, movers=None):
        if follows_budget and step > 0:
            remaining[idx] = remaining_budget(remaining[idx], exact(pos))
        if observe is not None:
            obs = observe(pos, theta, speed, g) if movers is None else observe(pos, theta, speed, g, movers=movers)
        else:
            own = VEHICLE_TYPES[vehicle].observe_batch(pos, theta, speed)
            obs = np.concatenate([own, np.tile(g, (len(pos), 1))], axis=1)
        if generator is None:
            return planner.act(obs, remaining[idx])
        if mean is None or not mean[idx].any():
            return planner.sample(obs, remaining[idx], generator)
        rows, bounds = mean[idx], remaining[idx]
        actions = np.empty((len(idx), planner.meta["act_dim"]))
        actions[rows] = planner.act(obs[rows], bounds[rows])
        if not rows.all():  # the generator draws for the sampled rollouts alone, as it would without the others
            actions[~rows] = planner.sample(obs[~rows], bounds[~rows], generator)
        return actions
    bound = f"{float(np.min(delta)):.4g}" if np.ndim(delta) == 0 or np.ptp(delta) == 0 else "one bound per rollout"
    return Controller(controller, vehicle, "policy", f"the policy conditioned on Delta' = {bound}, steering to "
                      f"({g[0]:g}, {g[1]:g})", rollouts=rollouts, sees_movers=sees_movers)


def waypoint_tracker(waypoints: np.ndarray, vehicle: str = "point"):
    """A [`simulate`][] controller that steers to the next waypoint each step, within the action box: how a
    planned path (IRA's, the reference planner's, a sampled plan's) is executed in closed loop. ``waypoints``
    ``(T + 1, 2)`` from the start. The point mass moves by the difference; the car turns toward the waypoint and
    sets its speed to the distance, as far as one step's turn and acceleration allow. Noise-free, a path the
    vehicle can drive is followed exactly."""
    wp = np.asarray(waypoints, dtype=np.float64)
    if vehicle not in ("point", "dubins"):
        raise ValueError(f"vehicle must be 'point' or 'dubins', got {vehicle!r}")

    def tracker(idx, pos, theta, speed, step, **seen):
        d = wp[min(step + 1, len(wp) - 1)] - pos
        if vehicle == "point":
            return np.clip(d, -1.0, 1.0)
        dist = np.hypot(d[:, 0], d[:, 1])
        turn = np.arctan2(d[:, 1], d[:, 0]) - theta
        turn = np.where(dist > 1e-9, np.arctan2(np.sin(turn), np.cos(turn)), 0.0)  # standing still: keep heading
        accel = dist - speed
        return np.clip(np.stack([turn, accel], axis=1), DubinsCar.action_low, DubinsCar.action_high)
    return Controller(tracker, vehicle, "tracker", f"a tracker of {len(wp)} waypoints")
