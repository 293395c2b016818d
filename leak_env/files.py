"""Writing files whole: the one atomic write every layer uses (studies, tuners, imitation data).

It lives in the bottom layer so `baselines` and `thesis_agents` can write files without importing
`studies` (STYLE.md principle 0); `studies.harness` re-exports it for its workers.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_WRITING: set[str] = set()
"""Temporary files this process is writing now (`remove_partial_writes` removes them)."""


@contextmanager
def writing(path: Path) -> Iterator[Path]:
    """The temporary file to write ``path`` through: renamed to ``path`` when the block ends, removed if it fails.

    The temporary file's name (this process's id and a random part, beside ``path``) is registered
    before the file exists, so a stop at any point of the write removes it (`remove_partial_writes`).
    An OSError of the write names ``path``, the file asked for, not its temporary one (nor none,
    as a full disk's failed ``write`` does).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = str(path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    _WRITING.add(tmp)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and (err.filename is None or os.fspath(err.filename) == tmp):
            err.filename = str(path)
        raise
    finally:
        _WRITING.discard(tmp)


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (`writing`): never half a file.

    The file gets the permissions ``open`` gives (0666 less the umask).
    """
    with writing(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "w", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())


def remove_partial_writes() -> None:
    """Remove the temporary files of this process's writes in progress (a stopped worker calls it)."""
    for tmp in list(_WRITING):
        Path(tmp).unlink(missing_ok=True)
