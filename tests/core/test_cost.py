"""The end-effector cost (adaptmpc.core.cost): derivatives against finite
differences, positive semi-definiteness of its Hessian, the distance, the
terminal weight and input checking. NumPy only; the twin on random problems
drawn by Hypothesis is in test_cost_properties.py."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc.core import EndEffectorCost

from problems import COST_DU as DU
from problems import COST_DX as DX
from problems import random_cost as make


def central_diff(fun, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (fun(x + e) - fun(x - e)) / (2 * h)
    return g


@pytest.mark.parametrize("spread", [0.003, 0.05, 0.3])
def test_gradient_matches_finite_differences(rng, spread):
    cost, _ = make(rng)
    for _ in range(5):
        x = rng.normal(size=DX) * spread
        u = rng.normal(size=DU)
        g, _ = cost.expand(x, u)
        gx = central_diff(lambda y: cost.stage(y, u), x)
        gu = central_diff(lambda v: cost.stage(x, v), u)
        np.testing.assert_allclose(g[:DX], gx, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(g[DX:], gu, rtol=1e-5, atol=1e-7)
        gt, _ = cost.terminal_expand(x)
        np.testing.assert_allclose(gt, central_diff(cost.terminal, x), rtol=1e-5, atol=1e-7)


def test_hessian_is_psd_everywhere_and_exact_where_the_exact_one_is_psd(rng):
    cost, twin = make(rng, with_q=False)
    seen_clipped = seen_exact = False
    for spread in [1e-4, 1e-3, 0.01, 0.05, 0.2, 1.0]:
        for _ in range(10):
            x = rng.normal(size=DX) * spread
            _, H = cost.expand(x, np.zeros(DU))
            Hxx = H[:DX, :DX]
            assert np.linalg.eigvalsh(Hxx).min() >= -1e-12
            exact = twin.state_hessian_exact(x)
            if np.linalg.eigvalsh(exact).min() >= 0:
                seen_exact = True
                np.testing.assert_allclose(Hxx, exact, rtol=1e-10, atol=1e-12)
                # and the exact Hessian is the derivative of the gradient
                fd = np.stack([central_diff(lambda y: twin.state_gradient(y)[i], x, h=1e-7) for i in range(DX)])
                np.testing.assert_allclose(Hxx, fd, rtol=1e-4, atol=1e-5)
            else:
                seen_clipped = True
                # clipping only raises the negative curvature to zero
                assert np.linalg.eigvalsh(Hxx - exact).min() >= -1e-10
    assert seen_clipped and seen_exact


def test_distance_is_the_norm_of_the_stacked_error(rng):
    cost, _ = make(rng, with_q=False)
    x = rng.normal(size=DX)
    e = np.concatenate([x[2:5] - cost.targets[0], x[6:9] - cost.targets[1]])
    assert cost.distance(x) == pytest.approx(np.linalg.norm(e))
    cost.set_targets(np.stack([x[2:5], x[6:9]]))
    assert cost.distance(x) == 0.0
    assert cost.stage(x, np.zeros(DU)) == pytest.approx(0.01 * np.log(1e-5))


def test_zero_terminal_weight_disables_the_terminal_cost(rng):
    cost, _ = make(rng, terminal_weight=0.0)
    x = rng.normal(size=DX)
    assert cost.terminal(x) == 0.0
    g, H = cost.terminal_expand(x)
    assert not g.any() and not H.any()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(point_index=[2, 4]), "must not overlap"),
        (dict(point_index=[10]), r"point_index entries must lie in \[0, dx-3\]"),
        (dict(point_index=[]), "at least one point"),
        (dict(targets=np.zeros((3, 3))), r"targets must have shape \(P, 3\) = \(2, 3\)"),
        (dict(R=-np.eye(DU)), "R must be positive definite"),
        (dict(R=np.ones((DU, DU)) + np.triu(np.ones((DU, DU)))), "R must be symmetric"),
        (dict(R=np.eye(2)), r"R must have shape \(dU, dU\)"),
        (dict(alpha=0.0), "alpha must be finite and > 0"),
        (dict(w=-1.0), "w must be finite and >= 0"),
        (dict(Q=-np.eye(DX)), "Q must be positive semi-definite"),
        (dict(x_ref=np.zeros(3)), r"x_ref must have shape \(dX,\) = \(12,\)"),
        (dict(targets=np.full((2, 3), np.nan)), "targets contains NaN or inf"),
    ],
)
def test_bad_construction_is_rejected(kwargs, message):
    args = dict(dx=DX, du=DU, point_index=[2, 6], targets=np.zeros((2, 3)), R=np.eye(DU))
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        EndEffectorCost(**args)


def test_bad_evaluation_inputs_are_rejected(rng):
    cost, _ = make(rng)
    with pytest.raises(ValueError, match=r"x must have shape \(dX,\) = \(12,\), got \(11,\)"):
        cost.stage(np.zeros(11), np.zeros(DU))
    with pytest.raises(ValueError, match="u contains NaN or inf"):
        cost.expand(np.zeros(DX), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(TypeError, match="dx must be an integer"):
        EndEffectorCost(12.0, DU, [0], np.zeros((1, 3)), np.eye(DU))  # type: ignore[arg-type]
