"""What an expert knows that the robot does not: the goal set, the planner, the discretizer
that turns a plan into the paper's actions, executed expert trajectories, goal-checker pairs."""
