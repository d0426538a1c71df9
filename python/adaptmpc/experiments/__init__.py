"""Running the experiments, apart from the algorithms: the method registry
(:mod:`.methods`), one episode (:mod:`.episodes`), evaluation on a local pool
or Ray (:mod:`.evaluate`) with its records (:mod:`.records`) and the priors
it uses (:mod:`.prior_cache`), prior-data collection (:mod:`.collect`),
network training (:mod:`.training`), the paper's tables (:mod:`.table`), the
demos (:mod:`.demos`), videos and plots (:mod:`.media`) and the command line
(:mod:`.cli`). Importing this package imports neither MuJoCo nor torch."""

from __future__ import annotations

from adaptmpc.experiments.episodes import EpisodeResult, run_episode
from adaptmpc.experiments.methods import METHODS, Method, make_controller

# (The evaluator is adaptmpc.experiments.evaluate.evaluate: re-exported here
# it would hide the module of the same name.)
__all__ = ["METHODS", "EpisodeResult", "Method", "make_controller", "run_episode"]
