"""Episode records on disk: one JSON object per line in ``episodes.jsonl``,
appended as each episode finishes. This module is the only one that reads or
writes that file: the writer (:class:`RecordLog`, one at a time per file),
resuming (which episodes are done), tallies, and finding one episode.

A line that is not a record (torn by an interrupted write, edited by hand, a
second copy of an episode) is never counted: the writer moves it to
``episodes.rejected.jsonl`` beside the records and says how many it set aside.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

log = logging.getLogger(__name__)

RECORDS_FILE = "episodes.jsonl"
REJECTED_FILE = "episodes.rejected.jsonl"
EpisodeKey = tuple[str, str, int]  # (task, method, seed)
Record = dict[str, Any]
Tally = dict[str, dict[str, list[int]]]  # {method: {task: [successes, trials]}}
REQUIRED = ("task", "method", "seed", "success")


class RecordsInUseError(RuntimeError):
    """Another process is writing the same records file."""


def records_path(folder_or_file: Path) -> Path:
    """``folder/episodes.jsonl`` for a folder, the path itself for a file."""
    path = Path(folder_or_file)
    return path / RECORDS_FILE if path.is_dir() else path


def episode_key(record: Record) -> EpisodeKey:
    return str(record["task"]), str(record["method"]), int(record["seed"])


def parse_record(line: str | bytes) -> Record | None:
    """The record on one line, or None when the line is not one (not UTF-8
    JSON, not an object, or without a string task and method, an integer
    seed and a boolean success)."""
    try:
        rec = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or any(k not in rec for k in REQUIRED):
        return None
    if not (isinstance(rec["task"], str) and isinstance(rec["method"], str) and isinstance(rec["success"], bool)):
        return None
    if not isinstance(rec["seed"], int) or isinstance(rec["seed"], bool):
        return None
    return rec


def _lines(path: Path) -> list[bytes]:
    """The file's non-blank lines, as bytes (a line need not be UTF-8)."""
    return [line for line in Path(path).read_bytes().split(b"\n") if line.strip()]


def read_records(path: Path) -> list[Record]:
    """Every record in ``path``, each (task, method, seed) once (the first
    line that has it); lines that are not records are skipped."""
    records, seen = [], set()
    for line in _lines(path):
        rec = parse_record(line)
        if rec is None:
            continue
        key = episode_key(rec)
        if key not in seen:
            seen.add(key)
            records.append(rec)
    return records


class RecordLog:
    """The writer of one records file, for the length of a ``with`` block.

    Entering takes an exclusive lock on ``<file>.lock`` (a second writer
    gets :class:`RecordsInUseError` at once instead of interleaving its
    episodes), then cleans the file: lines that are not records, and second
    copies of an episode, move to ``episodes.rejected.jsonl``.
    :attr:`completed` are the episodes recorded; :meth:`append` adds one,
    flushed before it returns. With ``expect`` (e.g. ``{"target_error":
    0.01}``), a file whose records were made with other settings is refused
    (ValueError) rather than resumed as if they were this run's; with
    ``expect_by_task`` (task name -> fields, e.g. ``{"my-peg": {"task_spec":
    digest}}``) the same for the records of one task (another task under the
    same name). A record without an expected field is taken as matching.
    """

    def __init__(self, path: Path, expect: dict[str, Any] | None = None,
                 expect_by_task: dict[str, dict[str, Any]] | None = None) -> None:
        self.path = Path(path)
        self.expect = dict(expect or {})
        self.expect_by_task = {task: dict(fields) for task, fields in (expect_by_task or {}).items()}
        self.completed: set[EpisodeKey] = set()
        self.rejected = 0
        self._lock: TextIO | None = None
        self._fh: TextIO | None = None

    def __enter__(self) -> RecordLog:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = open(self.path.with_name(self.path.name + ".lock"), "w")  # held for the with block
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            lock.close()
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RecordsInUseError(f"{self.path} is being written by another evaluation; wait for it to "
                                        "finish or give another --out") from None
            raise
        self._lock = lock
        try:  # whatever goes wrong from here on, the lock is released
            self._clean()
            self._fh = self.path.open("a")
        except BaseException:
            self._release()
            raise
        return self

    def _clean(self) -> None:
        if not self.path.exists():
            return
        good: list[bytes] = []
        bad: list[bytes] = []
        for line in _lines(self.path):
            rec = parse_record(line)
            if rec is None or episode_key(rec) in self.completed:
                bad.append(line)
                continue
            for name, value in self.expect.items():
                if rec.get(name, value) != value:
                    raise ValueError(f"{self.path} holds episodes made with {name} = {rec.get(name)!r}, this run's "
                                     f"is {value!r}: give another --out")
            for name, value in self.expect_by_task.get(str(rec.get("task")), {}).items():
                if rec.get(name, value) != value:
                    raise ValueError(f"{self.path} holds episodes of another task named {rec.get('task')!r} (its "
                                     f"{name} is {rec.get(name)!r}, this run's {value!r}: other values, or a "
                                     "corrected geometry): give another --out")
            self.completed.add(episode_key(rec))
            good.append(line)
        self.rejected = len(bad)
        if not bad:
            text = self.path.read_bytes()
            if text and not text.endswith(b"\n"):  # a last record without its newline
                with self.path.open("a") as fh:
                    fh.write("\n")
            return
        # The lines set aside first, then the records file replaced in one
        # step, so an interruption here loses nothing.
        with self.path.with_name(REJECTED_FILE).open("ab") as fh:
            fh.write(b"".join(b + b"\n" for b in bad))
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_bytes(b"".join(g + b"\n" for g in good))
        os.replace(tmp, self.path)
        log.warning("set aside %d line(s) of %s that are not records or repeat an episode, in %s", len(bad),
                    self.path, self.path.with_name(REJECTED_FILE))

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
                try:  # unlocked explicitly: forked workers may still hold the descriptor
                    fcntl.flock(self._lock, fcntl.LOCK_UN)
                finally:
                    self._lock.close()
                    self._lock = None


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
    return {(task, method): (k, n) for method, row in tally(read_records(path), renamed=renamed).items()
            for task, (k, n) in row.items()}


def find_episode(path: Path, task: str, method: str, seed: int, renamed: Mapping[str, str] | None = None) -> Record:
    """The record of one episode (a ``KeyError`` says which is missing);
    ``renamed`` as for :func:`tally`."""
    renamed = renamed or {}
    for rec in read_records(path):
        t, m, s = episode_key(rec)
        if (t, renamed.get(m, m), s) == (task, method, seed):
            return rec
    raise KeyError(f"no episode ({task}, {method}, seed {seed}) in {path}")


__all__ = ["RECORDS_FILE", "REJECTED_FILE", "EpisodeKey", "Record", "RecordLog", "RecordsInUseError", "Tally",
           "episode_key", "find_episode", "parse_record", "read_records", "records_path", "summarise", "tally"]
