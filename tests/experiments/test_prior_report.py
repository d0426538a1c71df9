"""The prior-quality report on tiny datasets with known answers."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import numpy as np
import pytest

from adaptmpc.data import TransitionDataset
from adaptmpc.experiments.prior_report import assess, group_errors, render
from adaptmpc.priors.gaussian import LinearPrior

DX, DU = 4, 2
GROUPS = {"a": slice(0, 2), "b": slice(2, 4)}


def _linear_data(A: np.ndarray, B: np.ndarray, n: int = 400, seed: int = 0) -> TransitionDataset:
    rng = np.random.default_rng(seed)
    x, u = rng.normal(size=(n, DX)), rng.normal(size=(n, DU))
    return TransitionDataset(x, u, x @ A.T + u @ B.T, np.array(["t"] * n), np.arange(n))


def _system(seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return np.eye(DX) + 0.2 * rng.normal(size=(DX, DX)), rng.normal(size=(DX, DU))


def _truth(A: np.ndarray, B: np.ndarray):
    def truth(i: int, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return A, B, np.eye(DX)  # the state is the true state: E = I

    return truth


def test_a_prior_fitted_to_the_same_linear_system_is_exact() -> None:
    A, B = _system()
    data = _linear_data(A, B)
    q = assess(LinearPrior.fit(data), _linear_data(A, B, seed=5), GROUPS, truth=_truth(A, B), jacobian_tuples=10)
    assert q.n_tuples == 400 and q.n_jacobians == 10
    assert max(q.errors.values()) < 1e-4
    assert q.jacobian_A < 1e-4 and q.jacobian_B < 1e-4


@pytest.mark.parametrize("factor, expected", [(2.0, 1.0), (1.5, 0.5), (0.0, 1.0), (1.25, 0.25)])
def test_a_prior_predicting_a_scaled_change_has_the_known_relative_errors(factor: float, expected: float) -> None:
    # The prior knows x' - x = factor (the true change): every relative error
    # (one-step, per group, and both Jacobians' on the change) is |factor - 1|.
    A, B = _system()
    prior = LinearPrior.fit(_linear_data(np.eye(DX) + factor * (A - np.eye(DX)), factor * B))
    q = assess(prior, _linear_data(A, B, seed=7), GROUPS, truth=_truth(A, B), jacobian_tuples=25)
    for name in GROUPS:
        assert q.errors[name] == pytest.approx(expected, abs=1e-4)
    assert q.jacobian_A == pytest.approx(expected, abs=1e-4)
    assert q.jacobian_B == pytest.approx(expected, abs=1e-4)
    for a, b in q.jacobian_rows.values():
        assert a == pytest.approx(expected, abs=1e-4) and b == pytest.approx(expected, abs=1e-4)


def test_group_errors_are_relative_to_the_rms_change() -> None:
    x = np.zeros((2, DX))
    x_next = np.array([[1.0, 1.0, 2.0, 0.0], [-1.0, -1.0, 0.0, 2.0]])
    data = TransitionDataset(x, np.zeros((2, DU)), x_next, np.array(["t", "t"]), np.arange(2))
    pred = x_next + np.array([[0.5, 0.5, 0.0, 0.0], [0.5, 0.5, 1.0, 1.0]])
    errs = group_errors(pred, data, GROUPS)
    assert errs["a"] == pytest.approx(0.5)  # rms error 0.5, rms change 1
    assert errs["b"] == pytest.approx(np.sqrt(0.5) / np.sqrt(2.0))


def test_the_report_refuses_empty_data_and_renders_a_row_per_pair() -> None:
    A, B = _system()
    empty = _linear_data(A, B, n=0)
    with pytest.raises(ValueError, match="no transitions"):
        assess(LinearPrior.fit(_linear_data(A, B)), empty, GROUPS)
    q = assess(LinearPrior.fit(_linear_data(A, B)), _linear_data(A, B, seed=3), GROUPS)
    text = render([("linear", "held-out", q)], groups=tuple(GROUPS))
    assert text.splitlines()[2].startswith("| linear | held-out | 0.00 | 0.00 | - | - |")


def test_the_command_reports_every_shipped_network_on_its_held_out_task_and_free_motion(tiny_data, tmp_path):
    import json

    from adaptmpc.envs import TASKS
    from adaptmpc.experiments.cli import main

    out = tmp_path / "report"
    assert main(["prior-report", "--data", str(tiny_data), "--archs", "nn2", "--tuples", "30", "--jacobians", "2",
                 "--out", str(out), "--quiet"]) == 0
    rows = [json.loads(line) for line in (out / "prior-report.jsonl").read_text().splitlines()]
    assert [(r["prior"], r["data"]) for r in rows] == [(f"nn2 without {t}", d) for t in TASKS
                                                       for d in ("held-out", "free")] + [("nn2 on every task", "free")]
    for r in rows:
        assert set(r["errors"]) == {"q", "dq", "points", "point vel."}
        assert all(0 < v < 10 for v in r["errors"].values())
        assert r["n_jacobians"] == 2 and 0 < r["jacobian_A"] < 10 and 0 < r["jacobian_B"] < 10
    assert (out / "prior-report.md").read_text().count("| nn2 without") == 8


@pytest.mark.parametrize("argv, message", [
    (["--tuples", "0"], "--tuples must be >= 1"),
    (["--jacobians", "-1"], "--jacobians >= 0"),
    (["--archs", "nn3"], "--archs must list some of nn1, nn2, nn2s"),
])
def test_the_command_checks_its_values(tmp_path, capsys, argv, message):
    from adaptmpc.experiments.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["prior-report", "--data", str(tmp_path), *argv, "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_assess_checks_its_arguments_before_any_work() -> None:
    A, B = _system()
    prior, data = LinearPrior.fit(_linear_data(A, B)), _linear_data(A, B, seed=3)
    for kwargs, message in [({"max_tuples": 0}, "max_tuples must be an int >= 1"),
                            ({"max_tuples": -1}, "max_tuples must be an int >= 1"),
                            ({"jacobian_tuples": -2}, "jacobian_tuples must be an int >= 0"),
                            ({"seed": 1.5}, "seed must be an int >= 0")]:
        with pytest.raises(ValueError, match=message):
            assess(prior, data, GROUPS, **kwargs)
    with pytest.raises(ValueError, match="group 'c' must be a non-empty slice of the 4 state coordinates"):
        assess(prior, data, {"a": slice(0, 2), "c": slice(3, 9)})


def test_report_data_of_another_collection_policy_is_refused(tmp_path, tiny_data):
    from adaptmpc.experiments.prior_report import check_report_data

    (tmp_path / "free").mkdir()
    with pytest.raises(ValueError, match="not collected by collection policy"):
        check_report_data(tmp_path)
    warnings = check_report_data(tiny_data)  # collected with the standard data's seeds
    assert len(warnings) == 1 and "the shipped priors were trained on them" in warnings[0]
