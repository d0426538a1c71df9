"""Episode records on disk: one JSON object per line in ``episodes.jsonl``,
appended as each episode finishes. This module is the only one that reads or
writes that file: the writer (:class:`RecordLog`, one at a time per file),
resuming (which episodes are done), tallies, and finding one episode.

A line that is not a record (torn by an interrupted write, edited by hand, a
field of the wrong type, a second copy of an episode) is never counted: every
reader skips it (:func:`parse_record` validates each line once, where it is
read), and the writer moves it to ``episodes.rejected.jsonl`` beside the
records and says how many it set aside. The records file must be a regular
file (a FIFO or a device would hang or never end): anything else is refused
with a ValueError before it is opened.

Files are read a line at a time, and a line longer than
:data:`MAX_LINE_BYTES` is not a record (the readers skip it unread; the
writer sets it aside). The free strings of a record are checked for their
form: the task's and the robot's fingerprints are hex digits, the prior's is
``KIND:HEX``, versions are versions (none can hold a spreadsheet's formula,
a comma or a quote). A reader that must not skip an episode (``adaptmpc
results summarize``: :func:`iter_records` with ``strict``) refuses a line
that is an episode's record with a bad field instead, naming the file, the
line and the field.

The lock a writer holds (:func:`lock_path_of`) is the one lock of the
package's files: ``adaptmpc results`` takes it (:func:`locked`) around the
whole read-modify-write of a summary, a page or a rates file.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import math
import os
import re
import stat
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

from adaptmpc._files import write_atomically

log = logging.getLogger(__name__)

RECORDS_FILE = "episodes.jsonl"
REJECTED_FILE = "episodes.rejected.jsonl"
EpisodeKey = tuple[str, str, int]  # (task, method, seed)
Record = dict[str, Any]
Tally = dict[str, dict[str, list[int]]]  # {method: {task: [successes, trials]}}
REQUIRED = ("task", "method", "seed", "success", "final_distance", "first_success_step", "distances")
# The longest line a reader reads (bytes, without its newline): a record of a
# 200-step episode, its traces included, is about 100 kB.
MAX_LINE_BYTES = 16 << 20
# How long a writer of the results waits for another one's lock (s).
LOCK_WAIT = 60.0

# The forms of a record's free strings (columns of the summaries: see
# adaptmpc.experiments.results): a fingerprint, a prior's digest, a version.
FINGERPRINT = re.compile(r"[0-9a-f]{1,64}")
PRIOR_DIGEST = re.compile(r"[a-z][a-z0-9]{0,15}:[0-9a-f]{1,64}")
VERSION = re.compile(r"[0-9][0-9A-Za-z.+_-]{0,63}")


def _matches(form: re.Pattern[str], v: object) -> bool:
    return isinstance(v, str) and form.fullmatch(v) is not None


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: object, low: float = -math.inf) -> bool:
    """A finite JSON number (not a bool) >= low."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= low


def _numbers(v: object, low: float = -math.inf) -> bool:
    return isinstance(v, list) and all(_is_number(e, low) for e in v)


def _numbers_or_nan(v: object) -> bool:
    """A list of JSON numbers (NaN, which the writer uses for "not measured", included)."""
    return isinstance(v, list) and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v)


# The diagnostics the episode plot draws.
_PLOTTED = ("beta", "N", "rho")
# The deepest nesting of a record (an object of lists of lists: the actions).
MAX_RECORD_DEPTH = 4


