"""The names of the evaluated methods (kept apart so that the command line
can list them without importing the simulator)."""

PRIOR_METHODS = ("adapt-linear", "adapt-gmm", "gp-only", "adapt-gp")  # priors fitted to the prior data, hold-one-out
NETWORK_METHODS = ("nn2-only", "adapt-nn1", "adapt-nn2")  # network priors trained hold-one-out
METHODS = ("oracle", "zero", *PRIOR_METHODS, *NETWORK_METHODS)
# The task names (as in adaptmpc.envs.TASKS), for argument checks without the simulator.
TASK_NAMES = ("insert-cylinder", "insert-cross", "stack-cylinder", "stack-square")
