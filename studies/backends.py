"""Where a study's jobs run: in this process, on a local process pool, or on a Ray cluster.

Stopping is part of the contract. One Ctrl-C (SIGINT) or SIGTERM stops within seconds: queued
jobs are cancelled, running ones are stopped and remove their partial file, finished ones are
on disk already (`studies.run_files` writes each job atomically). Pool workers also die with
their parent (``PR_SET_PDEATHSIG`` on Linux, a watchdog thread elsewhere), so a SIGKILLed
study leaves no worker running on.

A pool worker that dies (SIGKILL, the out-of-memory killer) breaks the local pool: the job it
ran is named in one line, with the signal, and the unfinished jobs run once more in a fresh
pool; a second death raises `WorkerDied`. Finished jobs stay finished either way.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

BACKENDS = ("local", "ray", "serial")
RAY_CONNECT_TIMEOUT_S = 15.0
"""How long `connect_ray` waits for a Ray cluster at ``address`` to accept a connection."""
RAY_ANSWER_TIMEOUT_S = 5.0
"""How long `connect_ray` waits for what accepted the connection to answer an HTTP/2 greeting."""
_HTTP2_GREETING = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes(3) + b"\x04" + bytes(5)
"""A client's HTTP/2 connection preface and an empty SETTINGS frame (RFC 9113, section 3.4)."""
STOP_GRACE_S = 5.0
"""How long a stopped worker gets to remove its partial file before it is killed."""
_PR_SET_PDEATHSIG = 1
_STOPPED_BY_POOL = (143, -signal.SIGTERM)
"""Exit codes of a worker the pool stopped (`_die`'s, or SIGTERM's before `_worker_init` ran)."""


Job = tuple[Any, ...]
"""The arguments of one call of a backend's job function."""


class WorkerDied(RuntimeError):
    """A local pool worker died running a job, again after a retry of the unfinished jobs in a fresh pool.

    It died by a signal (SIGKILL from the out-of-memory killer, say) or exited mid-job. The
    message names the job and how it died; `studies.stops.kept_if_stopped` adds the runs kept
    and what to do.
    """


def check_backend(backend: str, workers: int | None, address: str | None) -> None:
    """Raise a ValueError naming a bad ``backend``, ``workers`` or ``address``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose one of {', '.join(BACKENDS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers (--workers) must be an integer >= 1, or left out for one per core; "
                         f"got {workers!r}")
    if workers is not None and backend != "local":
        raise ValueError(f"workers (--workers) applies to the local backend only; got backend {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address (--address) applies to the ray backend only; got backend {backend!r}")


def parallel(backend: str, workers: int | None, jobs: int) -> int | None:
    """How many of ``jobs`` jobs ``backend`` runs at once (None on Ray: the cluster decides)."""
    if backend == "serial":
        return 1
    if backend == "local":
        return workers or min(jobs, os.cpu_count() or 1)
    return None


def _sigterm_raises() -> Callable[[], None]:
    """Make SIGTERM raise KeyboardInterrupt in the main thread (as Ctrl-C does); returns the undo."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, interrupt)
    return lambda: signal.signal(signal.SIGTERM, old)


def run(
    fn: Callable[..., Any], jobs: Sequence[Job], backend: str, workers: int | None,
    address: str | None, tick: Callable[[Job], None], on_stop: Callable[[], None],
    label: Callable[[Job], str] = repr,
) -> None:
    """Call ``fn(*args)`` for every ``args`` in ``jobs`` on ``backend``; ``tick(args)`` after each.

    ``on_stop`` runs in a worker that is being stopped (it removes the worker's partial files);
    ``label(args)`` names a job in messages (the job a dead worker ran).
    """
    check_backend(backend, workers, address)
    if not jobs:
        return
    undo = _sigterm_raises()
    try:
        if backend == "serial":
            for args in jobs:
                fn(*args)
                tick(args)
        elif backend == "local":
            _local(fn, jobs, parallel(backend, workers, len(jobs)) or 1, tick, on_stop, label)
        else:
            _ray(fn, jobs, address, tick)
    finally:
        undo()