def _depth(value: object) -> int:
    """How deeply JSON containers nest in ``value`` (without recursion)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (list, dict)):
            deepest = max(deepest, level)
            stack.extend((e, level + 1) for e in (item.values() if isinstance(item, dict) else item)
                         if isinstance(e, (list, dict)))
    return deepest


# What each field of a record must be, when it is there (the fields of
# REQUIRED must be): the readers (the tallies, the plots, resuming) use them
# without looking again. Long lists of per-step numbers that only the
# benchmarks read (costs, actions, step times, diagnostics) are checked for
# their type, not entry by entry.
_FIELD_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "task": (lambda v: isinstance(v, str) and bool(v), "a task name"),
    "method": (lambda v: isinstance(v, str) and bool(v), "a method id"),
    "seed": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "success": (lambda v: isinstance(v, bool), "true or false"),
    "final_distance": (lambda v: _is_number(v, 0.0), "a finite distance >= 0"),
    "first_success_step": (lambda v: v is None or (_is_int(v) and v >= 0), "null or a step >= 0"),
    "time_to_success": (lambda v: v is None or _is_number(v, 0.0), "null or seconds >= 0"),
    "distances": (lambda v: _numbers(v, 0.0) and len(v) > 0, "a list of finite distances >= 0"),
    "contacts": (lambda v: isinstance(v, list) and all(isinstance(e, bool) for e in v), "a list of true/false"),
    "dt": (lambda v: _is_number(v) and 0 < v <= 10, "a control step in (0, 10] s"),
    "target_error": (lambda v: _is_number(v, 0.0), "a finite target error >= 0 (m)"),
    "task_spec": (lambda v: _matches(FINGERPRINT, v), "a task fingerprint (1 to 64 hex digits, 0-9a-f)"),
    "prior": (lambda v: v is None or _matches(PRIOR_DIGEST, v), "null or a prior's digest (KIND:HEX)"),
    "robot": (lambda v: _matches(FINGERPRINT, v), "a robot's fingerprint (1 to 64 hex digits, 0-9a-f)"),
    "versions": (lambda v: isinstance(v, dict) and all(_matches(VERSION, e) for e in v.values()),
                 "an object of versions (a digit, then letters, digits and .+_-)"),
    "diagnostics": (lambda v: isinstance(v, dict) and all(isinstance(e, list) for e in v.values())
                    and all(_numbers_or_nan(v[k]) for k in _PLOTTED if k in v),
                    "an object of lists (beta, N and rho lists of numbers)"),
    "costs": (lambda v: isinstance(v, list), "a list"),
    "actions": (lambda v: isinstance(v, list), "a list"),
    "step_times": (lambda v: isinstance(v, list), "a list"),
}


class RecordsInUseError(RuntimeError):
    """Another process is writing the same records file."""


def records_path(folder_or_file: Path) -> Path:
    """``folder/episodes.jsonl`` for a folder, the path itself for a file."""
    path = Path(folder_or_file)
    return path / RECORDS_FILE if path.is_dir() else path


def episode_key(record: Record) -> EpisodeKey:
    return str(record["task"]), str(record["method"]), int(record["seed"])


def record_problem(rec: object) -> str | None:
    """What is wrong with ``rec`` as a record (a field missing or of the
    wrong type), or None when it is one."""
    if not isinstance(rec, dict):
        return f"not a JSON object but {type(rec).__name__}"
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        return f"no {', '.join(missing)}"
    for name, (ok, what) in _FIELD_CHECKS.items():
        if name in rec and not ok(rec[name]):
            return f"{name} must be {what}, got {rec[name]!r:.60}"
    if _depth(rec) > MAX_RECORD_DEPTH:  # the same answer at any depth, whatever the parser's stack allows
        return f"values nested deeper than {MAX_RECORD_DEPTH} levels"
    return None


def parse_record(line: str | bytes) -> Record | None:
    """The record on one line, or None when the line is not one (not UTF-8
    JSON, not an object, or with a field missing or of the wrong type: see
    :func:`record_problem`)."""
    try:
        rec = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return None
    return rec if record_problem(rec) is None else None


def check_regular(path: Path, what: str = "the records file") -> bool:
    """False when ``path`` does not exist; True when it is a regular file (or
    a link to one); a ValueError, before anything opens it, for anything
    else (a FIFO would block the reader, a device never ends)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else
                "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
                else "not a regular file")
        raise ValueError(f"{path}: {what} must be a regular file, but it is {kind}")
    return True


def numbered_lines(path: Path, cap: int | None = None, blanks: bool = False) -> Iterator[tuple[int, bytes | None]]:
    """(number, line) for each non-blank line of ``path`` (each line, with
    ``blanks``), read one line at a time, as bytes (a line need not be
    UTF-8) without its newline; None in place of a line longer than ``cap``
    bytes (default :data:`MAX_LINE_BYTES`), which is passed over without
    being held in memory."""
    path = Path(path)
    if not check_regular(path):
        raise FileNotFoundError(f"no records file {path}")
    cap = MAX_LINE_BYTES if cap is None else cap
    with path.open("rb") as fh:
        number = 0
        while line := fh.readline(cap + 1):
            number += 1
            if line.endswith(b"\n"):
                line = line[:-1]
            elif len(line) > cap:  # the rest of it, a block at a time
                while (rest := fh.readline(1 << 16)) and not rest.endswith(b"\n"):
                    pass
                yield number, None
                continue
            if blanks or line.strip():
                yield number, line


