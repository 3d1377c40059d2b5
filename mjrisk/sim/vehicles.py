"""Vehicle kinematics: how an action becomes the planar velocity held for one step, and what is observed.

Both vehicles are velocity-controlled, as in the paper. [`PointMass`][] takes the velocity itself;
[`DubinsCar`][] turns and accelerates at the start of each step, then drives straight for the step.
"""

from __future__ import annotations

import math

import numpy as np


class PointMass:
    """Action ``(vx, vy)`` in ``[-1, 1]^2`` (units per second), held for one step. State: position only."""

    name = "point"
    action_low = np.array([-1.0, -1.0])
    action_high = np.array([1.0, 1.0])
    #: Observation of the vehicle's own state (the goal is appended by the environment).
    state_labels = ("x", "y")
    default_goal_radius = 1.2

    def reset(self) -> None:
        pass

    def velocity(self, a0: float, a1: float) -> tuple[float, float]:
        """The planar velocity for a (clipped) action."""
        return a0, a1

    def observe(self, x: float, y: float) -> list[float]:
        return [x, y]

    @staticmethod
    def observe_batch(positions: np.ndarray, theta: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """[`observe`][] of many vehicles ``(B, len(state_labels))`` (headings and speeds ignored)."""
        return np.asarray(positions, dtype=np.float64).reshape(-1, 2)

    @property
    def yaw(self) -> float | None:
        return None


class DubinsCar:
    """State ``(x, y, theta, v)``; action ``(d_theta, d_v)`` in ``[-pi/4, pi/4] x [-0.5, 0.5]`` per step.

    Each step: ``theta += d_theta`` (wrapped to ``(-pi, pi]``), ``v = clip(v + d_v, 0, 1)``, then the car
    drives ``v`` units per second along ``theta`` for the step. Starts with ``theta = 0``, ``v = 0.5``.
    """

    name = "dubins"
    action_low = np.array([-math.pi / 4, -0.5])
    action_high = np.array([math.pi / 4, 0.5])
    state_labels = ("x", "y", "cos_theta", "sin_theta", "v")
    default_goal_radius = 1.0
    initial_theta = 0.0
    initial_speed = 0.5
    max_speed = 1.0

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.theta = self.initial_theta
        self.speed = self.initial_speed

    def velocity(self, d_theta: float, d_v: float) -> tuple[float, float]:
        """Turn and accelerate, then the planar velocity for the step."""
        theta = self.theta + d_theta
        self.theta = math.atan2(math.sin(theta), math.cos(theta))
        self.speed = min(max(self.speed + d_v, 0.0), self.max_speed)
        return self.speed * math.cos(self.theta), self.speed * math.sin(self.theta)

    def observe(self, x: float, y: float) -> list[float]:
        return [x, y, math.cos(self.theta), math.sin(self.theta), self.speed]

    @staticmethod
    def observe_batch(positions: np.ndarray, theta: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """[`observe`][] of many cars ``(B, 5)`` from positions ``(B, 2)``, headings and speeds ``(B,)``."""
        th = np.asarray(theta, dtype=np.float64).reshape(-1, 1)
        return np.concatenate([np.asarray(positions, dtype=np.float64).reshape(-1, 2), np.cos(th), np.sin(th),
                               np.asarray(speed, dtype=np.float64).reshape(-1, 1)], axis=1)

    @property
    def yaw(self) -> float | None:
        return self.theta


VEHICLE_TYPES = {"point": PointMass, "dubins": DubinsCar}