def _die(on_stop: Callable[[], None]) -> None:
    try:
        on_stop()
    finally:
        os._exit(143)


def _worker_init(parent: int, on_stop: Callable[[], None]) -> None:
    """In each pool worker: leave Ctrl-C to the parent, clean up on SIGTERM, die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the workers itself
    signal.signal(signal.SIGTERM, lambda *_: _die(on_stop))
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    else:
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os.kill(os.getpid(), signal.SIGTERM)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # the parent died before the death signal was set up
        _die(on_stop)


def _local(fn: Callable[..., Any], jobs: Sequence[Job], workers: int, tick: Callable[[Job], None],
           on_stop: Callable[[], None], label: Callable[[Job], str]) -> None:
    """The jobs on a pool; those a dead worker left unfinished once more on a fresh one, then `WorkerDied`."""
    left, death = _pool(fn, jobs, workers, tick, on_stop, label)
    if not left:
        return
    print(f"{death}; running the {len(left)} unfinished job(s) again in a fresh pool", file=sys.stderr)
    left, death = _pool(fn, left, workers, tick, on_stop, label)
    if left:
        raise WorkerDied(f"{death}, again after a retry in a fresh pool")


def _started(folder: str, index: int, fn: Callable[..., Any], args: Job) -> Any:
    """In a pool worker: note that this process runs job ``index`` (read if it dies), then run it."""
    Path(folder, str(os.getpid())).write_text(str(index))
    return fn(*args)


def _pool(fn: Callable[..., Any], jobs: Sequence[Job], workers: int, tick: Callable[[Job], None],
          on_stop: Callable[[], None], label: Callable[[Job], str],
          ) -> tuple[list[Job], str | None]:
    """Run ``jobs`` on a fresh pool; return the ones left unfinished because a worker died, and how it died."""
    with tempfile.TemporaryDirectory(prefix="studies-pool-") as started:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=get_context("spawn"),
                                   initializer=_worker_init, initargs=(os.getpid(), on_stop))
        lost: list[int] = []
        try:
            futures = {pool.submit(_started, started, i, fn, args): i for i, args in enumerate(jobs)}
            # Every worker is started by now (one per submit up to max_workers); the pool forgets
            # a dead one's exit code, so keep the processes (a private dict, as in `_stop`).
            processes = dict(getattr(pool, "_processes", None) or {})
            for future in as_completed(futures):
                try:
                    future.result()
                except BrokenProcessPool:  # the pool fails every unfinished job at once
                    lost.append(futures[future])
                    continue
                tick(jobs[futures[future]])
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown()  # a broken pool has stopped its other workers already
        if not lost:
            return [], None
        return [jobs[i] for i in sorted(lost)], _death(processes, Path(started), jobs, label)


def _death(processes: dict[int, BaseProcess], started: Path, jobs: Sequence[Job],
           label: Callable[[Job], str]) -> str:
    """Which job a broken pool's dead worker ran and why it died, in words."""
    found = []
    for pid, process in processes.items():
        process.join(STOP_GRACE_S)
        code = process.exitcode
        if code is None or code == 0 or code in _STOPPED_BY_POOL:
            continue
        if code < 0:
            name = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
            how = f"killed by {name}" + (": out of memory, or a kill -9" if -code == signal.SIGKILL else "")
        else:
            how = f"exit status {code}"
        try:
            job = f"running {label(jobs[int((started / str(pid)).read_text())])}"
        except (OSError, ValueError, IndexError):
            job = "before its first job"
        found.append(f"a pool worker died {job} ({how})")
    return "; ".join(found) or "a pool worker stopped (cause unknown: no worker died by a signal or an error)"


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued jobs and stop the running ones now (a second Ctrl-C or SIGTERM waits for this)."""
    main = threading.current_thread() is threading.main_thread()
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)} if main else {}
    try:
        # The pool keeps its workers in a private dict; it offers no other handle on them,
        # and shutdown() alone would let every running job run to its end.
        workers = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in workers:
            if worker.is_alive():
                worker.terminate()
        deadline = time.monotonic() + STOP_GRACE_S
        for worker in workers:
            worker.join(max(0.0, deadline - time.monotonic()))
            if worker.is_alive():
                worker.kill()
                worker.join()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` of a Ray address (``ray://`` allowed); None for ``auto``/``local``."""
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not port.isdigit():
        if address in ("auto", "local"):
            return None
        raise ValueError(f"address must be host:port, ray://host:port, auto or local; got {address!r}")
    return host.strip("[]"), int(port)


