"""The gymnasium environments (shipped mazes, custom maps, a map drawn per episode), the risk-bound wrapper,
offscreen rendering, and the registered ids."""
