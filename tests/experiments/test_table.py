"""The paper's table and the new-task table (adaptmpc.experiments.table):
rendered numbers equal the JSON lines; a killed run resumes with nothing
lost and nothing repeated; records carry versions and the target error; the
demo's measured rates are read from a table run; bad arguments are refused;
the Ray and local backends give identical episodes; the new-task table
renders ours beside the paper's robot."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from adaptmpc.envs import NEW_TASKS
from adaptmpc.experiments.methods import METHODS
from adaptmpc.experiments.records import tally
from adaptmpc.experiments.table import render_markdown


def test_rendered_table_equals_the_json_lines():
    rng_records = []
    outcomes = {("adapt-nn2", "insert-cylinder"): [1, 0, 1], ("adapt-nn2", "stack-square"): [0, 0, 1],
                ("nn2-only", "insert-cross"): [1, 1, 1]}
    for (method, task), wins in outcomes.items():
        for seed, w in enumerate(wins):
            rng_records.append({"method": method, "task": task, "seed": seed, "success": bool(w)})
    counts = tally(rng_records)
    text = render_markdown(counts, ["adapt-nn2", "nn2-only"])
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in text.splitlines()[2:] if line}
    full = rows["adaptation + network #2 (the paper's full method) (`adapt-nn2`)"]
    assert full[:5] == ["2/3", "0/0", "0/0", "1/3", "3/6"]
    assert full[5] == f"{' / '.join(map(str, METHODS['adapt-nn2'].paper))}; 75"
    assert rows["network #2 without adaptation (`nn2-only`)"][:5] == ["0/0", "3/3", "0/0", "0/0", "3/3"]
    # only the chosen seeds count
    assert tally(rng_records, seeds=[0])["adapt-nn2"]["insert-cylinder"] == [1, 1]


def test_a_killed_table_run_resumes_with_nothing_lost_or_repeated(tmp_path):
    cmd = [sys.executable, "-m", "adaptmpc", "table", "--methods", "zero", "--seeds", "0-29", "--out", str(tmp_path),
           "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    path = tmp_path / "episodes.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not path.exists() or len(path.read_text().splitlines()) < 5):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = len(path.read_text().splitlines())
    assert 5 <= partial < 120  # killed mid-run
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in path.read_text().splitlines()]
    keys = [(r["task"], r["seed"]) for r in records]
    assert len(keys) == len(set(keys)) == 120  # 4 tasks x 30 seeds, each once
    table = (tmp_path / "table.md").read_text()
    assert re.search(r"\| zero torque \(`zero`\) \| 0/30 \| 0/30 \| 0/30 \| 0/30 \| 0/120 \|", table)
    assert {"python", "adaptmpc", "numpy", "mujoco"} <= set(records[0]["versions"])
    assert records[0]["time_to_success"] is None and "step_time_max" in records[0]
    rates = json.loads((tmp_path / "rates.json").read_text())
    assert rates["seeds"] == list(range(30))
    assert rates["successes"] == {"zero": {t: [0, 30] for t in ("insert-cylinder", "insert-cross", "stack-cylinder",
                                                                 "stack-square")}}


def test_the_measured_rates_the_demo_prints_are_read_from_a_table_run(tmp_path):
    from adaptmpc.experiments.table import measured_rate

    path = tmp_path / "rates.json"
    path.write_text(json.dumps({"seeds": list(range(25)), "successes": {"adapt-nn2": {"insert-cylinder": [7, 25]}}}))
    assert measured_rate("adapt-nn2", "insert-cylinder", path) == (7, 25, "0-24")
    assert measured_rate("adapt-nn2", "stack-square", path) is None
    assert measured_rate("oracle", "insert-cylinder", path) is None
    assert measured_rate("adapt-nn2", "insert-cylinder", tmp_path / "missing.json") is None
    path.write_text(json.dumps({"seeds": [3, 9], "successes": {"adapt-nn2": {"insert-cylinder": [1, 2]}}}))
    assert measured_rate("adapt-nn2", "insert-cylinder", path) == (1, 2, "3,9")
    for bad in ([3, 0], [5, 2], "7/25"):
        path.write_text(json.dumps({"seeds": [0], "successes": {"adapt-nn2": {"insert-cylinder": bad}}}))
        with pytest.raises(ValueError, match="must be \\[successes, trials\\] with trials >= 1"):
            measured_rate("adapt-nn2", "insert-cylinder", path)
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a rates file"):
        measured_rate("adapt-nn2", "insert-cylinder", path)


@pytest.mark.parametrize("argv, message", [
    (["--methods", "bogus"], "--methods: unknown method 'bogus'"),
    (["--seeds", "-3"], "--seeds must list non-negative seeds"),
])
def test_table_rejects_bad_arguments(tmp_path, argv, message):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "table", "--out", str(tmp_path), *argv],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2 and message in result.stderr


def test_robustness_records_carry_the_target_error_and_bad_offsets_are_rejected(tmp_path):
    from adaptmpc.envs import make
    from adaptmpc.experiments.evaluate import evaluate

    rec = list(evaluate(["stack-cylinder"], ["zero"], [0], tmp_path, progress=False, target_error=0.01))[0]
    assert rec["target_error"] == 0.01
    env = make("stack-cylinder", target_error=0.01)
    env.reset(seed=0)
    shift = env.targets_given - env.targets_true
    assert abs(float(shift[0, 2])) < 1e-12 and abs(float((shift[0, :2] ** 2).sum()) ** 0.5 - 0.01) < 1e-12
    with pytest.raises(ValueError, match="target_error must be finite and >= 0"):
        list(evaluate(["stack-cylinder"], ["zero"], [0], tmp_path, progress=False, target_error=-1.0))
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "robustness", "--offsets", "abc", "--out", str(tmp_path)],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2 and "--offsets must be" in result.stderr


def test_ray_and_local_backends_give_identical_episodes(tmp_path):
    requires("ray")
    base = [sys.executable, "-m", "adaptmpc", "eval", "--method", "adapt-nn2", "--task", "stack-cylinder", "--trials",
            "2", "--seed", "3", "--quiet"]
    local = subprocess.run([*base, "--out", str(tmp_path / "local")], capture_output=True, text=True, check=False)
    assert local.returncode == 0, local.stderr
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    ray = subprocess.run([*base, "--out", str(tmp_path / "ray"), "--backend", "ray", "--workers", "2"],
                         capture_output=True, text=True, check=False, env=env, timeout=300)
    assert ray.returncode == 0, ray.stderr
    timing = {"wall_time", "step_time_mean", "step_time_max", "step_times"}

    def episodes(folder):
        recs = [json.loads(line) for line in (tmp_path / folder / "episodes.jsonl").read_text().splitlines()]
        for r in recs:
            for k in timing:
                r.pop(k)
            for k in ("estimator_s", "prior_s", "planner_s", "plan_models_s"):
                r["diagnostics"].pop(k)
        return sorted(recs, key=lambda r: r["seed"])

    a, b = episodes("local"), episodes("ray")
    assert len(a) == len(b) == 2
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN-safe equality


def test_the_new_task_table_renders_ours_beside_the_robot():
    from adaptmpc.experiments.table import render_robot_markdown

    counts = {"ours-adapt-nn2": {t: [k, 25] for k, t in enumerate(NEW_TASKS, start=20)}}
    text = render_robot_markdown(counts, ["ours-adapt-nn2", "oracle"])
    lines = text.splitlines()
    assert lines[0] == "| method | " + " | ".join(NEW_TASKS) + " | total |"
    assert lines[2].endswith("| 20/25 | 21/25 | 22/25 | 23/25 | 24/25 | 25/25 | 135/150 |")
    assert lines[3].endswith("| 0/0 | 0/0 | 0/0 | 0/0 | 0/0 | 0/0 | 0/0 |")
    assert "| paper, physical robot: adaptation + network #2 (full method) | 5/5 | 4/5 | 4/5 | 4/5 | 4/5 |" in text
    assert "| paper, physical robot: network #2 alone | 3/5 | 3/5 | 4/5 | — | — | — | |" in text
