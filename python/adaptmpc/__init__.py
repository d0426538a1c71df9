"""adaptmpc: one-shot manipulation by iLQR model-predictive control under
online-adapted local linear dynamics with learned priors (Fu, Levine & Abbeel,
IROS 2016)."""

from adaptmpc._core import __version__

__all__ = ["__version__"]
