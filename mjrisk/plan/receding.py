"""Receding-horizon control: a planner re-solved in closed loop from what each execution observes.

[`receding_controller`][mjrisk.plan.receding.receding_controller] turns any planner that plans from a position and
the movers as they stand into a point-mass [`simulate`][mjrisk.plan.closed_loop.simulate] controller: every
``replan_every`` steps (steps 0, k, 2k, ...) each execution re-plans from its observed position and its observed
movers ([`observed_movers`][mjrisk.plan.receding.observed_movers]) and steers to the latest plan's next waypoint
(as [`waypoint_tracker`][mjrisk.plan.closed_loop.waypoint_tracker]). A re-plan that fails keeps the previous plan;
an execution with none yet stands still. The way chance-constrained MPC is used, and what
[`receding_horizon_ira`][mjrisk.plan.ira_movers.receding_horizon_ira] and
[`receding_horizon_spacetime`][mjrisk.plan.spacetime.receding_horizon_spacetime] are.

The budget. ``"remaining"``: each re-plan gets ``delta`` minus the risk the execution has spent, the shares of the
waypoints it has reached under the plans it tracked, so by Boole's bound the shares of a whole execution stay
within ``delta`` (what the closed-loop scorer measures is a union over the whole execution); the shares are as good
as each planner's forecast of the movers, and count touches at waypoints, not between them. ``"delta"``: ``delta``
every time: each plan is bounded, the execution is not. No bound is claimed for the execution by either: it is
scored by its executions, as every controller.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from mjrisk.plan.closed_loop import Controller
from mjrisk.sim.movers import Movers, MoversState, MoverState, Patrol

BUDGETS = ("remaining", "delta")


def observed_movers(movers: Movers, positions, velocities) -> Movers:
    """A one-copy [`Movers`][mjrisk.sim.movers.Movers] of ``movers``' specs on their map standing at the observed
    ``positions`` ``(M, 2)`` with the observed ``velocities`` ``(M, 2)`` (what
    [`simulate`][mjrisk.plan.closed_loop.simulate] shows a controller): a constant-velocity mover predicts along its
    velocity, a random walk ignores it, a patrol's phase is the nearest point of its loop (the velocity picks
    between segments that are as near)."""
    p = np.asarray(positions, dtype=np.float64).reshape(len(movers.specs), 2)
    v = np.asarray(velocities, dtype=np.float64).reshape(len(movers.specs), 2)
    states = [MoverState(p[k:k + 1], v[k:k + 1],
                         [_patrol_phase(spec.model, p[k], v[k])] if isinstance(spec.model, Patrol) else None)
              for k, spec in enumerate(movers.specs)]
    return Movers(movers.specs).placed(movers.maze, MoversState.of(states, 1))  # type: ignore[arg-type]


def _patrol_phase(model: Patrol, p: np.ndarray, v: np.ndarray) -> float:
    """The arc length along ``model``'s loop of an observed position ``p`` (the nearest point of the loop), the
    segment whose direction best matches the velocity ``v`` where several are as near (a loop that retraces a
    segment; with ``v = 0`` the first)."""
    a = np.array(model.waypoints)
    d = np.roll(a, -1, axis=0) - a
    seg = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])  # as Patrol's loop
    u = np.clip(((p - a) * d).sum(axis=1) / seg**2, 0.0, 1.0)
    dist = np.hypot(*(a + u[:, None] * d - p).T)
    near = np.flatnonzero(dist <= dist.min() + 1e-9)
    k = int(near[np.argmax((d[near] @ v) / seg[near])])
    return float(math.fmod(cum[k] + u[k] * seg[k], cum[-1]))


@dataclasses.dataclass(frozen=True)
class Replan:
    """What one re-plan gives [`receding_controller`][mjrisk.plan.receding.receding_controller]: its ``status``
    (the word ``ok`` where it planned), the ``waypoints`` to track ``(N + 1, 2)`` (the first where the execution
    stands, one per step after it) and each later waypoint's share of the risk ``(N,)`` (``None`` both, where it
    did not plan), and the planner's own ``result``."""

    status: str
    waypoints: np.ndarray | None = None
    shares: np.ndarray | None = None
    result: object = None

    @property
    def ok(self) -> bool:
        return self.waypoints is not None


