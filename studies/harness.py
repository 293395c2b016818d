"""Running a study: one file per finished job, written atomically, verified, resumable, on a backend.

Layout of ``results/<study>/``: ``config.json`` (written before the first job), ``runs/`` (one
CSV per finished job, then its ``.meta.json``, which records the CSV's row count and sha256 and
the code, packages and CPU that made it; a job is finished exactly when its CSV matches its
meta), then, once every job is done, ``tests.csv`` (one row per test episode), ``learning.csv``
(one row per learning block), ``summary.csv`` and ``meta.json``. Wall-clock times go to the
meta files only, so the CSVs of two runs of the same config are byte-identical (`studies.run_files`
writes and verifies the run files). A running study holds a lock on its folder (its figures are
drawn under it too, and a ranking across the studies run together, `Combined`); an interrupted
one leaves only whole files, and a stop or a failed write (a full disk) ends in one line saying
what was kept (`studies.stops`).

Progress goes to stderr (with the harness's other messages; stdout stays free for a caller's
output): a bar on a terminal; otherwise (a file, a pipe, CI) a line as each job ends and one
every `PROGRESS_INTERVAL_S` seconds, each with the jobs done of the total, how many run, the
time elapsed and an ETA. ``quiet`` prints none of it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

from leak_env.files import atomic_write
from studies import backends, provenance
from studies.config import RunSpec, StudyConfig
from studies.run_files import copy_job, read_csv, remove_partial_files, run_problem, to_csv, write_run
from studies.stops import kept_if_stopped, locked, refusals

BACKENDS = backends.BACKENDS
WALL_KEYS = ("wall_s", "train_wall_s")
PROGRESS_INTERVAL_S = 30.0
"""Seconds between progress lines of a study whose stderr is not a terminal (besides one per finished job)."""


class Combined(NamedTuple):
    """A ranking across the studies run together (a combined preset's), written once each is combined.

    Its folder ``<root>/<name>`` is locked with theirs from the start, so a second run of the
    preset is refused before any job runs and none rewrites a part while it is read.
    """

    name: str  # its folder's name under the root, e.g. "compare": not one of the studies'
    combine: Callable[[Sequence[Path], Path], None]  # (the studies' folders, its folder): `studies.summary.combine`
    draw: Callable[[Path], None] | None = None  # its figures from its folder: `studies.figures.draw_combined`


def execute_job(spec: RunSpec, folder: str, origin: dict[str, Any] | None = None) -> float:
    """Run one job and write its CSV and meta (`write_run`); return its wall seconds.

    ``origin`` is the `studies.provenance.code_provenance` of the study (computed once, where
    it started); the job's meta records it.
    """
    from baselines.arithmetic import pin_torch_arithmetic
    from studies.agents import AGENTS, SB3_ALGOS

    # Before the job's first torch import. Only the SB3 jobs use torch: the others (mode "default")
    # may run in a worker that an SB3 job of the study pinned already.
    pinned = pin_torch_arithmetic(spec.torch_arithmetic) if spec.agent in SB3_ALGOS else {}
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    walls: dict[str, dict[str, float]] = {}  # block -> its wall keys (rows of a block repeat them)
    models = Path(folder) / "models" / spec.run_id if spec.keep_models else None
    for row in AGENTS[spec.agent].run(spec, models):
        block_walls = {k: float(row.pop(k)) for k in WALL_KEYS if k in row}
        if block_walls:
            walls.setdefault(str(row.get("block")), block_walls)
        rows.append({**row, **spec.factors()})  # the study's names win over an agent's own
    wall = time.perf_counter() - start
    meta = {"wall_s": wall, "blocks_wall_s": walls, "provenance": origin or provenance.code_provenance()}
    if spec.torch_arithmetic != "default":
        meta["torch_arithmetic"] = {"mode": spec.torch_arithmetic, "environment": pinned}
    write_run(Path(folder) / "runs", spec.run_id, rows, meta)
    return wall


def _clean_partial_files(folder: Path) -> None:
    """Remove the temporary files an earlier, killed run left (the folder's lock is held)."""
    for tmp in [*folder.glob(".*.tmp"), *(folder / "runs").glob(".*.tmp")]:
        tmp.unlink(missing_ok=True)


def prepare(config: StudyConfig, root: Path) -> Path:
    """Create the study folder and its ``config.json``; refuse a changed or unreadable config."""
    folder = root / config.name
    path = folder / "config.json"
    text = config.to_json()
    if path.exists():
        try:
            held = type(config).from_json(path.read_text())
        except ValueError as err:
            raise ValueError(f"{path} is not a study config: {err}. Fix it or delete the folder") from None
        # Compared as configs, so a folder written before a field with a default was added resumes.
        if held != config:
            raise ValueError(
                f"{path} holds a different config than the one asked for; a study folder keeps one "
                "config. Use another study name (--name) or delete the folder to start afresh."
            )
    _clean_partial_files(folder)
    if not path.exists():
        atomic_write(path, text)
    return folder


def pending_jobs(config: StudyConfig, folder: Path) -> list[RunSpec]:
    """The jobs of the study that are not finished; a CSV that does not match its meta is named."""
    pending = []
    for spec in config.runs():
        problem = run_problem(folder, spec.run_id)
        if problem is not None:
            if problem != "no CSV":
                print(f"{config.name}: run {spec.run_id} is not finished ({problem}); running it again",
                      file=sys.stderr)
            pending.append(spec)
    return pending


def _duration(seconds: float) -> str:
    minutes, hours = int(seconds // 60), int(seconds // 3600)
    if hours:
        return f"{hours} h {minutes % 60} min"
    if minutes:
        return f"{minutes} min {int(seconds % 60)} s"
    return f"{seconds:.0f} s"


@contextmanager
def _progress(total: int, quiet: bool, running: int | None) -> Iterator[Callable[[backends.Job], None]]:
    """The tick a backend calls as each job ends (module docstring); ``running``: jobs at once, if known."""
    if quiet or not total:
        yield lambda job: None
        return
    if sys.stderr.isatty() and not os.environ.get("CI"):
        from tqdm import tqdm

        with tqdm(total=total, unit="run", desc="runs") as bar:
            yield lambda job: bar.update(1)
        return
    start, done, lock, stop = time.monotonic(), 0, threading.Lock(), threading.Event()

    def line(head: str) -> None:
        left, elapsed = total - done, time.monotonic() - start
        parts = [f"{done} of {total} done"]
        if running is not None and left:
            parts.append(f"{min(running, left)} running")
        parts.append(f"{_duration(elapsed)} elapsed")
        if done and left:  # by job count: the jobs run largest first, so it errs long
            parts.append(f"ETA {_duration(elapsed / done * left)}")
        print(f"{head}runs: {', '.join(parts)}", file=sys.stderr, flush=True)

    def beat() -> None:
        while not stop.wait(PROGRESS_INTERVAL_S):
            with lock:
                line("")

    def tick(job: backends.Job) -> None:
        nonlocal done
        with lock:
            done += 1
            line(f"{_job_label(job)} ended; ")

    thread = threading.Thread(target=beat, name="study-progress", daemon=True)
    thread.start()
    try:
        yield tick
    finally:
        stop.set()
        thread.join()


def _job_label(job: backends.Job) -> str:
    """``study/run_id`` of a job's `execute_job` arguments."""
    return f"{job[0].study}/{job[0].run_id}"


def run_jobs(
    jobs: Sequence[tuple[RunSpec, Path]], backend: str = "local", workers: int | None = None,
    address: str | None = None, quiet: bool = False, origin: dict[str, Any] | None = None,
) -> None:
    """Execute ``(job, study folder)`` pairs on a backend (`studies.backends`), taken in the order given.

    Each finished job is on disk as soon as it ends; a Ctrl-C or SIGTERM stops the rest. A local
    pool worker that dies is named and its unfinished jobs retried once (`backends.WorkerDied`).
    """
    backends.check_backend(backend, workers, address)
    origin = origin or provenance.code_provenance()
    with _progress(len(jobs), quiet, backends.parallel(backend, workers, len(jobs))) as tick:
        backends.run(execute_job, [(s, str(f), origin) for s, f in jobs], backend, workers, address,
                     tick, remove_partial_files, _job_label)


def largest_first(jobs: Sequence[tuple[RunSpec, Path]]) -> list[tuple[RunSpec, Path]]:
    """``jobs`` by `RunSpec.work`, largest first (ties keep their order).

    A pool that starts the long jobs first ends with the short ones, instead of one worker
    running a long job while the others wait. The order changes no row of any CSV:
    `collect` reads the jobs in the study's own order.
    """
    return sorted(jobs, key=lambda job: -job[0].work)


def _setting(spec: RunSpec) -> RunSpec:
    """What a job computes: everything but the study it is filed under (no agent reads it)."""
    return dataclasses.replace(spec, study="")


def shared_jobs(
    pending: Sequence[tuple[RunSpec, Path]], finished: Sequence[tuple[RunSpec, Path]],
) -> tuple[list[tuple[RunSpec, Path]], list[tuple[RunSpec, Path, RunSpec, Path]]]:
    """Split ``pending`` jobs into those to run and those to copy from a twin.

    Studies run together can hold the same setting (the thesis's Sets A and B share
    configurations between their tables): it runs once, under the first study that has it
    (or not at all where a study already holds it, ``finished``), and the others get a copy
    of its rows (`copy_job`). Returns (to run, [(job, folder, twin, twin's folder)]).
    """
    source = {_setting(spec): (spec, folder) for spec, folder in reversed(finished)}
    to_run, copies = [], []
    for spec, folder in pending:
        twin = source.get(_setting(spec))
        if twin is None:
            source[_setting(spec)] = (spec, folder)
            to_run.append((spec, folder))
        else:
            copies.append((spec, folder, *twin))
    return to_run, copies


def _run_provenance(folder: Path, run_id: str) -> dict[str, Any] | None:
    return json.loads((folder / "runs" / f"{run_id}.meta.json").read_text()).get("provenance")


def collect(config: StudyConfig, folder: Path) -> dict[str, list[dict[str, str]]]:
    """Read every job's rows, in the study's job order, split by ``kind``."""
    out: dict[str, list[dict[str, str]]] = {"test": [], "learning": [], "episode": []}
    for spec in config.runs():
        for row in read_csv(folder / "runs" / f"{spec.run_id}.csv"):
            kind = row.get("kind", "test")
            if kind == "episode":  # its own file: only the columns it fills
                row = {k: v for k, v in row.items() if v != ""}
            else:
                row.pop("actions", None)  # a column of the job's episode row only
            out.setdefault(kind, []).append(row)
    return out


def run_study(
    config: StudyConfig, root: str | Path = "results", backend: str = "local", workers: int | None = None,
    address: str | None = None, quiet: bool = False, summarise: Callable[[Path], None] | None = None,
    allow_mixed: bool = False, draw: Callable[[Path], None] | None = None,
) -> Path:
    """Run (or resume) a study and write its combined CSVs (and ``draw`` its figures); return the study folder."""
    return run_studies([config], root, backend, workers, address, quiet, summarise, allow_mixed, draw)[0]


def run_studies(
    configs: Sequence[StudyConfig], root: str | Path = "results", backend: str = "local",
    workers: int | None = None, address: str | None = None, quiet: bool = False,
    summarise: Callable[[Path], None] | None = None, allow_mixed: bool = False,
    draw: Callable[[Path], None] | None = None, combined: Combined | None = None,
) -> list[Path]:
    """Run (or resume) several studies (a preset's parts) with one pool; return their folders.

    Every folder is locked and prepared first (a changed config is refused before any job runs;
    so are, without ``allow_mixed``, finished runs of other code and a finished study re-run by
    other code than its runs'; by the same code it is combined again), then the pending jobs of
    all the studies go to the backend together, `largest_first`, so no worker idles at the
    end of one study while another study's jobs wait; a setting that two studies share runs
    once (`shared_jobs`, `copy_job`). Then each study gets its combined CSVs, summary and
    ``meta.json``, as if it had run alone: its CSVs do not depend on what ran beside it, and
    ``draw(folder)`` draws its figures, the folders still locked (no other run rewrites the CSVs
    being drawn); then ``combined`` ranks them together, still locked. A Ray cluster is connected
    to before any folder is written. Once the folders are prepared, an OSError (a full disk, a
    read-only folder) ends in `studies.stops.StudyStopped`, Ctrl-C or SIGTERM in `StudyInterrupted`
    and a worker dead twice in `WorkerDied`: one line saying what was kept; the same call resumes.
    """
    names = [config.name for config in configs]
    locks = [Path(root) / name for name in [*names, *([combined.name] if combined else [])]]
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    origin = provenance.code_provenance()  # the code that runs now, not whatever is checked out at the end
    with refusals():
        if len(set(locks)) < len(locks):
            raise ValueError(f"studies run together{' and their ranking' if combined else ''} need distinct names "
                             f"(one folder each); got {[folder.name for folder in locks]}")
        backends.check_backend(backend, workers, address)
        if backend == "ray":
            backends.connect_ray(address)
    with locked(locks):
        with refusals():
            folders = [prepare(config, Path(root)) for config in configs]
            pending = [pending_jobs(config, folder) for config, folder in zip(configs, folders, strict=True)]
            finished = [(spec, folder) for config, folder, jobs in zip(configs, folders, pending, strict=True)
                        for spec in config.runs() if spec not in jobs]
            to_run, copies = shared_jobs(
                [(spec, folder) for jobs, folder in zip(pending, folders, strict=True) for spec in jobs], finished)
            origins = _origins(configs, folders, pending, copies, origin)
            if not allow_mixed:
                for config, runs in zip(configs, origins, strict=True):
                    provenance.check_unmixed(config.name, runs)
                    provenance.check_combined_by(config.name, runs, origin)
        t0 = time.perf_counter()
        with kept_if_stopped(f"running {', '.join(names)}", configs, folders):
            run_jobs(largest_first(to_run), backend, workers, address, quiet, origin)
            for job in copies:
                copy_job(*job)
        wall = time.perf_counter() - t0
        for config, folder, jobs in zip(configs, folders, pending, strict=True):
            copied = sum(copy[1] == folder for copy in copies)
            with kept_if_stopped(f"combining {folder}", configs, folders):
                _combine(config, folder, summarise, origin, {
                    "backend": backend, "started": started, "wall_s_this_invocation": wall,
                    "jobs_run_now": len(jobs) - copied, "jobs_copied_now": copied, "studies_run_together": names,
                })
        for folder in folders if draw is not None else []:
            with kept_if_stopped(f"drawing the figures of {folder}", configs, folders):
                draw(folder)
        if combined is not None:
            ranking = locks[-1]
            with kept_if_stopped(f"combining {ranking} from its parts", configs, folders):
                combined.combine(folders, ranking)
            with kept_if_stopped(f"drawing the figures of {ranking}", configs, folders):
                if combined.draw is not None:
                    combined.draw(ranking)
    return folders


def _origins(
    configs: Sequence[StudyConfig], folders: Sequence[Path], pending: Sequence[list[RunSpec]],
    copies: Sequence[tuple[RunSpec, Path, RunSpec, Path]], origin: dict[str, Any],
) -> list[dict[str, dict[str, Any] | None]]:
    """Per study, run id -> the provenance its run will have once this invocation ends."""
    copied = {(spec.run_id, folder): (twin, twin_folder) for spec, folder, twin, twin_folder in copies}
    out = []
    for config, folder, jobs in zip(configs, folders, pending, strict=True):
        runs: dict[str, dict[str, Any] | None] = {}
        for spec in config.runs():
            if spec not in jobs:
                runs[spec.run_id] = _run_provenance(folder, spec.run_id)
            elif (spec.run_id, folder) in copied:
                twin, twin_folder = copied[spec.run_id, folder]
                done = run_problem(twin_folder, twin.run_id) is None  # else the twin runs now
                runs[spec.run_id] = _run_provenance(twin_folder, twin.run_id) if done else origin
            else:
                runs[spec.run_id] = origin
        out.append(runs)
    return out


def _combine(config: StudyConfig, folder: Path, summarise: Callable[[Path], None] | None,
             origin: dict[str, Any], invocation: dict[str, Any]) -> None:
    """A finished study's combined CSVs, summary and ``meta.json`` (with its runs' provenance).

    ``origin`` is the code combining it; where its runs are all of other code (``--allow-mixed``),
    ``meta.json`` names it (``combined_by``) and says ``mixed``.
    """
    rows = collect(config, folder)
    atomic_write(folder / "tests.csv", _csv_of(rows["test"]))
    atomic_write(folder / "learning.csv", _csv_of(rows["learning"]))
    if rows.get("episode"):
        atomic_write(folder / "episode.csv", _csv_of(rows["episode"]))
    if summarise is not None:
        summarise(folder)
    metas = {spec.run_id: json.loads((folder / "runs" / f"{spec.run_id}.meta.json").read_text())
             for spec in config.runs()}
    origins = {run_id: meta.get("provenance") for run_id, meta in metas.items()}
    keys = {provenance.code_key(p) for p in origins.values()}
    one = next(iter(origins.values())) if len(keys) == 1 else None
    other_combiner = provenance.code_key(origin) not in keys
    meta = {
        "study": config.name, **invocation,
        "ended": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": None if one is None else one.get("git_commit"), "mixed": len(keys) > 1 or other_combiner,
        "provenance": one, "provenance_per_run": origins if len(keys) > 1 else None,
        "cpus": os.cpu_count(), "wall_s_per_run": {run_id: m["wall_s"] for run_id, m in metas.items()},
    }
    if other_combiner:
        meta["combined_by"] = origin
    if config.torch_arithmetic != "default":  # studies before the field have no key
        meta["torch_arithmetic"] = config.torch_arithmetic
    atomic_write(folder / "meta.json", json.dumps(meta, indent=2) + "\n")


def _csv_of(rows: Iterable[dict[str, str]]) -> str:
    rows = list(rows)
    if not rows:
        return ""
    return to_csv(rows)
