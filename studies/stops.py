"""How a study that cannot start, or cannot go on, ends: in one line a user can act on.

Before any job runs, a bad argument, a changed config or a folder another run holds is
`StudyRefused` (`refusals`, `locked`). Once a study's folders are locked, `kept_if_stopped`
turns what stops it part way into one line saying what it was doing, what failed, the finished
runs kept in each folder and what to do: an OSError (a full disk, a read-only folder) becomes
`StudyStopped`, Ctrl-C or SIGTERM `StudyInterrupted`, a pool worker dead twice
(`studies.backends.WorkerDied`) a `WorkerDied` that says the same. Every one resumes by
running the same command.
"""

from __future__ import annotations

import errno
import fcntl
import os
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path

from studies.backends import WorkerDied
from studies.config import StudyConfig
from studies.run_files import run_problem


class StudyRefused(ValueError):
    """A study cannot start as asked: raised before any job runs, with a message a user can act on.

    Bad backend arguments, a changed or unreadable config, a held lock, mixed code.
    """


class StudyStopped(RuntimeError):
    """A study stopped part way, by a failure its user can act on: a full disk, a read-only folder.

    Its message is one line (`kept_if_stopped`): what failed doing what, the finished runs kept,
    what to do; the OSError is its ``__cause__``.
    """


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped a study part way; the message says what it was doing and what is kept.

    A KeyboardInterrupt still, so a caller's ``except Exception`` does not swallow the stop.
    """


@contextmanager
def refusals() -> Iterator[None]:
    """A ValueError in the block as `StudyRefused` (nothing has run yet)."""
    try:
        yield
    except StudyRefused:
        raise
    except ValueError as err:
        raise StudyRefused(str(err)) from None


@contextmanager
def locked(folders: Iterable[Path]) -> Iterator[None]:
    """Hold an exclusive lock on each study folder (created if need be); a held one is `StudyRefused`.

    A study folder this call created and locked that is still empty when the block ends (a
    refused run, a stop before anything was written) is removed; a folder another run made or
    holds is never removed, nor the parents made for it (a new ``--root``).
    """
    fds: list[int] = []
    created: list[Path] = []
    try:
        for folder in folders:
            folder.parent.mkdir(parents=True, exist_ok=True)
            try:
                folder.mkdir()
                made = True
            except FileExistsError:
                made = False
            fd = os.open(folder, os.O_RDONLY)
            fds.append(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise StudyRefused(f"study folder {folder} is in use by another run (it holds the folder's "
                                   "lock); wait for that run to end, or use another --name or --root") from None
            if made:  # only once it is ours: another run may have locked it between the mkdir and here
                created.append(folder)
        yield
    finally:
        for folder in created:
            with suppress(OSError):  # not empty, or already gone: it stays as it is
                folder.rmdir()
        for fd in fds:
            os.close(fd)  # closing releases the lock


def kept_runs(configs: Sequence[StudyConfig], folders: Sequence[Path]) -> str:
    """``N finished run(s) of M are kept in <folder>``, then ``, N of M in <folder>`` for each other study."""
    try:
        counts = [(sum(run_problem(folder, spec.run_id) is None for spec in config.runs()), len(config.runs()),
                   folder) for config, folder in zip(configs, folders, strict=True)]
    except OSError:  # a folder that cannot be read now: what is on disk stays there
        return f"every finished run is kept in {', '.join(map(str, folders))}"
    (done, total, folder), *others = counts
    return f"{done} finished run(s) of {total} are kept in {folder}" + "".join(
        f", {done} of {total} in {folder}" for done, total, folder in others)


def _failure(err: OSError) -> str:
    if err.strerror is None:  # not the operating system's (a socket timeout, a refused Ray client)
        return f"{type(err).__name__}: {(str(err).strip().splitlines() or [''])[0]}"
    return f"{err.strerror}: {err.filename}" if err.filename else err.strerror


def _remedy(err: OSError) -> str:
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        return "free some space on its disk, then run the same command to resume"
    if err.errno in (errno.EROFS, errno.EACCES, errno.EPERM) and err.filename:
        return f"make {Path(err.filename).parent} writable, then run the same command to resume"
    return "once that is fixed, run the same command to resume"


@contextmanager
def kept_if_stopped(doing: str, configs: Sequence[StudyConfig], folders: Sequence[Path]) -> Iterator[None]:
    """An OSError, a stop or a dead worker in the block as one line: ``doing``, what failed, the runs kept, what to do.

    Raises `StudyStopped` for an OSError, `StudyInterrupted` for Ctrl-C or SIGTERM and
    `WorkerDied` (the backend's, which names the job and the signal) for a worker dead twice.
    """
    try:
        yield
    except OSError as err:
        raise StudyStopped(f"{doing}: {_failure(err)}; {kept_runs(configs, folders)}; {_remedy(err)}") from err
    except WorkerDied as err:
        raise WorkerDied(f"{doing}: {err}; {kept_runs(configs, folders)}; if the workers ran out of memory, use "
                         "fewer --workers, then run the same command to resume") from err
    except KeyboardInterrupt as err:
        raise StudyInterrupted(f"stopped {doing}; {kept_runs(configs, folders)}; run the same command to resume"
                               ) from err
