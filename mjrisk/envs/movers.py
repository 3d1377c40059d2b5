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
from mjrisk.risk.movers import box_touch_one, disc_touch_one
from mjrisk.sim.maze import Maze
from mjrisk.sim.mover_touch import vehicle_touches_one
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


def as_movers(value) -> Movers:
    """``value``, a [`Movers`][mjrisk.sim.movers.Movers], a sequence of [`MoverSpec`][mjrisk.sim.movers.MoverSpec] or a
    config's tables ([`movers_from_config`][mjrisk.sim.movers.movers_from_config]), as a fresh [`Movers`][]."""
    if isinstance(value, Movers):
        return Movers(value.specs)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, MoverSpec) for v in value):
        return Movers(value)
    return Movers(movers_from_config(value))


class EnvMovers:
    """The movers of one env and what it reports of them (see the module's docstring)."""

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
        self._mocap: tuple[int, ...] = ()
        self._model = self._data = None
        self._pos: list[tuple[float, float]] = []
        self._vel: list[tuple[float, float]] = []
        self.trails: list[list[tuple[float, float]]] = []

    # ------------------------------------------------------------------ the scene
    def attach(self, mocap: tuple[int, ...], model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the movers into this scene from now on (its mocap bodies, `Scene.mover_mocap`)."""
        if len(mocap) != self.count:
            raise ValueError(f"the scene has {len(mocap)} mover bodies for {self.count} movers")
        self._mocap, self._model, self._data = mocap, model, data
        if self._pos:
            self._write()

    def _write(self) -> None:
        mocap_pos = self._data.mocap_pos
        for k, (x, y) in zip(self._mocap, self._pos):
            mocap_pos[k, 0], mocap_pos[k, 1] = x, y
        mujoco.mj_kinematics(self._model, self._data)  # the rays read the geoms' frames

    # ------------------------------------------------------------------ an episode
    def reset(self, rng: np.random.Generator, maze: Maze, start, goal, avoid_radius: float, given=None) -> None:
        """Place every mover on ``maze``, off its walls and away from the episode's start and goal; or, where
        ``given`` (a placed [`Movers`][mjrisk.sim.movers.Movers] of the same shapes on this map), start from its
        state (copied: ``given`` itself does not move)."""
        self._rng = rng
        if given is None:
            self.movers.reset(rng, maze, avoid=(tuple(start), tuple(goal)), avoid_radius=avoid_radius)
        else:
            if tuple(spec.shape for spec in given.specs) != self.shapes:
                raise ValueError("reset options['movers']: movers of other shapes than this env's (movers=)")
            if given.maze is None or not np.array_equal(given.maze.walls, maze.walls):
                raise ValueError("reset options['movers']: placed on another map than this episode's")
            self.movers = given.copies(1)
        self._read()
        self.trails = [[p] for p in self._pos]
        self._write()

    def _read(self) -> None:
        self._pos = self.movers.positions_one()
        self._vel = self.movers.velocities_one()

    def step(self, p0: tuple[float, float], p1: tuple[float, float]) -> bool:
        """Move every mover one step while the vehicle moved ``p0 -> p1``; whether it touched one on the way."""
        before = self._pos
        self.movers.step(self._rng)
        self._read()
        for trail, p in zip(self.trails, self._pos):
            trail.append(p)
        self._write()
        return any(vehicle_touches_one(p0, p1, before, self._pos, self.disc, self.sizes, self.radius))

    def risk(self, x: float, y: float) -> float:
        """The movers' part of the immediate risk at ``(x, y)``: the sum over movers of the probability that the
        noisy vehicle touches it at its position now (closed forms of [`mjrisk.risk.movers`][])."""
        total = 0.0
        cutoff = RISK_CUTOFF_SIGMAS * math.sqrt(self.variance)
        for (mx, my), is_disc, (a, b), reach in zip(self._pos, self.disc, self.sizes, self._reach):
            dx, dy = x - mx, y - my
            dist = math.hypot(dx, dy)
            if dist - reach > cutoff:
                continue
            if is_disc:
                total += disc_touch_one(dist, self.variance, self.radius + a)
            else:
                total += box_touch_one(dx, dy, self.variance, a + self.radius, b + self.radius)
        return total

    # ------------------------------------------------------------------ what the vehicle sees
    def features(self, x: float, y: float) -> list[float]:
        """The tracker's part of the observation (`TRACK_FEATURES` per tracked mover, nearest first)."""
        near = sorted((math.hypot(mx - x, my - y), k) for k, (mx, my) in enumerate(self._pos))[:self.tracked]
        out: list[float] = []
        for d, k in near:
            (mx, my), (vx, vy) = self._pos[k], self._vel[k]
            scale = max(d, TRACK_SCALE)
            out += [(mx - x) / scale, (my - y) / scale, vx, vy, 1.0]
        return out + [0.0] * (TRACK_FEATURES * (self.tracked - len(near)))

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
    def get_state(self) -> dict:
        state = self.movers.state
        return {"rng": self._rng.bit_generator.state, "trails": [[list(p) for p in t] for t in self.trails],
                "movers": [{"positions": s.positions.tolist(), "velocities": s.velocities.tolist(),
                            "phase": None if s.phase is None else s.phase.tolist()} for s in state.movers]}

    def set_state(self, data: dict, maze: Maze) -> None:
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = data["rng"]
        self._rng = rng
        states = [MoverState(np.array(s["positions"]), np.array(s["velocities"]),
                             None if s["phase"] is None else np.array(s["phase"])) for s in data["movers"]]
        self.movers.placed(maze, MoversState.of(states, 1))
        self.trails = [[tuple(p) for p in t] for t in data["trails"]]
        self._read()
        self._write()