def wait_for_ray(address: str, timeout: float | None = None) -> None:
    """Raise a ValueError unless a Ray cluster answers at ``address`` within ``timeout`` s.

    ``ray.init`` retries an unreachable address for minutes with warnings only, and takes
    whatever accepts the connection (a web server, the dashboard's port) for a cluster, then
    fails in a long traceback. ``timeout`` defaults to `RAY_CONNECT_TIMEOUT_S`.
    """
    timeout = RAY_CONNECT_TIMEOUT_S if timeout is None else timeout
    target = _host_port(address)
    if target is None:
        return
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection(target, timeout=max(0.1, min(2.0, deadline - time.monotonic()))) as sock:
                _check_http2(sock, address)
                return
        except OSError as err:
            if time.monotonic() >= deadline:
                raise ValueError(f"address {address!r}: no Ray cluster answered within {timeout:.0f} s ({err}); "
                                 "start one with `ray start --head` or check the address") from None
            time.sleep(0.5)


def _check_http2(sock: socket.socket, address: str) -> None:
    """Raise a ValueError unless the server on ``sock`` answers HTTP/2, as Ray's GCS and Ray Client (gRPC) do.

    A server's HTTP/2 preface is a SETTINGS frame: 9 header bytes, the fourth its type (4). A
    cluster behind TLS (``RAY_USE_TLS``) answers a TLS handshake first, so it is not checked.
    """
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return
    sock.settimeout(RAY_ANSWER_TIMEOUT_S)
    reply = b""
    try:
        sock.sendall(_HTTP2_GREETING)
        while len(reply) < 9:
            more = sock.recv(64)
            if not more:
                break
            reply += more
    except OSError:  # a timeout, or a reset: judged by what came before it
        pass
    if len(reply) >= 9 and reply[3] == 0x04:
        return
    if not reply:
        answered = f"it accepted the connection and sent nothing within {RAY_ANSWER_TIMEOUT_S:.0f} s"
    else:
        line = reply.splitlines()[0][:60]
        shown = line.decode() if line.isascii() and line.decode().isprintable() else repr(reply[:16])
        answered = f"it answered {shown!r}"
    raise ValueError(f"address {address!r} is not a Ray cluster ({answered} where Ray's GCS answers in HTTP/2); "
                     "give the address `ray start --head` printed (port 6379 unless changed) or ray://host:10001")


def connect_ray(address: str | None) -> None:
    """Connect to the Ray cluster at ``address`` (None: start one here) now, before a study writes anything.

    Raise a ValueError in one line where Ray is missing, nothing or something other than Ray
    answers (`wait_for_ray`), or ``ray.init`` fails (another Ray version, a refused client).
    """
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install -e '.[ray]'") from None
    if ray.is_initialized():
        return
    if address is not None:
        wait_for_ray(address)
    try:
        ray.init(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    except Exception as err:  # Ray raises many kinds (ConnectionError, RuntimeError, its own): all one line
        where = f"address {address!r}" if address is not None else "a local Ray cluster"
        first = (str(err).strip().splitlines() or [""])[0]
        raise ValueError(f"{where}: ray.init failed: {type(err).__name__}: {first}") from None


def _ray(fn: Callable[..., Any], jobs: Sequence[Job], address: str | None,
         tick: Callable[[Job], None]) -> None:
    import ray

    connect_ray(address)  # a no-op where `studies.harness` connected already
    remote = ray.remote(num_cpus=1)(fn)
    job_of = {remote.remote(*args): args for args in jobs}
    waiting = list(job_of)
    try:
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            ray.get(done)
            tick(job_of[done[0]])
    except BaseException:
        for ref in waiting:
            ray.cancel(ref, force=True)
        raise
