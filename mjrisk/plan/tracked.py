"""Closed-loop certificates for the classical planners: a plan tracked in the loop, its touch probability bounded.

A lattice plan ([`mjrisk.plan.lattice`][], or among movers [`mjrisk.plan.spacetime`][]) keeps its bound under the
state measure. Executed, it is tracked: [`waypoint_tracker`][mjrisk.plan.closed_loop.waypoint_tracker] steers to
the plan's next state each step, on its clock, with the vehicle's noise (the risk model's sigma per axis and
step) and, among movers, a fresh draw of every mover's motion from its model in each execution; a touch of a
wall or a mover anywhere during a step counts ([`mjrisk.plan.closed_loop.simulate`][]). [`certify_tracked`][]
searches the bound the plan is made for, Delta' in ``[0, Delta]`` (0: the least-risk lattice path), with
[`mjrisk.plan.certify.search_conditioning`][], as the learned planner searches its conditioning: each try a
Clopper-Pearson test of the touches against Delta at level ``alpha / tries``, so the search as a whole presents a
plan whose touch probability exceeds Delta with probability at most ``alpha`` (conditional on the noise and the
movers' models). The shortest plan that passes is returned, ``measure="closed_loop"``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjrisk.plan.certify import (
    CERTIFIED,
    DEFAULT_ALPHA,
    DEFAULT_MAX_EVALS,
    NOT_CERTIFIED,
    Trial,
    clopper_pearson_upper,
    search_conditioning,
    search_tries,
)
from mjrisk.plan.closed_loop import simulate, waypoint_tracker
from mjrisk.plan.lattice import LatticePlan, plan_lattice
from mjrisk.plan.paths import distance_to_goal

#: Executions per try, by default.
DEFAULT_ROLLOUTS = 1000
#: Steps a tracked execution may take beyond the plan's, steering to its last state (the goal circle).
EXTRA_STEPS = 20
#: The search's finest bracket, as a fraction of Delta (as the learned planner's, `SEARCH_RESOLUTION`).
RESOLUTION = 1.0 / 16.0


def certify_tracked(maze, delta: float, *, movers=None, start=None, goal=None, rollouts: int = DEFAULT_ROLLOUTS,
                    alpha: float = DEFAULT_ALPHA, max_evals: int = DEFAULT_MAX_EVALS, seed: int = 0,
                    sigma: float = 0.5, radius: float = 0.1, goal_radius: float | None = None,
                    **planner_kwargs) -> LatticePlan:
    """The shortest tracked lattice plan whose closed-loop touch probability is at most ``delta`` by a test at
    ``1 - alpha`` (module docstring): [`plan_lattice`][mjrisk.plan.lattice.plan_lattice] on the static map, or
    [`plan_spacetime`][mjrisk.plan.spacetime.plan_spacetime] among ``movers`` (placed on ``maze``), each try
    tested on ``rollouts`` executions seeded by ``seed``. ``planner_kwargs`` go to the planner
    (``cells_per_step``, ``horizon``...). The plan's ``conditioned_delta`` is the bound it was planned for, its
    ``trials`` the search's tries; "no certified plan" where none passed, with the reason."""
    from mjrisk.plan.spacetime import plan_spacetime

    if isinstance(rollouts, bool) or not isinstance(rollouts, (int, np.integer)) or rollouts < 1:
        raise ValueError(f"rollouts must be a positive integer, got {rollouts!r}")
    if not (isinstance(alpha, float) and 0.0 < alpha < 1.0):
        raise ValueError(f"alpha must be a float in (0, 1), got {alpha!r}")
    t0 = time.perf_counter()
    kwargs = dict(start=start, goal=goal, sigma=sigma, radius=radius, goal_radius=goal_radius, **planner_kwargs)

    def plan_for(bound: float) -> LatticePlan:
        least = bound == 0.0
        if movers is None:
            return plan_lattice(maze, 1.0 if least else bound, least_risk=least, **kwargs)
        return plan_spacetime(maze, 1.0 if least else bound, movers, least_risk=least, **kwargs)

    search = dict(max_evals=max_evals, max_above=0, resolution=delta * RESOLUTION)
    level = alpha / search_tries(delta, **search)

    def evaluate(bound: float):
        found = plan_for(bound)
        plan = found.plan
        if not plan.success:
            return found, Trial(bound, 1.0, 1.0, False, rollouts=0)
        out = simulate(plan.maze, waypoint_tracker(plan.positions), start=plan.positions[0], goal=plan.goal,
                       goal_radius=plan.goal_radius, sigma=sigma, radius=radius, rollouts=int(rollouts),
                       max_steps=len(plan.positions) - 1 + EXTRA_STEPS,
                       rng=np.random.default_rng([seed, int(round(bound * 1e9))]), movers=movers)
        touches = int(out.touched.sum())
        upper = clopper_pearson_upper(touches, int(rollouts), level)
        return found, Trial(bound, touches / rollouts, upper, True, rollouts=int(rollouts))

    result = search_conditioning(evaluate, float(delta), **search,
                                 prefer=lambda found: distance_to_goal(found.plan.positions, found.plan.goal,
                                                                       found.plan.goal_radius))
    if result.certified:
        found, trial, status, why = result.candidate, result.trial, CERTIFIED, ""
    else:
        found, trial, status = plan_for(float(delta)), result.trials[0], NOT_CERTIFIED
        why = found.plan.reason or (f"no tracked plan passed its closed-loop test at any bound tried (the lowest "
                                    f"upper bound {min(t.risk_upper for t in result.trials):.4g})")
    plan = dataclasses.replace(found.plan, measure="closed_loop", risk=trial.risk, risk_upper=trial.risk_upper,
                               conditioned_delta=trial.conditioned_delta, status=status, trials=result.trials,
                               reason=why, wall_time_s=time.perf_counter() - t0, delta=float(delta))
    return dataclasses.replace(found, plan=plan)
