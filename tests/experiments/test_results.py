"""The published results (adaptmpc.experiments.results, ``adaptmpc
results``): episode summaries (results/*.csv) and the tables rendered from
them; and the files `adaptmpc results summarize` and `render` read and
write: one writer at a time per file (the records' lock), every file
replaced in one step (a failed write leaves the old one), nothing written
outside --root, every field validated where it is read (and nothing written
that is then refused), files streamed with a cap on a line, and a marker's
message that shows what differs."""

from __future__ import annotations

from extras import requires

requires("test")

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc.experiments import records as records_module
from adaptmpc.experiments import results as R

ROOT = Path(__file__).resolve().parents[2]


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


# ================================================================== the files summarize and render read and write


TABLE = R.TABLES["ur5e-table"]  # a table of the UR5e: its records carry the robot's fingerprint


SPEC, PRIOR = "51632691f704e128", "nn2:ddd5ca733fcae85d"


def whole_record(method: str, task: str, seed: int, success: bool = True, **extra: object) -> dict:
    """A whole record (every field a records file's reader requires)."""
    rec = {"method": method, "task": task, "seed": seed, "success": success,
           "final_distance": 0.01 if success else 0.2, "first_success_step": 10 if success else None,
           "distances": [0.3, 0.01 if success else 0.2], "time_to_success": 2.5 if success else None,
           "task_spec": SPEC, "prior": PRIOR, "versions": {"adaptmpc": "0.1.0"}, "target_error": 0.0,
           "robot": TABLE.robot}
    rec.update(extra)
    return rec


