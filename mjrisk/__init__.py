"""mjrisk: risk-bounded motion planning in MuJoCo mazes (Risk Conditioned Neural Motion Planning, IROS 2021).

Importing the package registers the gymnasium ids ``mjrisk/<Maze>-<Vehicle>-v0`` and ``mjrisk/Maze-*-v0``.
"""

from mjrisk import _gl

_gl.configure()  # before mujoco is imported anywhere below

from mjrisk.envs.env import CustomMazeEnv, MazeEnv  # noqa: E402
from mjrisk.envs.registration import env_ids, register_envs  # noqa: E402
from mjrisk.envs.wrappers import RiskBound  # noqa: E402
from mjrisk.risk.state import ExactRisk, MonteCarloRisk, execution_risk, immediate_risk, make_estimator  # noqa: E402
from mjrisk.sim.maze import MAPS, Maze, MazeError, get_maze  # noqa: E402
from mjrisk.sim.scene import Scene, build_model, build_spec  # noqa: E402

__version__ = "0.1.0"

register_envs()


def __getattr__(name: str):
    # The planner needs torch; import it only when asked, so the environments stay light to import.
    if name in ("Plan", "Planner"):
        from mjrisk.plan import planner

        return getattr(planner, name)
    raise AttributeError(f"module 'mjrisk' has no attribute {name!r}")

__all__ = [
    "MAPS", "CustomMazeEnv", "ExactRisk", "Maze", "MazeEnv", "MazeError", "MonteCarloRisk", "Plan", "Planner",
    "RiskBound",
    "Scene", "build_model", "build_spec", "env_ids", "execution_risk", "get_maze", "immediate_risk",
    "make_estimator", "register_envs",
]
