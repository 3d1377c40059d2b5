"""The documented ceilings and floors of mjrisk's inputs, in one place (standard library only).

Each ceiling is far above any use measured, and turns a mistyped size into a clear error before any work, instead
of hours of running or a memory error; each floor is where a computation stops meaning what it says. Readers
import them from here: `mjrisk.plan.planner`, [`mjrisk.risk.state`][], `mjrisk.learn.config` and the
command line.
"""

#: The least risk noise std the estimators resolve: below it the risk is a step function of the position, and
#: the closed form's ratios (distances over sigma, one over sigma squared) leave the floats (1e-310 gave NaN).
MIN_SIGMA = 1e-6
#: Monte Carlo positions drawn per queried position (16 bytes each per query): 10**9 asked 15 GiB at a reset.
MAX_RISK_SAMPLES = 1_000_000
#: Steps of one planned rollout (episodes are 100 steps).
MAX_STEPS = 10_000
#: Closed-loop executions of one certificate test or evaluation (500 by default; each holds its path: at 100
#: steps, 100,000 executions take 160 MB).
MAX_ROLLOUTS = 100_000
#: Plans sampled for one "state" certificate (128 by default).
MAX_PLAN_SAMPLES = 100_000
#: Batches of sampled plans one state certificate may draw (4 by default).
MAX_SAMPLE_BATCHES = 64
#: Tries of one certification search (8 by default).
MAX_EVALS = 64
#: Seeds of one ``train --seeds`` or sweep.
MAX_SEEDS = 1_000
#: Training epochs, steps per epoch and updates per epoch of one run (the longest shipped run: 1,000 x 200).
MAX_EPOCHS = 1_000_000
MAX_STEPS_PER_EPOCH = 1_000_000
#: Risk bounds evaluated per epoch (3 by default).
MAX_EVAL_DELTAS = 64
#: Moving obstacles of one scene ([`mjrisk.sim.movers`][]), every table's ``count`` together: each costs a
#: wall test of every copy each step.
MAX_MOVERS = 32
#: A mover's radius or half side, in map units: the least, a thousandth of a cell (a mover smaller is a point no
#: test here tells from none); the largest, 8 (a mover 16 cells across, a quarter of the largest map's side).
MIN_MOVER_SIZE = 1e-3
MAX_MOVER_SIZE = 8.0
#: A mover's speed, in map units per env step (the vehicle's top speed is 1 per axis): the least that is not 0
#: (below it a mover takes a million steps to cross a cell), and the largest (a 64-cell map crossed in 16 steps).
MIN_MOVER_SPEED = 1e-6
MAX_MOVER_SPEED = 4.0
#: A mover's noise std (of its acceleration, step or speed, per step): the least that is not 0, below which a
#: nonzero noise is refused as subnormal (0 itself is allowed: deterministic motion), and the largest.
MIN_MOVER_NOISE = 1e-6
MAX_MOVER_NOISE = 4.0
#: Waypoints of one patrol loop.
MAX_WAYPOINTS = 256
