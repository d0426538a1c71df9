"""adaptmpc: one-shot manipulation by iLQR model-predictive control under
online-adapted local linear dynamics with learned priors (Fu, Levine &
Abbeel, IROS 2016).

The package's rooms: :mod:`adaptmpc.core` (the typed numerical core over the
C++ extension), :mod:`adaptmpc.controllers` (the adaptive controller, the
receding-horizon planner, the oracle), :mod:`adaptmpc.priors` (the dynamics
priors), :mod:`adaptmpc.data` (transition datasets), :mod:`adaptmpc.envs`
(the MuJoCo task suite) and :mod:`adaptmpc.experiments` (methods,
evaluation, tables, the command line).

The names below need NumPy only and are imported with the package, except
``OracleMPC``, which needs MuJoCo and is imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from adaptmpc._core import __version__
from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, MPCOptions, StepRecord, ZeroController
from adaptmpc.core import DegenerateCovarianceError, ForgettingOptions
from adaptmpc.data import TransitionDataset
from adaptmpc.experiments.episodes import EpisodeResult, run_episode
from adaptmpc.priors import (
    DynamicsPrior,
    GMMPrior,
    GPPrior,
    LinearPrior,
    NetworkPrior,
    NIWParams,
    PriorContext,
)

if TYPE_CHECKING:
    from adaptmpc.controllers.oracle import OracleMPC

__all__ = ["AdaptiveMPC", "AdaptiveOptions", "DegenerateCovarianceError", "DynamicsPrior", "EpisodeResult", "ForgettingOptions",
           "GMMPrior", "GPPrior", "LinearPrior", "MPCOptions", "NIWParams", "NetworkPrior", "OracleMPC",
           "PriorContext", "StepRecord", "TransitionDataset", "ZeroController", "__version__", "run_episode"]


def __getattr__(name: str) -> Any:
    if name == "OracleMPC":
        return importlib.import_module("adaptmpc.controllers.oracle").OracleMPC
    raise AttributeError(f"module 'adaptmpc' has no attribute {name!r}")
