"""Reading the package's small TOML files (task, robot and variants files)
within bounds: Python's parser needs memory that grows with the square of a
dotted key's depth (a 40 kB file of one key 20 000 parts deep takes
gigabytes) and recursion with the nesting of arrays, so a file whose keys or
values nest deeper than :data:`MAX_DEPTH` is refused before it is parsed,
as is one that is not TOML or not UTF-8: a ValueError that names the file."""

from __future__ import annotations

import re
import sys
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

# No file of the package nests a key or a value more than a few levels.
MAX_DEPTH = 16
_STRING = re.compile(r'"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'')
_COMMENT = re.compile(r"#[^\n]*")


def _too_deep(text: str) -> str | None:
    """What nests too deeply in ``text`` (strings and comments left out), or None."""
    bare = _COMMENT.sub("", _STRING.sub('""', text))
    depth = deepest = 0
    for char in re.finditer(r"[\[\]{}]", bare):
        depth += 1 if char.group() in "[{" else -1
        deepest = max(deepest, depth)
    if deepest > MAX_DEPTH:
        return f"arrays or tables nested {deepest} deep"
    for line in bare.splitlines():
        key = line.strip().strip("[]") if line.lstrip().startswith("[") else line.split("=", 1)[0]
        if key.count(".") >= MAX_DEPTH:
            return f"a key of {key.count('.') + 1} dotted parts"
    return None


def loads(text: str, source: str) -> dict[str, Any]:
    """The tables of ``text`` (the file ``source``)."""
    deep = _too_deep(text)
    if deep is not None:
        raise ValueError(f"{source}: {deep}; these files nest at most {MAX_DEPTH} levels")
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError, MemoryError) as err:
        raise ValueError(f"{source}: not a TOML file ({err})") from None


__all__ = ["MAX_DEPTH", "loads"]
