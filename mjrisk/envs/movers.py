"""The movers of one environment: placed at each reset, moved each step, written into the scene, touched, risked
and tracked (issue 33).

[`EnvMovers`][] joins the rooms that know movers to an env: [`mjrisk.sim.movers`][] (shapes and motion),
the scene's mocap bodies (`mjrisk.sim.scene.add_movers`: ray casts and the camera see them),
[`mjrisk.sim.mover_touch`][] (the vehicle's touch of a mover during a step, exact for two linear motions) and
[`mjrisk.risk.movers`][] (the immediate risk of touching one). What the env reports of them, each step:

- ``info["mover_collision"]``: the vehicle touched a mover during the step (``info["collision"]``: a wall or a
  mover); movers do not push the vehicle, they only count, as a wall touch counts;
- ``info["risk_walls"]`` and ``info["risk_movers"]``: the two parts of the immediate risk at the state reached,
  the movers' at their positions then (known exactly to the simulator: the vehicle's noise alone is uncertain);
  ``info["risk"]`` is their union bound ``min(1, walls + movers)``, never below the true union;
- the observation's tracker part (``tracked`` movers, nearest first): each mover's offset from the vehicle
  ``(m - p) / max(|m - p|, TRACK_SCALE)``, its velocity, and 1 for a mover present (a slot with none is zeros).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.limits import MAX_MOVER_SPEED, MAX_MOVERS
from mjrisk.risk.movers import NONCENTRAL_LIMIT, _chndtr_one, box_touch_one, disc_touch_one
from mjrisk.sim.maze import Maze
from mjrisk.sim.mover_touch import _origin_distance_one, _touches_box_one, touch_shapes
from mjrisk.sim.movers import Movers, MoverSpec, MoversState, MoverState, movers_from_config, shape_arrays

#: A tracked mover's offset is seen up to this distance (farther, only its direction), as the goal's.
TRACK_SCALE = 10.0
#: Features of one tracked mover: offset (2), velocity (2), present (1).
TRACK_FEATURES = 5
#: Movers tracked by default, where an env has any: the nearest this many (padded where fewer).
DEFAULT_TRACKED = 4
#: Beyond this many combined standard deviations past touching, a mover's part of the risk is taken as 0 (below
#: 1e-15: a normal tail at 8 sigma).
RISK_CUTOFF_SIGMAS = 8.0
#: Steps of the movers' standard normals drawn at once (one Generator call: the same numbers, in the same order,
#: as a call per step; [`EnvMovers.get_state`][] reports the Generator as the steps taken left it).
NOISE_BLOCK = 32


def as_movers(value) -> Movers:
    """``value``, a [`Movers`][mjrisk.sim.movers.Movers], a sequence of [`MoverSpec`][mjrisk.sim.movers.MoverSpec] or a
    config's tables ([`movers_from_config`][mjrisk.sim.movers.movers_from_config]), as a fresh [`Movers`][]."""
    if isinstance(value, Movers):
        return Movers(value.specs)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, MoverSpec) for v in value):
        return Movers(value)
    return Movers(movers_from_config(value))


