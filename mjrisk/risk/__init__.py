"""Risk: the immediate risk of a state (closed form and Monte Carlo with MuJoCo collision queries, the paper's
measure) and the swept risk of a motion (a disc swept between two states touching a wall)."""

from mjrisk.risk.state import ExactRisk, MonteCarloRisk, execution_risk, execution_risks, immediate_risk, make_estimator

__all__ = ["ExactRisk", "MonteCarloRisk", "execution_risk", "execution_risks", "immediate_risk", "make_estimator"]