def _lines(path: Path) -> list[bytes]:
    """The file's non-blank lines, as bytes (a line need not be UTF-8), each
    whole: the writer keeps every byte of the lines it sets aside."""
    if not check_regular(Path(path)):
        raise FileNotFoundError(f"no records file {path}")
    with Path(path).open("rb") as fh:
        return [line.rstrip(b"\n") for line in fh if line.strip()]


def _names_an_episode(line: bytes) -> bool:
    """Whether a line is a JSON object naming an episode (a task, a method
    and a seed): a record, good or bad, not a torn line or another file's."""
    try:
        rec = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return False
    return isinstance(rec, dict) and all(k in rec for k in ("task", "method", "seed"))


def iter_records(path: Path, strict: bool = False) -> Iterator[Record]:
    """The records in ``path``, read one line at a time, each (task, method,
    seed) once (the first line that has it). Lines that are not records are
    skipped; with ``strict``, a line longer than :data:`MAX_LINE_BYTES`, or
    one that names an episode (a JSON object with a task, a method and a
    seed) with a field missing or of the wrong form, is refused instead: a
    ValueError naming the file, the line and the field."""
    seen: set[EpisodeKey] = set()
    for number, line in numbered_lines(path):
        if line is None:
            if strict:
                raise ValueError(f"{path}, line {number}: longer than {MAX_LINE_BYTES} bytes: not an episode record")
            continue
        rec = parse_record(line)
        if rec is None:
            if strict and _names_an_episode(line):
                raise ValueError(f"{path}, line {number}: not a valid episode record: "
                                 f"{record_problem(json.loads(line))}")
            continue
        key = episode_key(rec)
        if key not in seen:
            seen.add(key)
            yield rec


def read_records(path: Path, strict: bool = False) -> list[Record]:
    """Every record in ``path`` (see :func:`iter_records`)."""
    return list(iter_records(path, strict))


# What a field that differs says about the records (for the refusal's message).
_DIFFERS = {
    "target_error": "another target error",
    "task_spec": "another task under the same name (other values, or a corrected geometry)",
    "prior": "other priors (another --priors folder, other --data, or a prior fitted again)",
    "versions.adaptmpc": "another version of adaptmpc",
    "robot": "another robot (--robot)",
}


def record_field(rec: Record, name: str) -> Any:
    """A record's field; a dotted name reads inside objects
    (``"versions.adaptmpc"``); ``MISSING`` when absent."""
    value: Any = rec
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            return MISSING
        value = value[part]
    return value


class _Missing:
    def __repr__(self) -> str:
        return "(absent)"


class _Absent:
    def __repr__(self) -> str:
        return "no such field"


MISSING: Any = _Missing()
# An expected value: the field must not be there (the package's arm's
# records have no robot field).
ABSENT: Any = _Absent()


