"""Certified plans: a plan presented as within the bound Delta is within it by a check, not by hope.

[`search_conditioning`][] finds a conditioning bound Delta' (in ``[0, Delta]``, and above Delta up to a ceiling
where the plan for Delta passes with room to spare) whose plan passes a risk test against Delta, in a bounded
number of tries. The tests (measures): ``"state"``, the plan's exact paper-way execution risk at most Delta; and
``"closed_loop"``, a Clopper-Pearson upper bound on the touch probability of the policy executed with Delta' in
the loop at most Delta, each test at level ``1 - alpha / (tries x stages)`` so the whole search holds ``alpha``.
What each promises, the retests and the early stops: ``docs/certified-planning.md`` ("How the search
certifies").
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
from collections.abc import Callable, Sequence
from typing import Any

MEASURES = ("state", "closed_loop")
CERTIFIED, NOT_CERTIFIED, UNCERTIFIED = "certified", "no certified plan", "uncertified"
DEFAULT_ALPHA = 0.05
DEFAULT_MAX_EVALS = 8
# A closed-loop try is retested on more executions where a touch probability 1 - RETEST_PLAUSIBLE lower
# confidence has not ruled out (about one standard error under the fraction seen) could pass (retest_stage).
RETEST_PLAUSIBLE = 0.16


def rollout_stages(rollouts: int, max_rollouts: int) -> list[int]:
    """The executions after each stage of a closed-loop test: ``rollouts``, ``2 rollouts``, ``4 rollouts``, ...
    capped at ``max_rollouts`` (``[rollouts]`` alone where ``max_rollouts <= rollouts``). Doubling: a stage
    that shows a close risk stops about where it first can (a coarser grid overshoots by more), and each
    stage more costs the tests little (Bonferroni spreads alpha over ``tries x stages``)."""
    stages = [rollouts]
    while stages[-1] < max_rollouts:
        stages.append(min(2 * stages[-1], max_rollouts))
    return stages


def _check_counts(touches: int, n: int, alpha: float) -> None:
    integers = all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in (touches, n))
    if not (integers and n > 0 and 0 <= touches <= n):
        raise ValueError(f"need integers 0 <= touches <= n and n > 0, got touches={touches!r}, n={n!r}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")


def clopper_pearson_upper(touches: int, n: int, alpha: float = DEFAULT_ALPHA) -> float:
    """The one-sided ``1 - alpha`` Clopper-Pearson upper bound on a probability after ``touches`` of ``n``
    independent trials: the ``Beta(1 - alpha; touches + 1, n - touches)`` quantile, 1 where ``touches = n``."""
    from scipy.stats import beta

    _check_counts(touches, n, alpha)
    if touches == n:
        return 1.0
    return float(beta.ppf(1.0 - alpha, touches + 1, n - touches))


def clopper_pearson_lower(touches: int, n: int, alpha: float) -> float:
    """The one-sided ``1 - alpha`` Clopper-Pearson lower bound on a probability after ``touches`` of ``n``
    independent trials: the ``Beta(alpha; touches, n - touches + 1)`` quantile, 0 where ``touches = 0``."""
    from scipy.stats import beta

    _check_counts(touches, n, alpha)
    if touches == 0:
        return 0.0
    return float(beta.ppf(alpha, touches, n - touches + 1))


def retest_stage(touches: int, done: int, stages: Sequence[int], delta: float, level: float,
                 plausible: float = RETEST_PLAUSIBLE) -> int | None:
    """The executions (a later entry of ``stages``) at which a closed-loop test that saw ``touches`` of ``done``
    executions should be retested, or ``None`` where no later stage can be expected to pass. A try is retested
    where a touch probability that its executions have not ruled out, their one-sided ``1 - plausible`` lower
    bound ([`clopper_pearson_lower`][]; about one standard error under the fraction seen), would pass at
    ``level`` with that many: the fraction seen is itself noisy, and a try whose 500 executions happen to touch
    more often than its true probability would otherwise never get the executions that could show it."""
    optimistic = clopper_pearson_lower(touches, done, plausible)
    for n in stages:
        if n > done and clopper_pearson_upper(round(optimistic * n), n, level) <= delta:
            return n
    return None


def decided_count(done: int, stages: Sequence[int], delta: float, level: float) -> int:
    """The most touches in ``done`` executions with which a closed-loop test against ``delta`` at ``level`` can
    still pass, or be retested at a later entry of ``stages`` ([`retest_stage`][]); -1 where none can. A try
    whose touches exceed it fails whatever its other executions do (touches only grow, and both rules are
    monotone in the count), so its executions may stop there: the same decision, sooner."""
    return _decided_count(int(done), tuple(int(n) for n in stages), float(delta), float(level))


@functools.lru_cache(maxsize=1024)
def _decided_count(done: int, stages: tuple[int, ...], delta: float, level: float) -> int:
    def undecided(k: int) -> bool:
        return (clopper_pearson_upper(k, done, level) <= delta
                or retest_stage(k, done, stages, delta, level) is not None)

    if undecided(done):
        return done
    lo, hi = -1, done  # undecided(lo) (vacuously at -1), not undecided(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if undecided(mid) else (lo, mid)
    return lo


@dataclasses.dataclass(frozen=True)
class Trial:
    """One try of the search: the plan drawn with conditioning bound ``conditioned_delta``, scored."""

    conditioned_delta: float
    risk: float  # under the measure: exact state risk, or the closed-loop touch fraction
    risk_upper: float  # what is tested against Delta: the risk itself (state) or its upper confidence bound
    reached_clear: bool  # the nominal plan reaches the goal, touching no wall on the way (Plan.success: the goal)
    rollouts: int = 0  # closed-loop executions behind ``risk`` (0 for the state measure)
    # Its touches exceeded the most with which the test could still pass or be retested (decided_count): the
    # executions stopped there, so ``risk`` and ``risk_upper`` are lower bounds (the try failed either way).
    stopped: bool = False

    def passes(self, delta: float) -> bool:
        return self.reached_clear and self.risk_upper <= delta


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """What [`search_conditioning`][] found: the chosen candidate (``None`` where no try passed), its trial,
    and every trial in the order tried."""

    candidate: Any
    trial: Trial | None
    trials: tuple[Trial, ...]

    @property
    def certified(self) -> bool:
        return self.trial is not None

    @property
    def monotone(self) -> bool:
        """Whether the tried risks never decrease as the conditioning bound grows (over the tries whose
        executions ran to the end: a stopped try's risk is a lower bound)."""
        ordered = sorted((t for t in self.trials if not t.stopped), key=lambda t: t.conditioned_delta)
        return all(a.risk <= b.risk for a, b in zip(ordered, ordered[1:]))


def _interpolate(lo: float, hi: float, risk_lo: float, risk_hi: float, delta: float) -> float:
    """The next try between a bound ``lo`` that passed and ``hi`` that failed: where the line through their
    tested risks crosses ``delta`` (regula falsi), kept within the middle half of ``[lo, hi]`` so that every
    try shrinks the bracket by at least a quarter, however the risk bends."""
    slope = risk_hi - risk_lo
    at = (delta - risk_lo) / slope if slope > 0.0 else 0.5
    return lo + min(max(at, 0.25), 0.75) * (hi - lo)


def _search_arguments(delta, ceiling, max_evals, max_above, resolution) -> tuple[float, float, int, float]:
    """[`search_conditioning`][]'s arguments, checked: ``(delta, ceiling, tries above delta, resolution)``."""
    if not (isinstance(max_evals, int) and max_evals >= 2):
        raise ValueError(f"max_evals must be an integer >= 2, got {max_evals!r}")
    delta = float(delta)
    ceiling = delta if ceiling is None else float(ceiling)
    if not delta <= ceiling <= 1.0:
        raise ValueError(f"ceiling must be in [delta = {delta}, 1], got {ceiling!r}")
    above = max_evals // 2 if max_above is None else max_above
    if not (isinstance(above, int) and above >= 0):
        raise ValueError(f"max_above must be an integer >= 0, got {max_above!r}")
    above = min(above, max_evals - 1)
    if not (isinstance(resolution, (int, float)) and not isinstance(resolution, bool) and resolution >= 0.0):
        raise ValueError(f"resolution must be a number >= 0, got {resolution!r}")
    return delta, ceiling, above, float(resolution)


def search_tries(delta: float, *, max_evals: int = DEFAULT_MAX_EVALS, max_above: int | None = None,
                 resolution: float = 0.0) -> int:
    """The most tries [`search_conditioning`][] makes with these arguments, whatever its tries find: below
    ``delta``, the tries to ``delta`` and ``0`` and the bisections until the bracket is no wider than
    ``resolution``; above it, ``delta`` and at most ``max_above``; never more than ``max_evals``. A caller that
    tests each try at level ``alpha / search_tries(...)`` holds the whole search to ``alpha`` (Bonferroni), and
    that is tighter than ``alpha / max_evals`` where the resolution ends the bisection first."""
    delta, _, above, resolution = _search_arguments(delta, None, max_evals, max_above, resolution)
    below, width = (2, delta) if delta > 0.0 else (1, 0.0)
    while below < max_evals and width > resolution * (1.0 + 1e-9):  # the search's own stopping rule
        below, width = below + 1, 0.5 * width
    return max(below, 1 + above)


def search_conditioning(evaluate: Callable[[float], tuple[Any, Trial]], delta: float, *,
                        ceiling: float | None = None, max_evals: int = DEFAULT_MAX_EVALS,
                        max_above: int | None = None, prefer: Callable[[Any], float] | None = None,
                        resolution: float = 0.0,
                        rescue: Callable[[Any, Trial], Trial | None] | None = None) -> SearchResult:
    """A conditioning bound in ``[0, ceiling]`` whose candidate passes against ``delta`` (``ceiling``: default
    ``delta``), with at most ``max_evals`` tries (at least 2).

    ``evaluate(d) -> (candidate, Trial)`` draws and scores the candidate for conditioning bound ``d``. The
    search tries ``delta`` itself first.

    - Where it fails, the search tries ``0`` (the most careful plan; when it fails too, there is no certified
      plan), then bisects between the largest bound that passed and the smallest that failed, until the
      bracket is no wider than ``resolution`` (default 0: until the tries run out). The planner's searches
      stop at ``delta / 16``: 500 noisy executions cannot tell apart bounds closer than that, and a state
      certificate's batch of sampled plans finds the plans that finer brackets would, so narrower brackets
      cost tries without choosing a better plan.
    - Where it passes and ``ceiling > delta``, the plan for ``delta`` may leave slack: a policy whose risk
      stays under its input can be conditioned higher and still pass. The search doubles the bound (capped
      at ``ceiling``) until a try fails, then narrows the bracket between the largest bound that passed and
      the smallest that failed where the line through their tested risks crosses ``delta``
      (`_interpolate`), with at most ``max_above`` tries above ``delta`` in all (default ``max_evals //
      2``, capped at ``max_evals - 1``): they can only shorten a plan that already passes, so they get part of
      the budget.

    ``rescue(candidate, trial) -> Trial | None``: where no try passed, the tries are offered to it in turn, the
    lowest tested risk first (the likeliest to pass); it may test one again (on more executions) and return the
    new trial, or ``None`` where it cannot, and the first new trial that passes ends the rescue. Tests again come
    after the search, not within it: they cost more than a try, and a search that certifies a plan without them
    does not need them.

    Of the tries that passed, the one that ``prefer(candidate)`` ranks lowest is returned (default: the
    largest conditioning bound; the planner prefers the shortest plan). Every try is a test against
    ``delta``, so a caller that makes each test at level ``alpha / search_tries(...)`` (with the same
    arguments) may return any of them.
    """
    delta, ceiling, above, resolution = _search_arguments(delta, ceiling, max_evals, max_above, resolution)
    tried: list[tuple[Any, Trial]] = []

    def passes(d: float) -> bool:
        tried.append(evaluate(d))
        return tried[-1][1].passes(delta)

    if passes(delta):
        lo, risk_lo, hi, risk_hi = delta, tried[0][1].risk_upper, None, None  # hi: the smallest bound that failed
        while lo < ceiling and len(tried) - 1 < above:
            if hi is None:  # double until a try fails
                step = min(ceiling, 2.0 * lo) if lo > 0.0 else ceiling
            else:
                step = _interpolate(lo, hi, risk_lo, risk_hi, delta)
            if passes(step):
                lo, risk_lo = step, tried[-1][1].risk_upper
            else:
                hi, risk_hi = step, tried[-1][1].risk_upper
    elif delta > 0.0 and passes(0.0):
        lo, hi = 0.0, delta
        while len(tried) < max_evals and hi - lo > resolution * (1.0 + 1e-9):  # halvings are not exact
            mid = 0.5 * (lo + hi)
            if passes(mid):
                lo = mid
            else:
                hi = mid
    if rescue is not None and not any(t.passes(delta) for _, t in tried):
        for i in sorted(range(len(tried)), key=lambda i: tried[i][1].risk_upper):
            again = rescue(*tried[i])
            if again is not None:
                tried[i] = (tried[i][0], again)
                if again.passes(delta):
                    break
    passing = [(c, t) for c, t in tried if t.passes(delta)]
    trials = tuple(t for _, t in tried)
    if not passing:
        return SearchResult(None, None, trials)
    rank = (lambda ct: -ct[1].conditioned_delta) if prefer is None else (lambda ct: prefer(ct[0]))
    candidate, trial = min(passing, key=rank)
    return SearchResult(candidate, trial, trials)
