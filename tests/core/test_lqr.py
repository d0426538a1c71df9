"""The LQR backward pass (adaptmpc.core.lqr): agreement with its NumPy twin
at the paper's sizes, independent truths (optimality against perturbations,
the value function's prediction), the regularisation schedule, input
checking and concurrent calls. NumPy only; the random-problem and SciPy
checks are in test_lqr_properties.py."""

from __future__ import annotations


import numpy as np
import pytest

from adaptmpc import _reference as ref
from adaptmpc.core import REG_FACTOR, REG_MIN, NotPositiveDefiniteError, lqr_backward

from problems import random_lqr
from threads import run_in_threads
from tolerances import assert_twin, lqr_tolerances


def test_paper_sizes_match_reference(rng):
    F, f, C, c = random_lqr(rng, 15, 32, 7)
    sol = lqr_backward(F, f, C, c, gamma=0.95)
    K, k, Quu, Vxx, Vx, _ = ref.lqr_backward(F, f, C, c, 0.95)
    tol, _ = lqr_tolerances(F, f, C, c, 0.95, 0.0, (K, k, Quu, Vxx, Vx))
    assert_twin(sol.K, K, tol, err_msg="K")
    assert_twin(sol.Vxx, Vxx, tol, err_msg="Vxx")
    np.testing.assert_array_equal(sol.Vxx, np.swapaxes(sol.Vxx, 1, 2))


def test_only_the_symmetric_part_of_C_matters(rng):
    F, f, C, c = random_lqr(rng, 5, 4, 2)
    skew = rng.normal(size=C.shape)
    skew = skew - np.swapaxes(skew, 1, 2)
    a = lqr_backward(F, f, C, c)
    b = lqr_backward(F, f, C + skew, c)
    np.testing.assert_allclose(a.K, b.K, atol=1e-12)
    np.testing.assert_allclose(a.Vxx, b.Vxx, atol=1e-12)


def _policy_cost(F, f, C, c, gamma, K, k, x0):
    x = x0.copy()
    J = 0.0
    for t in range(F.shape[0]):
        z = np.concatenate([x, K[t] @ x + k[t]])
        J += gamma**t * (0.5 * z @ C[t] @ z + z @ c[t])
        x = F[t] @ z + f[t]
    return J


def test_perturbing_the_optimal_policy_never_lowers_the_cost(rng):
    T, dx, du, gamma = 10, 5, 3, 0.95
    F, f, C, c = random_lqr(rng, T, dx, du)
    sol = lqr_backward(F, f, C, c, gamma=gamma)
    for _ in range(30):
        x0 = rng.normal(size=dx)
        best = _policy_cost(F, f, C, c, gamma, sol.K, sol.k, x0)
        dK = rng.normal(size=sol.K.shape) * 10 ** rng.uniform(-4, 0)
        dk = rng.normal(size=sol.k.shape) * 10 ** rng.uniform(-4, 0)
        worse = _policy_cost(F, f, C, c, gamma, sol.K + dK, sol.k + dk, x0)
        assert worse >= best - 1e-9 * abs(best)


def test_value_function_predicts_the_optimal_cost_to_go(rng):
    """J(x0) - J(0) = 1/2 x0^T V x0 + x0^T Vx under the optimal policy."""
    T, dx, du, gamma = 6, 4, 2, 0.9
    F, f, C, c = random_lqr(rng, T, dx, du)
    sol = lqr_backward(F, f, C, c, gamma=gamma)
    x0 = rng.normal(size=dx)
    J0 = _policy_cost(F, f, C, c, gamma, sol.K, sol.k, np.zeros(dx))
    J = _policy_cost(F, f, C, c, gamma, sol.K, sol.k, x0)
    assert J - J0 == pytest.approx(0.5 * x0 @ sol.Vxx[0] @ x0 + x0 @ sol.Vx[0], rel=1e-9)


