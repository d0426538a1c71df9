"""Files replaced in one step: the new contents go to a temporary file in
the same folder, which is then renamed over the old one, so that a reader
sees the old file or the new one, never a part of either, and a write cut
short (a full disk, a file size limit, an interruption) leaves the old file
as it was and no temporary file behind."""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path


def write_atomically(path: Path, data: str | bytes) -> None:
    """Replaces ``path`` with ``data`` (text is written as UTF-8) in one step.

    The temporary file is ``.NAME.XXXXXXXX.tmp`` beside ``path``, created
    exclusively (never through a link), flushed to disk before the rename; the
    file keeps the permissions of the one it replaces (a new one gets the
    umask's). A failure raises an ``OSError`` naming ``path`` and saying that
    it is unchanged; the temporary file is removed."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        mode: int | None = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        mode = None
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    created = False
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
        created = True
        try:
            if mode is not None:
                os.fchmod(fd, mode)
            view = memoryview(raw)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as err:  # an interruption too: no temporary file is left
        if created:
            try:
                tmp.unlink()
            except OSError:
                pass
        if isinstance(err, OSError):
            raise OSError(err.errno, f"cannot write {path} ({err.strerror or err}); it is as it was") from None
        raise


__all__ = ["write_atomically"]