class RecordLog:
    """The writer of one records file, for the length of a ``with`` block.

    Entering takes an exclusive lock on ``<file>.lock`` (a second writer
    gets :class:`RecordsInUseError` at once instead of interleaving its
    episodes), then cleans the file: lines that are not records, and second
    copies of an episode, move to ``episodes.rejected.jsonl``. Leaving
    removes the lock file.
    :attr:`completed` are the episodes recorded; :meth:`append` adds one,
    flushed before it returns.

    With ``expect`` (e.g. ``{"target_error": 0.01}``), a file whose records
    were made with other settings is refused (ValueError, saying what
    differs and to give another ``--out``) rather than resumed as if they
    were this run's; ``expect_for`` gives the fields expected of one record
    (by its task and method: the task's fingerprint, the prior's digest,
    the package's version; a dotted name reads inside an object, as
    ``"versions.adaptmpc"``). A record without an expected field is refused
    too: what made it cannot be checked.
    """

    def __init__(self, path: Path, expect: dict[str, Any] | None = None,
                 expect_for: Callable[[Record], Mapping[str, Any]] | None = None) -> None:
        self.path = Path(path)
        self.expect = dict(expect or {})
        self.expect_for = expect_for
        self.completed: set[EpisodeKey] = set()
        self.rejected = 0
        self._lock: int | None = None
        self._fh: TextIO | None = None

    @property
    def lock_path(self) -> Path:
        return lock_path_of(self.path)

    def __enter__(self) -> RecordLog:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.is_symlink():  # the file it names: its lock, its rewrite, beside it
            self.path = self.path.resolve()
        check_regular(self.path)
        self._lock = self._take_lock()
        try:  # whatever goes wrong from here on, the lock is released
            self._clean()
            self._fh = self.path.open("a")
        except BaseException:
            self._release()
            raise
        return self

    def _take_lock(self) -> int:
        return take_lock(self.path, lambda: RecordsInUseError(
            f"{self.path} is being written by another evaluation; wait for it to finish or give another --out"))

    def _refuse(self, rec: Record, name: str, theirs: Any, ours: Any) -> ValueError:
        episode = f"{rec['method']} on {rec['task']}"
        if name == "robot":  # absent: the package's arm
            theirs = "the package's arm" if theirs is MISSING else theirs
            ours = "the package's arm" if ours is ABSENT else ours
        if theirs is MISSING:
            why = f"recorded without {name} (by an older adaptmpc), so what made them cannot be checked"
        else:
            why = f"made with {_DIFFERS.get(name, f'another {name}')}: {name} = {theirs!r}, this run's {ours!r}"
        return ValueError(f"{self.path} holds episodes of {episode} {why}; they are not this run's: give another "
                          f"--out for this run (or move {self.path.name} away to start again)")

    def _check(self, rec: Record) -> None:
        for fields in (self.expect, self.expect_for(rec) if self.expect_for is not None else {}):
            for name, value in fields.items():
                theirs = record_field(rec, name)
                if value is ABSENT:
                    if theirs is not MISSING:
                        raise self._refuse(rec, name, theirs, value)
                elif theirs is MISSING or theirs != value:
                    raise self._refuse(rec, name, theirs, value)

    def _clean(self) -> None:
        if not self.path.exists():
            return
        good: list[bytes] = []
        bad: list[bytes] = []
        for line in _lines(self.path):
            rec = None if len(line) > MAX_LINE_BYTES else parse_record(line)  # as the readers take it
            if rec is None or episode_key(rec) in self.completed:
                bad.append(line)
                continue
            self._check(rec)
            self.completed.add(episode_key(rec))
            good.append(line)
        self.rejected = len(bad)
        if not bad:
            size = self.path.stat().st_size
            with self.path.open("rb") as fh:
                fh.seek(max(size - 1, 0))
                last = fh.read(1)
            if last and last != b"\n":  # a last record without its newline
                with self.path.open("a") as fh:
                    fh.write("\n")
            return
        # The lines set aside first, then the records file replaced in one
        # step, so an interruption here loses nothing.
        rejected = self.path.with_name(REJECTED_FILE)
        check_regular(rejected, "the file of lines set aside")
        before = rejected.stat().st_size if rejected.exists() else 0
        try:
            with rejected.open("ab") as fh:
                fh.write(b"".join(b + b"\n" for b in bad))
            write_atomically(self.path, b"".join(g + b"\n" for g in good))
        except OSError as err:  # a full disk, say: the records stay as they were, nothing set aside twice
            if rejected.exists() and rejected.stat().st_size > before:
                os.truncate(rejected, before)
            raise OSError(err.errno, f"cannot set aside the bad lines of {self.path} ({err.strerror})") from None
        log.warning("set aside %d line(s) of %s that are not records or repeat an episode, in %s", len(bad),
                    self.path, rejected)

    def append(self, record: Record) -> None:
        """Writes one record as one line and flushes it."""
        if self._fh is None:
            raise RuntimeError("RecordLog.append outside its with block")
        self._fh.write(json.dumps(record) + "\n")
        self._fh.flush()
        self.completed.add(episode_key(record))

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._release()

    def _release(self) -> None:
        try:
            if self._fh is not None:
                self._fh.close()
        finally:
            self._fh = None
            if self._lock is not None:
                fd, self._lock = self._lock, None
                release_lock(self.path, fd)


def lock_path_of(path: Path) -> Path:
    """The lock file of the file ``path`` (the records file's writer holds
    it; ``adaptmpc results`` its summary's, page's or rates file's)."""
    return Path(path).with_name(Path(path).name + ".lock")