@dataclasses.dataclass(frozen=True)
class Decision:
    """One decision of a receding-horizon controller for one execution: ``status`` of its re-plan (a plan that did
    not succeed keeps the previous one), the budget it had, its wall time (0 where it did not plan) and the
    planner's result (``None`` where none)."""

    execution: int
    step: int
    status: str
    budget: float
    solve_time_s: float
    result: object = None


@dataclasses.dataclass(frozen=True)
class RecedingHorizonController(Controller):
    """A [`Controller`][mjrisk.plan.closed_loop.Controller] with its log: ``solve_times`` (seconds, one per decision
    that planned, in order) and ``decisions`` ([`Decision`][mjrisk.plan.receding.Decision], every decision, skipped
    ones included); both grow over every [`simulate`][mjrisk.plan.closed_loop.simulate] it runs (clear them between
    runs to time one)."""

    solve_times: list[float] = dataclasses.field(default_factory=list)
    decisions: list[Decision] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class _Run:
    """One execution's state: the plan tracked (``None`` before the first success), the step it was made at, the
    share of the risk of each of its waypoints after the first ``(N,)`` and the risk spent so far."""

    plan: np.ndarray | None = None
    made_at: int = 0
    shares: np.ndarray | None = None
    spent: float = 0.0

    def reached(self, step: int) -> None:
        """Count the share of the waypoint reached at ``step`` (beyond the plan: its last one's)."""
        if self.plan is not None and step > 0:
            self.spent += float(self.shares[min(step - self.made_at, len(self.shares)) - 1])  # type: ignore[index]

    def action(self, pos: np.ndarray, step: int) -> np.ndarray:
        if self.plan is None:
            return np.zeros(2)  # no plan yet: stand still until a re-plan succeeds
        return np.clip(self.plan[min(step - self.made_at + 1, len(self.plan) - 1)] - pos, -1.0, 1.0)


def whole(value: object, name: str, low: int) -> int:
    """``value`` as an ``int`` at least ``low``, else a ``ValueError`` naming ``name``."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def receding_controller(replan: Callable[[np.ndarray, float, Movers | None], Replan], delta: float,
                        movers: Movers | None, *, replan_every: int, budget: str, name: str, description: str
                        ) -> RecedingHorizonController:
    """A point-mass controller that calls ``replan(position, budget, movers_now)`` for each execution every
    ``replan_every`` steps and tracks the plan it returns (the module docstring). ``movers``: the scene's (placed,
    one copy), for their specs and map (``None``: none; ``movers_now`` is then ``None``); ``budget``: one of
    `BUDGETS`; ``name``: what the controller is called in its errors, ``description`` the controller's. A budget
    spent to ``1e-9 delta`` or less keeps the plan without re-planning."""
    replan_every = whole(replan_every, "replan_every", 1)
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {', '.join(BUDGETS)}, got {budget!r}")
    specs = () if movers is None else movers.specs
    runs: dict[int, _Run] = {}
    solve_times: list[float] = []
    decisions: list[Decision] = []

    def decide(i: int, run: _Run, pos: np.ndarray, positions, velocities, step: int) -> None:
        left = delta - run.spent if budget == "remaining" else delta
        if left <= 1e-9 * delta:
            decisions.append(Decision(i, step, "skipped: the budget is spent", left, 0.0))
            return
        t0 = time.perf_counter()
        now = observed_movers(movers, positions, velocities) if specs else None  # type: ignore[arg-type]
        made = replan(pos, min(left, delta), now)
        elapsed = time.perf_counter() - t0
        solve_times.append(elapsed)
        decisions.append(Decision(i, step, made.status, left, elapsed, made.result))
        if made.ok:
            run.plan, run.made_at, run.shares = made.waypoints, step, made.shares

    def act(idx, pos, theta, speed, step, movers=None):
        if specs and movers is None:
            raise ValueError(f"the {name} controller observes the movers: pass movers= to simulate")
        if step == 0:
            runs.clear()  # a new simulate call
        out = np.zeros((len(idx), 2))
        for k, i in enumerate(np.asarray(idx).tolist()):
            run = runs.setdefault(i, _Run())
            run.reached(step)
            if step % replan_every == 0:
                decide(i, run, pos[k], *((movers[0][k], movers[1][k]) if specs else (None, None)), step)
            out[k] = run.action(pos[k], step)
        return out

    return RecedingHorizonController(act, "point", "tracker", description, rollouts=None, sees_movers=True,
                                     solve_times=solve_times, decisions=decisions)
