"""The published results: episode summaries (results/*.csv) and the tables
rendered from them (adaptmpc.experiments.results, ``adaptmpc results``)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from adaptmpc.experiments import results as R

ROOT = Path(__file__).resolve().parents[1]


def record(method: str, task: str, seed: int, success: bool, **extra) -> dict:
    rec = {"method": method, "task": task, "seed": seed, "success": success, "final_distance": 0.01 if success else 0.2,
           "time_to_success": 2.5 if success else None, "task_spec": "51632691f704e128", "prior": "nn2:ddd5ca733fcae85d",
           "versions": {"adaptmpc": "0.1.0"}, "target_error": 0.0}
    rec.update(extra)
    return rec


def test_a_summary_round_trips(tmp_path):
    eps = [R.episode_of(record("oracle", "insert-cross", s, s % 2 == 0)) for s in range(4)]
    path = tmp_path / "s.csv"
    assert R.write_summary(reversed(eps), path) == 4
    assert R.read_summary(path) == sorted(eps, key=lambda e: e.seed)
    assert R.counts_of(R.read_summary(path)) == {"oracle": {"insert-cross": [2, 4]}}


@pytest.mark.parametrize("line, what", [
    ("oracle,insert-cross,x,1,0.01,2.5,a,nn2:b,,0,0.1.0", "does not parse"),
    ("oracle,insert-cross,0,2,0.01,2.5,a,nn2:b,,0,0.1.0", "does not parse"),
    ("oracle,insert-cross,0,1,nan,2.5,a,nn2:b,,0,0.1.0", "not a valid episode"),
    ("oracle,insert-cross,0,1,0.01,inf,a,nn2:b,,0,0.1.0", "not a valid episode"),
    ("oracle,insert-cross,0,1,0.01,2.5,a,nn2:b,,nan,0.1.0", "not a valid episode"),
    ("oracle,insert-cross,+0,1,0.01,2.5,a,nn2:b,,0,0.1.0", "not a valid episode"),
    ("oracle,insert-cross,0,1,0.01", "fields, expected"),
    ("oracle,insert-cross,0,1,0.01,2.5,a b,nn2:b,,0,0.1.0", "not a valid episode"),
])
def test_a_bad_summary_line_is_refused_naming_the_line(tmp_path, line, what):
    path = tmp_path / "s.csv"
    path.write_text(",".join(R.COLUMNS) + "\n" + line + "\n")
    with pytest.raises(ValueError, match=rf"s\.csv, line 2: .*{what}"):
        R.read_summary(path)


def test_a_failed_episode_may_have_been_within_the_threshold_once(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text(",".join(R.COLUMNS) + "\nadapt-nn2,block-stack,19,0,0.134935,1.00,a,nn2:b,,0,0.1.0\n")
    (ep,) = R.read_summary(path)
    assert not ep.success and ep.time_to_success == 1.0


def test_a_summary_that_is_not_text_is_refused_naming_it(tmp_path):
    path = tmp_path / "s.csv"
    path.write_bytes(",".join(R.COLUMNS).encode() + b"\n\xff\xfe\n")
    with pytest.raises(ValueError, match=r"s\.csv: not a results summary"):
        R.read_summary(path)
    path.write_text(",".join(R.COLUMNS) + "\n" + "x" * 200_000 + "\n")
    with pytest.raises(ValueError, match=r"s\.csv: not a results summary"):
        R.read_summary(path)


def test_a_summary_refuses_another_header_and_an_episode_twice(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("method,task\n")
    with pytest.raises(ValueError, match="not a results summary"):
        R.read_summary(path)
    line = "oracle,insert-cross,0,1,0.010000,2.50,a,nn2:b,,0,0.1.0\n"
    path.write_text(",".join(R.COLUMNS) + "\n" + line + line)
    with pytest.raises(ValueError, match="line 3: .*listed twice"):
        R.read_summary(path)


def test_summarize_keeps_what_the_table_shows_once_each(tmp_path):
    table = R.TABLES["ur5e-payload"]
    robot = table.robot
    recs = [record("oracle", "insert-cylinder", 3, True, robot=robot),
            record("oracle", "insert-cylinder", 3, True, robot=robot),   # the same episode again (another run): once
            record("oracle", "insert-cylinder", 7, True, robot=robot),   # the oracle's seeds are 0-4 there
            record("ours-adapt-nn2", "insert-cylinder-2kg", 7, True, robot=robot),
            record("ours-adapt-nn2", "insert-cylinder-2kg", 8, True),    # another robot (the arm)
            record("zero", "insert-cylinder", 1, False, robot=robot),    # not one of the table's methods
            record("adapt-nn2-tvk", "insert-cylinder", 1, True, robot=robot)]  # an old id, renamed
    out = tmp_path / "p.csv"
    assert R.summarize(table, recs, out, renamed={"adapt-nn2-tvk": "ours-adapt-nn2"}) == 3
    eps = R.read_summary(out)
    assert {(e.method, e.task, e.seed, e.success) for e in eps} == {
        ("oracle", "insert-cylinder", 3, True), ("ours-adapt-nn2", "insert-cylinder-2kg", 7, True),
        ("ours-adapt-nn2", "insert-cylinder", 1, True)}
    with pytest.raises(ValueError, match="no episode of the table ur5e-payload"):
        R.summarize(table, [record("zero", "insert-cylinder", 1, False, robot=robot)], tmp_path / "none.csv")
    assert not (tmp_path / "none.csv").exists()
    with pytest.raises(ValueError, match="two records of oracle on insert-cylinder, seed 3, differ"):
        R.summarize(table, [record("oracle", "insert-cylinder", 3, True, robot=robot),
                            record("oracle", "insert-cylinder", 3, True, robot=robot, prior="other")], out)
    # a run of one method does not drop the published episodes of the others
    with pytest.raises(ValueError, match="holds 2 episodes the runs given do not"):
        R.summarize(table, [record("oracle", "insert-cylinder", 3, True, robot=robot)], out)
    assert len(R.read_summary(out)) == 3  # nothing written
    assert R.summarize(table, [record("oracle", "insert-cylinder", 3, True, robot=robot), *eps], out) == 3
    assert R.summarize(table, [record("oracle", "insert-cylinder", 3, True, robot=robot)], out, replace=True) == 1
    text = R.render_table(table, eps)
    assert "| 2 kg | 1/1, 2.5 s |" in text and "| 0 kg | 1/1, 2.5 s | 0/0 | 0/0 | 1/1, 2.5 s |" in text
    assert "results/ur5e-payload.csv" in text and "bench_shifts.py" in text


def test_the_render_rewrites_only_between_markers_and_check_sees_a_change(tmp_path):
    root = tmp_path / "repo"
    (root / "python" / "adaptmpc" / "experiments").mkdir(parents=True)
    shutil.copytree(ROOT / "results", root / "results")
    shutil.copytree(ROOT / "bench" / "research", root / "bench" / "research")
    (root / "docs").mkdir()
    page = root / "docs" / "page.md"
    page.write_text("before\n<!-- results:ur5e-table -->\nold figures\n<!-- /results:ur5e-table -->\nafter\n")
    assert page in R.stale_files(root)
    changed = R.write_all(root)
    assert page in changed and R.stale_files(root) == []
    text = page.read_text()
    assert text.startswith("before\n<!-- results:ur5e-table -->\n| method |") and text.endswith("after\n")
    assert "old figures" not in text
    rates = root / "python" / "adaptmpc" / "experiments" / "measured_rates.json"
    assert rates.is_file()  # the demo's rates come from the same summaries
    rates.write_text("{}")
    assert R.stale_files(root) == [rates]
    page.write_text("<!-- results:no-such-table -->\n<!-- /results:no-such-table -->\n")
    with pytest.raises(ValueError, match="unknown table 'no-such-table'"):
        R.render_all(root)
    for text, what in (("<!-- results:ur5e-table -->\n", "never closed"),
                       ("<!-- results:ur5e-table -->\n<!-- results:headline -->\n<!-- /results:headline -->\n"
                        "<!-- /results:ur5e-table -->\n", "inside the table 'ur5e-table'"),
                       ("<!-- /results:headline -->\n", "closes no open table"),
                       ("<!--results:headline-->\n<!-- /results:headline -->\n", "must read"),
                       ("<!-- results:Headline -->\n<!-- /results:Headline -->\n", "must read")):
        page.write_text(text)
        with pytest.raises(ValueError, match=what):
            R.render_all(root)
    (root / "results" / "ur5e-table.csv").unlink()
    page.write_text("")
    with pytest.raises(ValueError, match="ur5e-table.csv is missing: make its episodes"):
        R.render_all(root)


def test_the_command_line(tmp_path, capsys):
    from adaptmpc.experiments.cli import main

    with pytest.raises(SystemExit):
        main(["results", "summarize", "--root", str(ROOT), "--run", str(tmp_path)])  # no --table
    assert "--table" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["results", "render", "--root", str(tmp_path)])  # not the repository
    assert "--root must be the repository's root" in capsys.readouterr().err
    assert main(["results", "render", "--check", "--root", str(ROOT)]) == 0
    assert "every table equals" in capsys.readouterr().out


def test_a_table_may_take_its_baseline_row_from_another_summary(tmp_path):
    """The cable table's 0 N row is the approach table's episodes: summarize
    takes a summary's episodes beside an evaluation's records (each once)."""
    from adaptmpc.experiments.cli import main

    table = R.TABLES["ur5e-cable-approach"]
    baseline = [e for e in R.read_summary(ROOT / "results" / "ur5e-approach.csv") if table.selects(e)]
    assert len(baseline) == 320  # three learned methods on 100 episodes, the oracle on 20
    rec = record("ours-adapt-nn2", "insert-cross-cable-60N-approach", 4, True, robot=table.robot)
    out = tmp_path / "cable.csv"
    assert R.summarize(table, [*R.read_summary(ROOT / "results" / "ur5e-approach.csv"), rec, rec], out) == 321
    text = R.render_table(table, R.read_summary(out))
    payload = R.render_table(R.TABLES["ur5e-payload-approach"],
                             R.read_summary(ROOT / "results" / "ur5e-payload-approach.csv"))
    (unloaded,) = [line for line in payload.splitlines() if line.startswith("| 0 kg |")]
    assert unloaded.replace("| 0 kg |", "| 0 N |") in text  # the same episodes: the approach table's
    assert "| 60 N | 1/1, 2.5 s | 0/0 | 0/0 | 0/0 |" in text
    root = tmp_path / "repo"
    shutil.copytree(ROOT / "results", root / "results")
    shutil.copytree(ROOT / "python" / "adaptmpc" / "experiments", root / "python" / "adaptmpc" / "experiments")
    (root / "bench" / "research").mkdir(parents=True)
    shutil.copy(ROOT / "bench" / "research" / "variants.toml", root / "bench" / "research")
    published = root / "results" / "ur5e-cable-approach.csv"
    with pytest.raises(SystemExit):  # the published cable rows are not among the runs: refused, nothing lost
        main(["results", "summarize", "--root", str(root), "--table", table.name,
              "--run", str(root / "results" / "ur5e-approach.csv")])
    assert len(R.read_summary(published)) > 320
    assert main(["results", "summarize", "--root", str(root), "--table", table.name,
                 "--run", str(root / "results" / "ur5e-approach.csv"), "--replace"]) == 0
    assert len(R.read_summary(published)) == 320
    with pytest.raises(SystemExit):
        main(["results", "summarize", "--root", str(root), "--table", table.name, "--run", str(tmp_path / "no.csv")])


def test_a_record_and_its_summary_line_are_one_episode(tmp_path):
    """An evaluation's record keeps full precision, a summary six decimals
    of the distance and two of the time: given both, summarize keeps one."""
    table = R.TABLES["ur5e-approach"]
    (line,) = [e for e in R.read_summary(ROOT / "results" / "ur5e-approach.csv")
               if (e.method, e.task, e.seed) == ("ours-adapt-nn2", "insert-cross-approach", 3)]
    rec = record(line.method, line.task, line.seed, line.success, robot=line.robot, task_spec=line.task_spec,
                 prior=line.prior, final_distance=line.final_distance + 1e-9,
                 time_to_success=line.time_to_success + 1e-4, versions={"adaptmpc": line.adaptmpc})
    assert R.summarize(table, [line, rec], tmp_path / "one.csv") == 1
    worse = dict(rec, final_distance=line.final_distance + 1e-3)
    with pytest.raises(ValueError, match="differ"):
        R.summarize(table, [line, worse], tmp_path / "two.csv")


def test_the_demos_rates_say_what_each_was_measured_on():
    """The rates file gives each rate's task fingerprint and prior (the
    summary's), so that the demo quotes it only for the same task and priors."""
    import json

    from adaptmpc.experiments.table import measured_on

    table = R.TABLES["ur5e-approach"]
    episodes = R.read_summary(ROOT / "results" / "ur5e-approach.csv")
    rates = json.loads(R.rates_of([(table, episodes)]))
    mine = [e for e in episodes if e.method == "ours-adapt-nn2" and e.task == "insert-cylinder-approach"]
    assert rates["measured_on"]["ours-adapt-nn2"]["insert-cylinder-approach"] == [mine[0].task_spec, mine[0].prior]
    assert mine[0].task_spec and mine[0].prior.startswith("nn2:")
    shipped = ROOT / "python" / "adaptmpc" / "experiments" / "measured_rates_robots" / f"{table.robot}.json"
    assert measured_on("ours-adapt-nn2", "insert-cylinder-approach", shipped) == (mine[0].task_spec, mine[0].prior)
    assert measured_on("ours-adapt-nn2", "no-such-task", shipped) == ("", "")
    other = [dataclasses.replace(mine[0], seed=99, task_spec="0123456789abcdef")]
    rates = json.loads(R.rates_of([(dataclasses.replace(table, seeds=(*table.seeds, 99)), episodes + other)]))
    assert rates["measured_on"]["ours-adapt-nn2"]["insert-cylinder-approach"][0] == R.MIXED


def test_summarize_says_when_a_run_holds_no_records(tmp_path, capsys):
    from adaptmpc.experiments.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "episodes.jsonl").write_text("not a record\n{}\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["results", "summarize", "--root", str(ROOT), "--table", "ur5e-table", "--run", str(run)])
    assert exit_info.value.code == 2 and "holds no episode records" in capsys.readouterr().err
