"""The numerical core of the controller, a typed layer over the C++
extension ``adaptmpc._core``, by area:

- :mod:`~adaptmpc.core.lqr`: the discounted LQR backward pass
  (:func:`lqr_backward`) and the regularisation schedule;
- :mod:`~adaptmpc.core.cost`: the paper's end-effector cost
  (:class:`EndEffectorCost`);
- :mod:`~adaptmpc.core.ilqr`: the box-constrained iLQR solver
  (:class:`ILQR`) and its box-QP (:func:`box_qp`);
- :mod:`~adaptmpc.core.niw`: the normal-inverse-Wishart parts of the
  estimator (:class:`OnlineNIW`, :func:`niw_map`, :func:`condition_gaussian`);
- :mod:`~adaptmpc.core.estimator`: the whole estimator step in one call
  (:class:`AdaptiveEstimator`) and the forgetting rule
  (:class:`ForgettingOptions`, :func:`adapt_forgetting`);
- :mod:`~adaptmpc.core.plan`: what a control step does to its local model
  before planning (:func:`rollout`, :func:`shift_along`, :func:`points_rows`).

Every name is importable from here. Arrays are float64 NumPy arrays (other
real dtypes are converted; complex, boolean or object arrays raise
``TypeError``). Shapes and finiteness are checked before any work and a
``ValueError`` names the offending argument and the shape it should have. The
C++ routines release the GIL while they compute.
"""

from __future__ import annotations

from adaptmpc import _core
from adaptmpc._checks import FloatArray
from adaptmpc.core.cost import EndEffectorCost
from adaptmpc.core.estimator import (
    FORGETTING_ORDERS,
    RHO_GUARD,
    AdaptiveEstimator,
    EstimatorStep,
    ForgettingOptions,
    ForgettingUpdate,
    adapt_forgetting,
)
from adaptmpc.core.ilqr import ILQR, BoxQPResult, ILQRResult, ILQRStatus, PlanStep, box_qp, exploration_draw
from adaptmpc.core.lqr import REG_FACTOR, REG_MAX, REG_MIN, LQRSolution, lqr_backward
from adaptmpc.core.niw import (
    MAX_TUPLE_MAGNITUDE,
    LinearGaussianDynamics,
    NIWPosterior,
    OnlineNIW,
    condition_gaussian,
    niw_map,
)
from adaptmpc.core.plan import points_rows, rollout, shift_along

NotPositiveDefiniteError = _core.NotPositiveDefiniteError
"""Raised (a ``numpy.linalg.LinAlgError``) when Quu cannot be made positive
definite within the regularisation schedule."""

DegenerateCovarianceError = _core.DegenerateCovarianceError
"""Raised (a ``numpy.linalg.LinAlgError``) when a Gaussian model cannot be
used: the covariance over [x; u] (plus the ridge) is not positive definite,
or the conditional covariance is clearly negative. A numerical failure, not
bad input: a control loop catches it and falls back to another model."""

__all__ = [
    "FORGETTING_ORDERS",
    "ILQR",
    "MAX_TUPLE_MAGNITUDE",
    "REG_FACTOR",
    "REG_MAX",
    "REG_MIN",
    "RHO_GUARD",
    "AdaptiveEstimator",
    "BoxQPResult",
    "DegenerateCovarianceError",
    "EndEffectorCost",
    "EstimatorStep",
    "FloatArray",
    "ForgettingOptions",
    "ForgettingUpdate",
    "ILQRResult",
    "ILQRStatus",
    "LQRSolution",
    "LinearGaussianDynamics",
    "NIWPosterior",
    "NotPositiveDefiniteError",
    "OnlineNIW",
    "PlanStep",
    "adapt_forgetting",
    "box_qp",
    "condition_gaussian",
    "exploration_draw",
    "lqr_backward",
    "niw_map",
    "points_rows",
    "rollout",
    "shift_along",
]
