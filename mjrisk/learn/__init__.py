"""Learning: risk-conditioned soft actor-critic (networks, replay buffer, multipliers), its configs, the trainer
with exact resume, checkpoints that are data, warm starts, thread governance and the process pool."""