def take_lock(path: Path, busy: Callable[[], Exception], wait: float = 0.0) -> int:
    """An exclusive lock on ``path``'s lock file (:func:`lock_path_of`),
    held until :func:`release_lock`: ``busy()`` is raised when another
    holds it still after ``wait`` seconds (0: at once). The lock file is
    removed on release, so the lock taken must be on the file that is at the
    path now (not one a finishing writer has just removed): else open it
    again."""
    lock = lock_path_of(path)
    deadline = time.monotonic() + wait
    while True:
        check_regular(lock, "the lock file")
        if lock.is_symlink():
            raise ValueError(f"{lock}: the lock file is a symbolic link; remove it")
        fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            if time.monotonic() >= deadline:
                raise busy() from None
            time.sleep(0.05)
            continue
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def release_lock(path: Path, fd: int) -> None:
    """Releases the lock :func:`take_lock` gave for ``path``: its lock file
    is removed while still held (a process waiting on it opens the path
    again), if it is still this one's."""
    lock = lock_path_of(path)
    try:
        if os.path.samestat(os.fstat(fd), os.stat(lock)):
            lock.unlink()
    except OSError:
        pass
    try:  # unlocked explicitly: forked workers may still hold the descriptor
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


_HELD = threading.local()  # the lock files this thread holds through locked(), with how many times


@contextmanager
def locked(path: Path, wait: float | None = None) -> Iterator[None]:
    """Holds ``path``'s lock for a ``with`` block: the lock an evaluation
    holds while it writes its records (:class:`RecordLog`), so that one
    process at a time reads, changes and rewrites the file. Another holder
    is waited for up to ``wait`` seconds (default :data:`LOCK_WAIT`), then
    :class:`RecordsInUseError`. A thread that holds the lock already may
    take it again (the lock is released when the outermost block ends)."""
    key = os.path.abspath(lock_path_of(path))
    held: dict[str, int] = _HELD.__dict__.setdefault("counts", {})
    if key in held:
        held[key] += 1
        try:
            yield
        finally:
            held[key] -= 1
        return
    wait = LOCK_WAIT if wait is None else wait
    fd = take_lock(path, lambda: RecordsInUseError(
        f"{path} is being written by another process (waited {wait:g} s for its lock {lock_path_of(path).name}); "
        "try again when it is done"), wait)
    held[key] = 1
    try:
        yield
    finally:
        del held[key]
        release_lock(path, fd)


def being_written(path: Path) -> bool:
    """Whether an evaluation holds the lock of the records file ``path``
    (its records are then not yet all there)."""
    try:
        fd = os.open(lock_path_of(path), os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False  # no lock file: nobody writes
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def tally(records: Iterable[Record], seeds: Iterable[int] | None = None,
          renamed: Mapping[str, str] | None = None) -> Tally:
    """{method: {task: [successes, trials]}} over the records (of ``seeds``
    only, if given), each (task, method, seed) counted once; ``renamed``
    maps a method's old ids to its id (records under an old id count as the
    method's)."""
    keep = None if seeds is None else set(seeds)
    renamed = renamed or {}
    out: Tally = {}
    seen: set[EpisodeKey] = set()
    for r in records:
        task, name, seed = episode_key(r)
        key = (task, renamed.get(name, name), seed)
        if (keep is not None and seed not in keep) or key in seen:
            continue
        seen.add(key)
        cell = out.setdefault(key[1], {}).setdefault(task, [0, 0])
        cell[0] += int(bool(r["success"]))
        cell[1] += 1
    return out


def summarise(path: Path, renamed: Mapping[str, str] | None = None) -> dict[tuple[str, str], tuple[int, int]]:
    """{(task, method): (successes, trials)} over the records in ``path``
    (``renamed`` as for :func:`tally`)."""
    return {(task, method): (k, n) for method, row in tally(iter_records(path), renamed=renamed).items()
            for task, (k, n) in row.items()}


def find_episode(path: Path, task: str, method: str, seed: int, renamed: Mapping[str, str] | None = None) -> Record:
    """The record of one episode (a ``KeyError`` says which is missing);
    ``renamed`` as for :func:`tally`."""
    renamed = renamed or {}
    for rec in iter_records(path):
        t, m, s = episode_key(rec)
        if (t, renamed.get(m, m), s) == (task, method, seed):
            return rec
    raise KeyError(f"no episode ({task}, {method}, seed {seed}) in {path}")


__all__ = ["ABSENT", "FINGERPRINT", "LOCK_WAIT", "MAX_LINE_BYTES", "MISSING", "PRIOR_DIGEST", "RECORDS_FILE",
           "REJECTED_FILE", "VERSION", "EpisodeKey", "Record", "RecordLog", "RecordsInUseError", "Tally", "check_regular",
           "episode_key", "find_episode", "iter_records", "locked", "lock_path_of", "numbered_lines", "parse_record",
           "read_records", "record_field", "record_problem", "records_path", "release_lock", "summarise", "take_lock",
           "tally"]