def test_indefinite_quu_raises_reg_on_the_documented_schedule():
    dx, du = 2, 2
    C = np.zeros((1, 4, 4))
    C[0, :2, :2] = np.eye(2)
    C[0, 2:, 2:] = -0.5 * np.eye(2)
    C[0, 2:, :2] = C[0, :2, 2:] = 0.1
    F = np.zeros((1, dx, 4))
    sol = lqr_backward(F, np.zeros((1, dx)), C, np.zeros((1, 4)))
    # 1e-6, 1e-5, ..., 1e-1 leave -0.5 + reg negative; 1.0 is the first that works.
    schedule = [REG_MIN * REG_FACTOR**i for i in range(8)]
    assert sol.reg == pytest.approx(1.0) and sol.reg == pytest.approx(schedule[6])
    Quu = C[0, 2:, 2:] + sol.reg * np.eye(2)
    np.testing.assert_allclose(sol.Quu[0], Quu)
    np.testing.assert_allclose(sol.K[0], -np.linalg.solve(Quu, C[0, 2:, :2]))


def test_hopeless_quu_raises_a_clear_error():
    C = np.zeros((1, 3, 3))
    C[0, 2, 2] = -1e12
    with pytest.raises(NotPositiveDefiniteError, match="not positive definite"):
        lqr_backward(np.zeros((1, 2, 3)), np.zeros((1, 2)), C, np.zeros((1, 3)))
    assert issubclass(NotPositiveDefiniteError, np.linalg.LinAlgError)


def _good():
    return random_lqr(np.random.default_rng(0), 3, 4, 2)


@pytest.mark.parametrize(
    "which, value, message",
    [
        ("F", np.zeros((3, 4)), r"F must have shape \(T, dX, dX\+dU\)"),
        ("F", np.zeros((3, 4, 4)), r"dU >= 1"),
        ("f", np.zeros((3, 5)), r"f must have shape \(T, dX\) = \(3, 4\), got \(3, 5\)"),
        ("C", np.zeros((3, 6, 5)), r"C must have shape \(T, dX\+dU, dX\+dU\) = \(3, 6, 6\)"),
        ("c", np.zeros((2, 6)), r"c must have shape \(T, dX\+dU\) = \(3, 6\)"),
    ],
)
def test_wrong_shapes_name_the_argument(which, value, message):
    args = dict(zip("F f C c".split(), _good()))
    args[which] = value
    with pytest.raises(ValueError, match=message):
        lqr_backward(**args)


@pytest.mark.parametrize("which", ["F", "f", "C", "c"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_inputs_are_rejected(which, bad):
    args = dict(zip("F f C c".split(), _good()))
    args[which] = args[which].copy()
    args[which].flat[3] = bad
    with pytest.raises(ValueError, match=f"{which} contains NaN or inf"):
        lqr_backward(**args)


def test_bad_scalars_and_dtypes():
    F, f, C, c = _good()
    with pytest.raises(ValueError, match=r"gamma must be in \(0, 1\]"):
        lqr_backward(F, f, C, c, gamma=0.0)
    with pytest.raises(ValueError, match="reg must be finite and >= 0"):
        lqr_backward(F, f, C, c, reg=-1.0)
    with pytest.raises(TypeError, match="gamma must be a real number"):
        lqr_backward(F, f, C, c, gamma="0.9")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="C must be a real floating-point array"):
        lqr_backward(F, f, C.astype(complex), c)


def test_other_real_dtypes_and_layouts_are_converted():
    F, f, C, c = _good()
    want = lqr_backward(F, f, C, c)
    got = lqr_backward(F.tolist(), f.astype(np.float32).astype(np.float64), np.asfortranarray(C), c[:, ::-1][:, ::-1])
    np.testing.assert_allclose(got.K, want.K)


def test_concurrent_calls_give_the_sequential_answer():
    problems = [random_lqr(np.random.default_rng(s), 15, 32, 7) for s in range(4)]
    want = [lqr_backward(*p, gamma=0.95).K for p in problems]
    got: list = [None] * 4

    def work(i):
        for _ in range(20):
            got[i] = lqr_backward(*problems[i], gamma=0.95).K

    run_in_threads(work, 4)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
