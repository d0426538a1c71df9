"""Episode records on disk: one JSON object per line in ``episodes.jsonl``,
appended as each episode finishes. This module is the only one that reads or
writes that file: resuming (which episodes are done), tallies, and finding
one episode.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

RECORDS_FILE = "episodes.jsonl"
EpisodeKey = tuple[str, str, int]  # (task, method, seed)
Record = dict[str, Any]
Tally = dict[str, dict[str, list[int]]]  # {method: {task: [successes, trials]}}


def records_path(folder_or_file: Path) -> Path:
    """``folder/episodes.jsonl`` for a folder, the path itself for a file."""
    path = Path(folder_or_file)
    return path / RECORDS_FILE if path.is_dir() else path


def episode_key(record: Record) -> EpisodeKey:
    return str(record["task"]), str(record["method"]), int(record["seed"])


def read_records(path: Path) -> list[Record]:
    """Every record in ``path`` (a torn line left by an interrupted write is skipped)."""
    records = []
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def completed(path: Path) -> set[EpisodeKey]:
    """(task, method, seed) of every episode already recorded in ``path``;
    a torn line (an interrupted write) is dropped from the file, so that the
    next append starts on a line of its own."""
    done: set[EpisodeKey] = set()
    if not path.exists():
        return done
    good = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        done.add(episode_key(rec))
        good.append(line)
    path.write_text("".join(g + "\n" for g in good))
    return done


@contextmanager
def appending(path: Path) -> Iterator[Callable[[Record], None]]:
    """A function that appends one record to ``path`` as one line and
    flushes it, so that a finished episode is on disk before the next starts."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:

        def write(record: Record) -> None:
            fh.write(json.dumps(record) + "\n")
            fh.flush()

        yield write


def tally(records: Iterable[Record], seeds: Iterable[int] | None = None) -> Tally:
    """{method: {task: [successes, trials]}} over the records (of ``seeds`` only, if given)."""
    keep = None if seeds is None else set(seeds)
    out: Tally = {}
    for r in records:
        if keep is not None and int(r["seed"]) not in keep:
            continue
        cell = out.setdefault(r["method"], {}).setdefault(r["task"], [0, 0])
        cell[0] += int(bool(r["success"]))
        cell[1] += 1
    return out


def summarise(path: Path) -> dict[tuple[str, str], tuple[int, int]]:
    """{(task, method): (successes, trials)} over the records in ``path``."""
    return {(task, method): (k, n) for method, row in tally(read_records(path)).items()
            for task, (k, n) in row.items()}


def find_episode(path: Path, task: str, method: str, seed: int) -> Record:
    """The record of one episode."""
    for rec in read_records(path):
        if episode_key(rec) == (task, method, seed):
            return rec
    raise KeyError(f"no episode ({task}, {method}, seed {seed}) in {path}")


__all__ = ["RECORDS_FILE", "EpisodeKey", "Record", "Tally", "appending", "completed", "episode_key",
           "find_episode", "read_records", "records_path", "summarise", "tally"]
