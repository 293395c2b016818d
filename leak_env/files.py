"""Writing files whole: the one atomic write every layer uses (studies, tuners, imitation data).

It lives in the bottom layer so `baselines` and `thesis_agents` can write files without importing
`studies` (STYLE.md principle 0); `studies.harness` re-exports it for its workers.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

_WRITING: set[str] = set()
"""Temporary files this process is writing now (`remove_partial_writes` removes them)."""


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never half a file.

    The temporary file's name (this process's id and a random part) is registered before the
    file exists, so a stop at any point of the write removes it (`remove_partial_writes`). The
    file gets the permissions ``open`` gives (0666 less the umask).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = str(path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    _WRITING.add(tmp)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "w", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        _WRITING.discard(tmp)


def remove_partial_writes() -> None:
    """Remove the temporary files of this process's writes in progress (a stopped worker calls it)."""
    for tmp in list(_WRITING):
        Path(tmp).unlink(missing_ok=True)
