"""adaptmpc: one-shot manipulation by iLQR model-predictive control under
online-adapted local linear dynamics with learned priors (Fu, Levine & Abbeel,
IROS 2016).

``adaptmpc.core`` is the numerical core; ``adaptmpc.envs`` the MuJoCo task
suite; the controller (``AdaptiveMPC``), the priors, ``TransitionDataset``,
``run_episode``, ``EpisodeResult`` and ``OracleMPC`` are loaded on first use,
so importing the package imports neither MuJoCo nor torch.
"""

from __future__ import annotations

from typing import Any

from adaptmpc._core import __version__

__all__ = ["AdaptiveMPC", "DynamicsPrior", "EpisodeResult", "GMMPrior", "GPPrior", "LinearPrior", "NIWParams",
           "NetworkPrior", "OracleMPC", "PriorContext", "TransitionDataset", "__version__", "run_episode"]

_LAZY = {
    "run_episode": "adaptmpc.episodes", "EpisodeResult": "adaptmpc.episodes", "OracleMPC": "adaptmpc.oracle",
    "AdaptiveMPC": "adaptmpc.adaptive", "TransitionDataset": "adaptmpc.data",
    **{name: "adaptmpc.priors" for name in ("DynamicsPrior", "GMMPrior", "GPPrior", "LinearPrior", "NIWParams",
                                            "NetworkPrior", "PriorContext")},
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'adaptmpc' has no attribute {name!r}")
