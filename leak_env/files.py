"""Writing files whole: the one atomic write every layer uses, and the one writer of generated tables.

Every layer writes through `atomic_write` (studies, tuners, imitation data); every generated table
of a document is written between its marker lines by `write_marked` (`studies report`, the tuned
references' table).

It lives in the bottom layer so `baselines` and `thesis_agents` can write files without importing
`studies` (STYLE.md principle 0); `studies.harness` re-exports it for its workers.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Callable, Iterator, Mapping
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


MARKER = re.compile(r"<!-- (/?)report:([a-z0-9_]+) -->")
"""A generated table's marker lines: ``<!-- report:NAME -->`` before it, ``<!-- /report:NAME -->`` after it."""


def render_marked(text: str, tables: Mapping[str, Callable[[], str]]) -> tuple[str, list[str]]:
    """``text`` with the table between every pair of `MARKER` lines rewritten, and the names of those that changed.

    ``tables``: name -> the function that writes that table. A marker without a table, a table
    without its markers, or an unclosed marker is a ValueError naming it.
    """
    out, changed, position = [], [], 0
    marks = list(MARKER.finditer(text))
    if len(marks) % 2:
        raise ValueError("the file has an unpaired report marker")
    for start, end in zip(marks[::2], marks[1::2], strict=True):
        name = start.group(2)
        if start.group(1) or end.group(1) != "/" or end.group(2) != name:
            raise ValueError(f"report marker {start.group(0)} is not closed by <!-- /report:{name} -->")
        if name not in tables:
            raise ValueError(f"the file marks a table {name!r} that no code writes; "
                             f"its tables are {', '.join(tables)}")
        table = "\n" + tables[name]()
        if text[start.end():end.start()] != table:
            changed.append(name)
        out += [text[position:start.end()], table]
        position = end.start()
    out.append(text[position:])
    missing = sorted(set(tables) - {m.group(2) for m in marks})
    if missing:
        raise ValueError(f"the file lacks the markers of {', '.join(missing)}")
    return "".join(out), changed


def write_marked(path: Path, tables: Mapping[str, Callable[[], str]], check: bool = False) -> list[str]:
    """Write (or with ``check``, only compare) the generated ``tables`` of ``path`` (`render_marked`).

    Returns the names of the tables that differ; an error of the markers is a ValueError naming ``path``.
    """
    path = Path(path)
    try:
        text, changed = render_marked(path.read_text(), tables)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    if changed and not check:
        atomic_write(path, text)
    return changed