class EnvMovers:
    """The movers of one env and what it reports of them (see the module's docstring).

    An env's step calls [`advance`][] before it moves the vehicle (the vehicle's move ends in ``mj_kinematics``,
    which places the movers' bodies for the rays: they touch nothing in MuJoCo, ``contype`` 0), then
    [`touched`][] at the vehicle's new position, whose one pass over the movers also takes what [`risk`][] and
    [`features`][] report there. Everything per step is on Python floats, each mover's ``(x, y, vx, vy, phase)``
    of [`mjrisk.sim.movers.MoversState.one`][] now (``self._one``) and before the step: the movers' normals drawn
    `NOISE_BLOCK` steps at a time ([`mjrisk.sim.movers.Movers.step_drawn`][]), the mocap bodies written through a
    flat view of ``data.mocap_pos``, whose bytes after each step are the trails' record. The results are those of
    the reference functions bitwise ([`mjrisk.sim.mover_touch.touches_any_one`][],
    [`mjrisk.risk.movers.disc_touch_one`][], [`mjrisk.risk.movers.box_touch_one`][], a sort of the distances): the
    tests hold them so, step by step."""

    def __init__(self, movers, *, radius: float, sigma: float, tracked: int | None = None):
        self.movers = as_movers(movers)
        self.shapes = tuple(spec.shape for spec in self.movers.specs)
        self.disc, self.sizes = shape_arrays(self.shapes)
        self.count = len(self.shapes)
        if tracked is None:
            tracked = DEFAULT_TRACKED if self.count else 0
        if isinstance(tracked, bool) or not isinstance(tracked, (int, np.integer)) or not 0 <= tracked <= MAX_MOVERS:
            raise ValueError(f"tracked_movers must be an integer in [0, {MAX_MOVERS}], got {tracked!r}")
        self.tracked = int(tracked)
        self.radius, self.variance = float(radius), float(sigma) ** 2
        self._reach = [self.radius + (a if d else math.hypot(a, b)) for d, (a, b) in zip(self.disc, self.sizes)]
        # Per mover, what risk() adds up: (is_disc, reach, the disc's reach or the box's grown half sizes, and
        # disc_touch_one's x = (reach / s) ** 2, s = sqrt(variance): a constant of the mover).
        self._sigma = s = math.sqrt(self.variance)
        self._risk_shapes = [(d, reach, self.radius + a, a + self.radius, b + self.radius,
                              ((self.radius + a) / s) ** 2 if s > 0.0 else 0.0)
                             for d, (a, b), reach in zip(self.disc, self.sizes, self._reach)]
        self._cutoff = RISK_CUTOFF_SIGMAS * s
        self._index = tuple(range(self.count))
        self._all_tracked = self.tracked >= self.count
        self._track_len = TRACK_FEATURES * self.tracked
        self._touch_shapes = touch_shapes(self.disc, self.sizes, self.radius)
        self._pass_shapes = [(k, *t, *r[1:]) for k, (t, r) in enumerate(zip(self._touch_shapes, self._risk_shapes))]
        self._mocap: tuple[int, ...] = ()
        self._model = self._data = None
        self._flat = None  # data.mocap_pos as one flat view of doubles (None: written through numpy)
        self._slots: tuple[tuple[int, int], ...] = ()  # (where its body starts in it, mover)
        self._one: tuple = ()  # each mover's (x, y, vx, vy, phase) now; () before the first reset
        self._before: tuple = ()  # ... before the last step
        # Every step's positions this episode (the trails): a copy of the mocap buffer the step wrote (bytes: one
        # object, nothing to free one by one at the next reset), or each mover's (x, y).
        self._history: list[bytes | tuple[tuple[float, float], ...]] = []
        self._dist_x = self._dist_y = None  # where the distances self._dist were taken from
        self._dist: list[float] = []
        self._pass_x = self._pass_y = None  # where touched() took the movers' risk and features:
        self._risk = 0.0  # ... risk() there
        self._near: list | None = None  # ... and each mover's (distance, index, features) there (features())
        self._noise = iter(())  # the movers' normals drawn for the next steps (NOISE_BLOCK at a time)
        self._noise_left = 0  # how many of them are left
        self._noise_from = None  # the Generator's state before the first of this episode's were drawn
        self._noise_drawn = 0  # how many it has drawn since

    @property
    def trails(self) -> list[list[tuple[float, float]]]:
        """Each mover's positions ``(x, y)`` this episode, from the reset on."""
        return [list(trail) for trail in zip(*[self._positions_of(h) for h in self._history])]

    def _positions_of(self, step) -> tuple[tuple[float, float], ...]:
        """Each mover's ``(x, y)`` in a step of the history."""
        if not isinstance(step, bytes):
            return step
        v = memoryview(step).cast("d")
        return tuple((v[i], v[i + 1]) for i, _ in self._slots)

    def _record(self) -> None:
        """The positions just written, into the history."""
        self._history.append(self._flat.tobytes() if self._flat is not None else  # type: ignore[union-attr]
                             tuple((m[0], m[1]) for m in self._one))

    # ------------------------------------------------------------------ the scene
    def attach(self, mocap: tuple[int, ...], model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the movers into this scene from now on (its mocap bodies, `Scene.mover_mocap`)."""
        if len(mocap) != self.count:
            raise ValueError(f"the scene has {len(mocap)} mover bodies for {self.count} movers")
        self._mocap, self._model, self._data = mocap, model, data
        pos = data.mocap_pos
        flat = pos.size and pos.flags.c_contiguous and pos.dtype == np.float64
        slots = tuple((3 * j, k) for k, j in enumerate(mocap))  # mover k's x, y at flat[3 j], flat[3 j + 1]
        if slots != self._slots:  # the history's copies of another layout, as positions
            self._history = [self._positions_of(h) for h in self._history]
        self._flat = memoryview(pos).cast("B").cast("d") if flat else None
        self._slots = slots
        if self._one:
            self._write()

    def _place(self) -> None:
        """Write each mover's position into its mocap body (the next ``mj_kinematics`` moves its geom there)."""
        flat, one = self._flat, self._one
        if flat is None:
            mocap_pos = self._data.mocap_pos
            for k, m in zip(self._mocap, one):
                mocap_pos[k, 0], mocap_pos[k, 1] = m[0], m[1]
            return
        for i, k in self._slots:
            m = one[k]
            flat[i] = m[0]
            flat[i + 1] = m[1]

    def _write(self) -> None:
        self._place()
        mujoco.mj_kinematics(self._model, self._data)  # the rays read the geoms' frames

    # ------------------------------------------------------------------ an episode
    def reset(self, rng: np.random.Generator, maze: Maze, start, goal, avoid_radius: float, given=None) -> None:
        """Place every mover on ``maze``, off its walls and away from the episode's start and goal; or, where
        ``given`` (a placed [`Movers`][mjrisk.sim.movers.Movers] of the same shapes on this map), start from its
        state (copied: ``given`` itself does not move)."""
        self._rng = rng
        self._noise, self._noise_left, self._noise_from, self._noise_drawn = iter(()), 0, None, 0
        if given is None:
            self.movers.reset(rng, maze, avoid=(tuple(start), tuple(goal)), avoid_radius=avoid_radius)
        else:
            if tuple(spec.shape for spec in given.specs) != self.shapes:
                raise ValueError("reset options['movers']: movers of other shapes than this env's (movers=)")
            if given.maze is None or not np.array_equal(given.maze.walls, maze.walls):
                raise ValueError("reset options['movers']: placed on another map than this episode's")
            self.movers = given.copies(1)
        self._read()
        self._history = []
        self._write()
        self._record()

    def _read(self) -> None:
        self._one = self._before = self.movers.state.one()
        self._dist_x = self._pass_x = None

    def advance(self) -> None:
        """Move every mover one step and write them into the mocap bodies (without kinematics: see the class)."""
        if not self.count:  # nothing moves (an env that tracks movers it does not have)
            return
        self._before = self._one
        movers = self.movers
        if movers._fast_one:  # one copy on floats: on normals drawn NOISE_BLOCK steps at a time
            k = movers.draws_one
            if self._noise_left < k:
                if self._noise_from is None:
                    self._noise_from = self._rng.bit_generator.state
                self._noise = iter(self._rng.standard_normal(NOISE_BLOCK * k).tolist())
                self._noise_left = NOISE_BLOCK * k
                self._noise_drawn += NOISE_BLOCK * k
            self._noise_left -= k
            self._one = one = movers.step_drawn(self._noise)
        else:
            self._one = one = movers.step(self._rng).one()
        self._dist_x = self._pass_x = None
        flat = self._flat  # _place(), then _record()
        if flat is None:
            self._place()
            self._history.append(tuple((m[0], m[1]) for m in one))
            return
        for i, k in self._slots:
            m = one[k]
            flat[i] = m[0]
            flat[i + 1] = m[1]
        self._history.append(flat.tobytes())

    def touched(self, px: float, py: float, x: float, y: float) -> bool:
        """Whether the vehicle, moved from ``(px, py)`` to ``(x, y)`` during the last [`advance`][], touched a mover
        on the way ([`mjrisk.sim.mover_touch.touches_any_one`][]). The same pass over the movers takes their
        distances from ``(x, y)``, their part of the risk and their tracker features there, which [`risk`][] and
        [`features`][] at ``(x, y)`` then read: the same numbers, the sum in the same order."""
        radius, cutoff, variance, s = self.radius, self._cutoff, self.variance, self._sigma
        hit, total = False, 0.0
        near = [] if self.tracked else None  # features(): each mover's (distance, index, features)
        hypot, least = math.hypot, TRACK_SCALE
        for m, b, (k, is_disc, sa, sb, rx, ry, reach, disc_reach, half_x, half_y, xq) in zip(
                self._one, self._before, self._pass_shapes):
            dx, dy = x - m[0], y - m[1]  # the vehicle from the mover now: the touch test's end, the risk's offset
            d = hypot(dx, dy)
            if near is not None:
                scale = least if least > d else d  # max(d, TRACK_SCALE)
                near.append((d, k, ((m[0] - x) / scale, (m[1] - y) / scale, m[2], m[3], 1.0)))
            if not hit:
                ax, ay = px - b[0], py - b[1]  # ... and before the step: the relative segment (ax, ay) -> (dx, dy)
                if not ((ax > rx and dx > rx) or (ax < -rx and dx < -rx) or (ay > ry and dy > ry)
                        or (ay < -ry and dy < -ry)):
                    hit = _origin_distance_one(ax, ay, dx, dy) <= radius + sa if is_disc else \
                        _touches_box_one(ax, ay, dx, dy, sa, sb, radius)
            if d - reach > cutoff:  # risk(): the same terms in the same order
                continue
            if not is_disc:
                total += box_touch_one(dx, dy, variance, half_x, half_y)
                continue
            if variance > 0.0 and xq >= 1e-300:
                a = d / s
                nc = a * a
                if nc < NONCENTRAL_LIMIT:
                    p = _chndtr_one(xq, 2.0, nc)
                    total += 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)
                    continue
            total += disc_touch_one(d, variance, disc_reach)
        self._pass_x, self._pass_y, self._risk, self._near = x, y, total, near
        return hit

    def _distances(self, x: float, y: float) -> list[float]:
        """Each mover's distance from ``(x, y)`` now (remembered for the next call at the same position)."""
        if x != self._dist_x or y != self._dist_y:
            self._dist = [math.hypot(x - m[0], y - m[1]) for m in self._one]
            self._dist_x, self._dist_y = x, y
        return self._dist

    def risk(self, x: float, y: float) -> float:
        """The movers' part of the immediate risk at ``(x, y)``: the sum over movers of the probability that the
        noisy vehicle touches it at its position now (closed forms of [`mjrisk.risk.movers`][]: a disc's
        [`disc_touch_one`][mjrisk.risk.movers.disc_touch_one] with its constants taken once, a box's
        [`box_touch_one`][mjrisk.risk.movers.box_touch_one]; a test holds the sum to theirs)."""
        if x == self._pass_x and y == self._pass_y:  # taken by touched() at this position, since the last step
            return self._risk
        total = 0.0
        cutoff, variance, s = self._cutoff, self.variance, self._sigma
        for dist, m, (is_disc, reach, disc_reach, half_x, half_y, xq) in zip(self._distances(x, y), self._one,
                                                                              self._risk_shapes):
            if dist - reach > cutoff:
                continue
            if not is_disc:
                total += box_touch_one(x - m[0], y - m[1], variance, half_x, half_y)
                continue
            if variance > 0.0 and xq >= 1e-300:  # disc_touch_one's arithmetic where it calls chndtr
                a = dist / s
                nc = a * a
                if nc < NONCENTRAL_LIMIT:
                    p = _chndtr_one(xq, 2.0, nc)
                    total += 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)  # min(max(p, 0.0), 1.0), NaN kept
                    continue
            total += disc_touch_one(dist, variance, disc_reach)
        return total

    # ------------------------------------------------------------------ what the vehicle sees
    def features(self, x: float, y: float) -> list[float]:
        """The tracker's part of the observation (`TRACK_FEATURES` per tracked mover, nearest first)."""
        out: list[float] = []
        if x == self._pass_x and y == self._pass_y and self._near is not None:  # taken by touched() here
            near = sorted(self._near)  # nearest first, ties: the first mover first (never the features compared)
            for _, _, f in (near if self._all_tracked else near[:self.tracked]):
                out += f
        else:
            one, least = self._one, TRACK_SCALE
            for d, k in sorted(zip(self._distances(x, y), self._index))[:self.tracked]:
                m = one[k]
                scale = least if least > d else d  # max(d, TRACK_SCALE)
                out += ((m[0] - x) / scale, (m[1] - y) / scale, m[2], m[3], 1.0)
        if len(out) < self._track_len:
            out += [0.0] * (self._track_len - len(out))
        return out

    def batch_features(self, positions: np.ndarray, movers: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """[`features`][] of many vehicles at once: positions ``(B, 2)``, each one's movers ``(B, M, 2)`` and
        their velocities ``(B, M, 2)``; ``(B, tracked * TRACK_FEATURES)``."""
        b = len(positions)
        out = np.zeros((b, self.tracked, TRACK_FEATURES))
        if self.tracked and self.count:
            rel = movers - positions[:, None, :]
            dist = np.hypot(rel[..., 0], rel[..., 1])
            order = np.argsort(dist, axis=1, kind="stable")[:, :self.tracked]
            rows = np.arange(b)[:, None]
            k = order.shape[1]
            scale = np.maximum(dist[rows, order], TRACK_SCALE)[..., None]
            out[:, :k, :2] = rel[rows, order] / scale
            out[:, :k, 2:4] = velocities[rows, order]
            out[:, :k, 4] = 1.0
        return out.reshape(b, -1)

    def space(self) -> tuple[list[float], list[float]]:
        """The tracker features' bounds (low, high)."""
        low = [-1.0, -1.0, -MAX_MOVER_SPEED, -MAX_MOVER_SPEED, 0.0] * self.tracked
        high = [1.0, 1.0, MAX_MOVER_SPEED, MAX_MOVER_SPEED, 1.0] * self.tracked
        return low, high

    # ------------------------------------------------------------------ exact resume
    def _rng_state(self) -> dict:
        """The movers' Generator's state as the steps taken left it (without the normals drawn ahead)."""
        if not self._noise_left:
            return self._rng.bit_generator.state
        rng = np.random.Generator(type(self._rng.bit_generator)())
        rng.bit_generator.state = self._noise_from
        rng.standard_normal(self._noise_drawn - self._noise_left)  # the normals the steps took
        return rng.bit_generator.state

    def get_state(self) -> dict:
        state = self.movers.state
        return {"rng": self._rng_state(), "trails": [[list(p) for p in t] for t in self.trails],
                "movers": [{"positions": s.positions.tolist(), "velocities": s.velocities.tolist(),
                            "phase": None if s.phase is None else s.phase.tolist()} for s in state.movers]}

    def set_state(self, data: dict, maze: Maze) -> None:
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = data["rng"]
        self._rng = rng
        self._noise, self._noise_left, self._noise_from, self._noise_drawn = iter(()), 0, None, 0
        states = [MoverState(np.array(s["positions"]), np.array(s["velocities"]),
                             None if s["phase"] is None else np.array(s["phase"])) for s in data["movers"]]
        self.movers.placed(maze, MoversState.of(states, 1))
        self._read()
        self._history = list(zip(*[[tuple(p) for p in t] for t in data["trails"]]))  # each step's positions
        self._write()

