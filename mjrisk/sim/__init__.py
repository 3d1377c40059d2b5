"""The simulated world: maps (ASCII mazes and their generator), the MuJoCo scenes built from them, the
vehicles' kinematics and motion through the walls, and what a vehicle senses of them (range readings, routes)."""
