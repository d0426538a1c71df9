"""The files `adaptmpc results summarize` and `render` read and write: one
writer at a time per file (the records' lock), every file replaced in one
step (a failed write leaves the old one), nothing written outside --root,
every field validated where it is read (and nothing written that is then
refused), files streamed with a cap on a line, and a marker's message that
shows what differs."""

from __future__ import annotations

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
TABLE = R.TABLES["ur5e-table"]  # a table of the UR5e: its records carry the robot's fingerprint
SPEC, PRIOR = "51632691f704e128", "nn2:ddd5ca733fcae85d"


def record(method: str, task: str, seed: int, success: bool = True, **extra: object) -> dict:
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


# ------------------------------------------------------------------ 1: concurrent summarizes serialize


def test_two_summarizes_at_once_keep_each_others_episodes(tmp_path):
    root = make_root(tmp_path)
    published = root / "results" / TABLE.source
    R.write_summary([R.episode_of(record("oracle", "insert-cross", 0))], published)
    ra = write_run(tmp_path / "ra", record("oracle", "insert-cross", 1))
    rb = write_run(tmp_path / "rb", record("oracle", "insert-cross", 2))
    procs = [start(["results", "summarize", "--root", str(root), "--table", TABLE.name, "--run", str(run),
                    "--run", str(published)], setup="pause=3") for run in (ra, rb)]
    outcomes = [(p.communicate(timeout=120), p.returncode) for p in procs]
    outcomes = [(code, out, err) for (out, err), code in outcomes]
    assert [code for code, _, _ in outcomes] == [0, 0], outcomes
    # the second read the summary as the first left it: one wrote 2 episodes, the other 3
    assert sorted(out.split()[1] for _, out, _ in outcomes) == ["2", "3"], outcomes
    assert sorted(e.seed for e in R.read_summary(published)) == [0, 1, 2]
    assert files_in(root / "results") == [TABLE.source]  # no lock file left behind


# ------------------------------------------------------------------ 2: a failed write leaves the old file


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
        R.summarize(TABLE, [record("oracle", "insert-cross", 7)], out, replace=True)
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


# ------------------------------------------------------------------ 3: nothing outside --root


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
    R.write_summary([R.episode_of(record("oracle", "insert-cross", 0))], outside)
    before = outside.read_bytes()
    (root / "results" / TABLE.source).symlink_to(outside)
    run = write_run(tmp_path / "run", record("oracle", "insert-cross", 0))
    refused(["results", "summarize", "--root", str(root), "--table", TABLE.name, "--run", str(run)],
            TABLE.source, "outside")
    assert outside.read_bytes() == before


# ------------------------------------------------------------------ 4: fields validated where they are read

INJECTION = "=cmd|' /C calc'!A0"


@pytest.mark.parametrize("edit, field", [
    ({"prior": INJECTION}, "prior"), ({"task_spec": "+1+1"}, "task_spec"), ({"robot": "8b42 ec85"}, "robot"),
    ({"versions": {"adaptmpc": "@SUM(1)"}}, "versions"), ({"task_spec": "A" * 16}, "task_spec"),
    ({"prior": "nn2:" + "0" * 10_000}, "prior"),
])
def test_summarize_refuses_a_record_with_a_bad_free_field(tmp_path, edit, field):
    root = make_root(tmp_path)
    run = write_run(tmp_path / "run", record("oracle", "insert-cross", 0), record("oracle", "insert-cross", 1, **edit))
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
        R.summarize(TABLE, [record("oracle", "insert-cross", 1, **edit)], out)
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
    rec = record("oracle", "insert-cross", 3, task_spec=task_spec, prior=prior, versions={"adaptmpc": version},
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


# ------------------------------------------------------------------ 5: files streamed, lines capped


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
    path = write_run(tmp_path / "run", record("oracle", "insert-cross", 0)) / "episodes.jsonl"
    huge = record("oracle", "insert-cross", 1, distances=[0.5] * (2 << 20))  # a record, but 10 MB on one line
    with path.open("a") as fh:
        fh.write(json.dumps(huge) + "\n")
        fh.write(json.dumps(record("oracle", "insert-cross", 2)) + "\n")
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
    R.write_summary([R.episode_of(record("oracle", "insert-cross", s)) for s in range(4)], path)
    with pytest.raises(ValueError, match=r"s\.csv, line 5: more than 3 episodes"):
        R.read_summary(path)


# ------------------------------------------------------------------ 6: a marker's message shows what differs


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
