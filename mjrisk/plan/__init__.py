"""Planning: the trained planner and its certificates (state and closed loop, Clopper-Pearson), closed-loop
execution of a plan, the IRA baseline (chance-constrained MILP), the reference planner and path scoring."""