def write_run(folder: Path, *recs: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return folder


def make_root(tmp_path: Path, every_summary: bool = False) -> Path:
    """A repository's root as `adaptmpc results` needs it: results/ (the
    published summaries, or only an empty folder), the package's
    experiments folder (where the rates files go) and the variants file."""
    root = tmp_path / "repo"
    (root / "python" / "adaptmpc" / "experiments").mkdir(parents=True)
    (root / "bench" / "research").mkdir(parents=True)
    shutil.copy(ROOT / "bench" / "research" / "variants.toml", root / "bench" / "research")
    if every_summary:
        shutil.copytree(ROOT / "results", root / "results")
    else:
        (root / "results").mkdir()
    (root / "docs").mkdir()
    return root


# A child process that runs the command line, after the set-up its first
# argument names: nothing, a cap on the size of a file it writes, or a pause
# before summarize writes (to widen the window of a race).
_CHILD = """
import sys, time
setup, argv = sys.argv[1], sys.argv[2:]
if setup.startswith("fsize="):
    import resource
    limit = int(setup.split("=")[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from adaptmpc.experiments import results
if setup.startswith("pause="):
    summarize, pause = results.summarize, float(setup.split("=")[1])
    def slow(*args, **kwargs):
        time.sleep(pause)
        return summarize(*args, **kwargs)
    results.summarize = slow
from adaptmpc.experiments.cli import main
sys.exit(main(argv))
"""


def start(args: list[str], setup: str = "none", cwd: Path | None = None) -> subprocess.Popen[str]:
    env = dict(os.environ)
    env.pop("ADAPTMPC_TRACEBACK", None)
    return subprocess.Popen([sys.executable, "-c", _CHILD, setup, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=env)


def run_cli(args: list[str], setup: str = "none", cwd: Path | None = None) -> tuple[int, str, str]:
    proc = start(args, setup, cwd)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def refused(args: list[str], *words: str, setup: str = "none") -> str:
    """The command fails with status 2 and one line naming every word."""
    code, out, err = run_cli(args, setup)
    assert code == 2, (code, out, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err, err
    return err


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------ concurrent summarizes serialize


def test_two_summarizes_at_once_keep_each_others_episodes(tmp_path):
    root = make_root(tmp_path)
    published = root / "results" / TABLE.source
    R.write_summary([R.episode_of(whole_record("oracle", "insert-cross", 0))], published)
    ra = write_run(tmp_path / "ra", whole_record("oracle", "insert-cross", 1))
    rb = write_run(tmp_path / "rb", whole_record("oracle", "insert-cross", 2))
    procs = [start(["results", "summarize", "--root", str(root), "--table", TABLE.name, "--run", str(run),
                    "--run", str(published)], setup="pause=3") for run in (ra, rb)]
    outcomes = [(p.communicate(timeout=120), p.returncode) for p in procs]
    outcomes = [(code, out, err) for (out, err), code in outcomes]
    assert [code for code, _, _ in outcomes] == [0, 0], outcomes
    # the second read the summary as the first left it: one wrote 2 episodes, the other 3
    assert sorted(out.split()[1] for _, out, _ in outcomes) == ["2", "3"], outcomes
    assert sorted(e.seed for e in R.read_summary(published)) == [0, 1, 2]
    assert files_in(root / "results") == [TABLE.source]  # no lock file left behind


# ------------------------------------------------------------------ a failed write leaves the old file


def test_a_summary_cut_short_by_a_file_size_limit_leaves_the_published_one(tmp_path):
    root = make_root(tmp_path)
    published = root / "results" / "arm-table.csv"
    shutil.copy(ROOT / "results" / "arm-table.csv", published)
    before = published.read_bytes()
    assert len(before) > 64 * 1024
    refused(["results", "summarize", "--root", str(root), "--table", "arm-table", "--run", str(published)],
            "arm-table.csv", "File too large", setup=f"fsize={64 * 1024}")
    assert published.read_bytes() == before
    assert files_in(root / "results") == ["arm-table.csv"]  # no temporary file, no lock left


def test_a_page_cut_short_by_a_file_size_limit_is_left_as_it_was(tmp_path):
    root = make_root(tmp_path, every_summary=True)
    page = root / "docs" / "big.md"
    page.write_text("filler line\n" * 8000 + "<!-- results:ur5e-table -->\nold\n<!-- /results:ur5e-table -->\n")
    before = page.read_bytes()
    assert len(before) > 64 * 1024
    refused(["results", "render", "--root", str(root)], "big.md", "File too large", setup=f"fsize={64 * 1024}")
    assert page.read_bytes() == before
    assert files_in(root / "docs") == ["big.md"]


def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary_one(tmp_path, monkeypatch):
    from adaptmpc import _files

    root = make_root(tmp_path, every_summary=True)
    page = root / "docs" / "page.md"
    page.write_text("<!-- results:ur5e-table -->\nold\n<!-- /results:ur5e-table -->\n")
    before = page.read_bytes()

    def no_space(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_files.os, "fsync", no_space)  # the data are written, not yet renamed
    with pytest.raises(OSError, match=r"page\.md.*No space left on device"):
        R.write_all(root)
    assert page.read_bytes() == before and files_in(root / "docs") == ["page.md"]
    out = root / "results" / "ur5e-table.csv"
    published = out.read_bytes()
    with pytest.raises(OSError, match=r"ur5e-table\.csv.*No space left on device"):
        R.summarize(TABLE, [whole_record("oracle", "insert-cross", 7)], out, replace=True)
    assert out.read_bytes() == published
    assert not [p for p in (root / "results").iterdir() if not p.name.endswith(".csv")]


def test_the_replaced_file_keeps_its_mode(tmp_path):
    from adaptmpc._files import write_atomically

    path = tmp_path / "f.txt"
    path.write_text("old")
    path.chmod(0o640)
    write_atomically(path, "new")
    assert path.read_text() == "new" and (path.stat().st_mode & 0o777) == 0o640
    assert files_in(tmp_path) == ["f.txt"]


# ------------------------------------------------------------------ nothing outside --root


def test_render_refuses_a_page_that_resolves_outside_the_root(tmp_path):
    root = make_root(tmp_path, every_summary=True)
    outside = tmp_path / "outside.md"
    outside.write_text("<!-- results:ur5e-table -->\nmine\n<!-- /results:ur5e-table -->\n")
    (root / "docs" / "evil.md").symlink_to(Path("..", "..", "outside.md"))
    with pytest.raises(ValueError, match=r"evil\.md.*outside"):
        R.render_all(root)
    refused(["results", "render", "--root", str(root)], "evil.md", "outside")
    refused(["results", "render", "--check", "--root", str(root)], "evil.md", "outside")
    assert outside.read_text() == "<!-- results:ur5e-table -->\nmine\n<!-- /results:ur5e-table -->\n"


def test_a_link_inside_the_root_is_written_where_it_lies(tmp_path):
    root = make_root(tmp_path, every_summary=True)
    target = root / "docs" / "real.md"
    target.write_text("<!-- results:ur5e-table -->\nold\n<!-- /results:ur5e-table -->\n")
    (root / "docs" / "alias.md").symlink_to("real.md")
    R.write_all(root)
    assert (root / "docs" / "alias.md").is_symlink() and "old" not in target.read_text()


def test_summarize_refuses_a_summary_that_resolves_outside_the_root(tmp_path):
    root = make_root(tmp_path)
    outside = tmp_path / "outside.csv"
    R.write_summary([R.episode_of(whole_record("oracle", "insert-cross", 0))], outside)
    before = outside.read_bytes()
    (root / "results" / TABLE.source).symlink_to(outside)
    run = write_run(tmp_path / "run", whole_record("oracle", "insert-cross", 0))
    refused(["results", "summarize", "--root", str(root), "--table", TABLE.name, "--run", str(run)],
            TABLE.source, "outside")
    assert outside.read_bytes() == before


# ------------------------------------------------------------------ fields validated where they are read


INJECTION = "=cmd|' /C calc'!A0"


@pytest.mark.parametrize("edit, field", [
    ({"prior": INJECTION}, "prior"), ({"task_spec": "+1+1"}, "task_spec"), ({"robot": "8b42 ec85"}, "robot"),
    ({"versions": {"adaptmpc": "@SUM(1)"}}, "versions"), ({"task_spec": "A" * 16}, "task_spec"),
    ({"prior": "nn2:" + "0" * 10_000}, "prior"),
])
def test_summarize_refuses_a_record_with_a_bad_free_field(tmp_path, edit, field):
    root = make_root(tmp_path)
    run = write_run(tmp_path / "run", whole_record("oracle", "insert-cross", 0), whole_record("oracle", "insert-cross", 1, **edit))
    refused(["results", "summarize", "--root", str(root), "--table", TABLE.name, "--run", str(run)],
            "episodes.jsonl, line 2", field)
    assert files_in(root / "results") == []  # nothing written
    with pytest.raises(ValueError, match=rf"episodes\.jsonl, line 2: .*{field}"):
        records_module.read_records(run / "episodes.jsonl", strict=True)
    # the other readers skip it, as any line that is not a record
    assert [r["seed"] for r in records_module.read_records(run / "episodes.jsonl")] == [0]
    # given directly, summarize refuses it too: it never writes what read_summary refuses
    out = tmp_path / "direct.csv"
    with pytest.raises(ValueError, match=field):
        R.summarize(TABLE, [whole_record("oracle", "insert-cross", 1, **edit)], out)
    assert not out.exists()


@pytest.mark.parametrize("cells, field", [
    (("oracle", "insert-cross", "0", "1", "0.01", "2.5", SPEC, INJECTION, "", "0", "0.1.0"), "prior"),
    (("oracle", "insert-cross", "0", "1", "0.01", "2.5", "-2+3", PRIOR, "", "0", "0.1.0"), "task_spec"),
    (("oracle", "insert-cross", "0", "1", "0.01", "2.5", SPEC, PRIOR, "", "0", "=1+1"), "adaptmpc"),
    (("=HYPERLINK(1)", "insert-cross", "0", "1", "0.01", "2.5", SPEC, PRIOR, "", "0", "0.1.0"), "method"),
    (("oracle", "insert-cross", "0", "1", "0.01", "2.5", "f" * 65, PRIOR, "", "0", "0.1.0"), "task_spec"),
])
def test_a_summary_line_with_a_bad_free_field_is_refused_naming_line_and_field(tmp_path, cells, field):
    import csv
    import io

    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows([R.COLUMNS, cells])
    path = tmp_path / "s.csv"
    path.write_text(buffer.getvalue())
    with pytest.raises(ValueError, match=rf"s\.csv, line 2: not a valid episode: {field} "):
        R.read_summary(path)


_FREE = st.one_of(st.text(max_size=24), st.from_regex(r"[0-9a-f]{1,20}", fullmatch=True),
                  st.from_regex(r"[a-z]{1,5}:[0-9a-f]{1,16}", fullmatch=True),
                  st.from_regex(r"[0-9]{1,3}(\.[0-9]{1,3}){0,3}", fullmatch=True))


@given(task_spec=_FREE, prior=st.one_of(st.none(), _FREE), version=_FREE,
       distance=st.floats(min_value=0, max_value=1e6), tts=st.one_of(st.none(), st.floats(min_value=0, max_value=1e4)))
def test_what_summarize_writes_read_summary_reads_back_the_same(tmp_path_factory, task_spec, prior, version, distance,
                                                                tts):
    """Whatever summarize accepts and writes, read_summary accepts, the
    same episode, and writing what it read gives the same file."""
    folder = tmp_path_factory.mktemp("round-trip")
    out = folder / "s.csv"
    rec = whole_record("oracle", "insert-cross", 3, task_spec=task_spec, prior=prior, versions={"adaptmpc": version},
                 final_distance=distance, time_to_success=tts)
    try:
        assert R.summarize(TABLE, [rec], out) == 1
    except ValueError:
        assert not out.exists()  # refused: nothing written
        return
    (back,) = R.read_summary(out)
    written = R.episode_of(rec)
    assert back.row() == written.row()
    assert (back.task_spec, back.prior, back.adaptmpc) == (task_spec, prior or "", version)
    again = folder / "again.csv"
    R.write_summary([back], again)
    assert again.read_bytes() == out.read_bytes()


# ------------------------------------------------------------------ files streamed, lines capped


def test_a_summary_with_a_huge_line_is_refused_naming_it_without_reading_it_all(tmp_path):
    path = tmp_path / "s.csv"
    with path.open("w") as fh:
        fh.write(",".join(R.COLUMNS) + "\n" + f"oracle,insert-cross,0,1,0.010000,2.50,{SPEC},{PRIOR},,0,0.1.0\n")
        fh.write("x" * (32 << 20) + "\n")
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"s\.csv: not a results summary \(line 3 is longer than"):
            R.read_summary(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < (4 << 20), peak  # a few lines at a time, not the file's 32 MiB
    refused(["results", "summarize", "--root", str(make_root(tmp_path)), "--table", TABLE.name, "--run", str(path)],
            "s.csv", "line 3 is longer than")


def test_a_records_line_over_the_cap_is_refused_naming_it_or_skipped(tmp_path, monkeypatch):
    monkeypatch.setattr(records_module, "MAX_LINE_BYTES", 64 << 10)
    path = write_run(tmp_path / "run", whole_record("oracle", "insert-cross", 0)) / "episodes.jsonl"
    huge = whole_record("oracle", "insert-cross", 1, distances=[0.5] * (2 << 20))  # a record, but 10 MB on one line
    with path.open("a") as fh:
        fh.write(json.dumps(huge) + "\n")
        fh.write(json.dumps(whole_record("oracle", "insert-cross", 2)) + "\n")
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"episodes\.jsonl, line 2: longer than 65536 bytes"):
            records_module.read_records(path, strict=True)
        assert [r["seed"] for r in records_module.read_records(path)] == [0, 2]  # the readers skip it
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < (2 << 20), peak


def test_a_summary_with_too_many_episodes_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(R, "MAX_EPISODES", 3)
    path = tmp_path / "s.csv"
    R.write_summary([R.episode_of(whole_record("oracle", "insert-cross", s)) for s in range(4)], path)
    with pytest.raises(ValueError, match=r"s\.csv, line 5: more than 3 episodes"):
        R.read_summary(path)


# ------------------------------------------------------------------ a marker's message shows what differs


@pytest.mark.parametrize("text, shown", [
    ("<!--\xa0results:headline -->\n<!-- /results:headline -->\n",
     "column 5: '\\xa0' (U+00A0 NO-BREAK SPACE) where ' ' (U+0020 SPACE) belongs"),
    ("<!-- results:headline  -->\n<!-- /results:headline -->\n",
     "column 23: ' ' (U+0020 SPACE) where '-' (U+002D HYPHEN-MINUS) belongs"),
    ("<!-- results:headline --> \n<!-- /results:headline -->\n",
     "column 26: ' ' (U+0020 SPACE) follows it"),
    ("<!-- results:headline -->\t\n<!-- /results:headline -->\n",
     "column 26: '\\t' (U+0009 CHARACTER TABULATION) follows it"),
    ("<!-- results:Headline -->\n<!-- /results:Headline -->\n",
     "column 14: 'H' (U+0048 LATIN CAPITAL LETTER H) in the name"),
])
def test_a_bad_marker_says_where_it_differs(tmp_path, text, shown):
    root = make_root(tmp_path, every_summary=True)
    (root / "docs" / "page.md").write_text(text)
    with pytest.raises(ValueError) as info:
        R.render_all(root)
    assert "page.md, line 1" in str(info.value) and shown in str(info.value), str(info.value)


def test_a_bad_marker_is_one_line_from_the_command_line(tmp_path):
    root = make_root(tmp_path, every_summary=True)
    (root / "docs" / "page.md").write_text("<!--\xa0results:headline -->\n<!-- /results:headline -->\n")
    refused(["results", "render", "--check", "--root", str(root)], "page.md, line 1", "U+00A0 NO-BREAK SPACE")
