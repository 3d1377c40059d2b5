"""Experiments: one evaluator and scorer for every planner, the paper's tables and figures, the
distance-against-risk trade-off, the reproduction and the sweeps on Ray."""
