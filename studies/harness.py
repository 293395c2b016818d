"""Running a study: one file per finished job, written atomically, resumable, on a backend.

Layout of ``results/<study>/``: ``config.json`` (written before the first job), ``runs/`` (one
CSV per finished job plus its ``.meta.json``; a job is finished exactly when its CSV exists),
then, once every job is done, ``tests.csv`` (one row per test episode), ``learning.csv`` (one
row per learning block), ``summary.csv`` and ``meta.json``. Wall-clock times go to the meta
files only, so the CSVs of two runs of the same config are byte-identical.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import datetime, timezone
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from studies.config import RunSpec, StudyConfig

BACKENDS = ("local", "ray", "serial")
FIRST_COLUMNS = (
    "kind", "study", "agent", "representation", "rows", "cols", "scenario", "gamma", "run_seed",
    "block", "learning_episodes", "learning_steps", "test_episode", "episode_seed", "return",
    "length", "outcome", "sense", "move", "distance",
)
WALL_KEYS = ("wall_s", "train_wall_s")
PACKAGES = ("numpy", "numba", "gymnasium", "scipy", "pandas", "torch", "stable-baselines3", "sb3-contrib", "ray")


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """Rows -> CSV text with `FIRST_COLUMNS` first, then the other keys in sorted order."""
    keys = {k for row in rows for k in row}
    columns = [c for c in FIRST_COLUMNS if c in keys] + sorted(keys - set(FIRST_COLUMNS))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    return buffer.getvalue()


def read_csv(path: Path) -> list[dict[str, str]]:
    """A CSV as a list of dicts of strings."""
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def execute_job(spec: RunSpec, folder: str) -> float:
    """Run one job, write its CSV and meta atomically; return its wall seconds."""
    from studies.agents import AGENTS

    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    walls: dict[str, dict[str, float]] = {}  # block -> its wall keys (rows of a block repeat them)
    for row in AGENTS[spec.agent].run(spec):
        block_walls = {k: float(row.pop(k)) for k in WALL_KEYS if k in row}
        if block_walls:
            walls.setdefault(str(row.get("block")), block_walls)
        rows.append({**row, **spec.factors()})  # the study's names win over an agent's own
    wall = time.perf_counter() - start
    runs = Path(folder) / "runs"
    meta = {"run_id": spec.run_id, "wall_s": wall, "blocks_wall_s": walls, "rows": len(rows)}
    atomic_write(runs / f"{spec.run_id}.meta.json", json.dumps(meta, indent=2) + "\n")
    atomic_write(runs / f"{spec.run_id}.csv", to_csv(rows))
    return wall


def prepare(config: StudyConfig, root: Path) -> Path:
    """Create the study folder and its ``config.json``; refuse a changed config."""
    folder = root / config.name
    path = folder / "config.json"
    text = config.to_json()
    # Compared as configs, so a folder written before a field with a default was added resumes.
    if path.exists() and type(config).from_json(path.read_text()) != config:
        raise ValueError(
            f"{path} holds a different config than the one asked for; a study folder keeps one "
            "config. Use another study name (--name) or delete the folder to start afresh."
        )
    if not path.exists():
        atomic_write(path, text)
    return folder


def pending_jobs(config: StudyConfig, folder: Path) -> list[RunSpec]:
    """The jobs of the study whose CSV is not there yet."""
    return [s for s in config.runs() if not (folder / "runs" / f"{s.run_id}.csv").exists()]


def _progress(total: int, quiet: bool) -> Callable[[], None]:
    if quiet or os.environ.get("CI") or not sys.stderr.isatty():
        return lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="run", desc="runs")
    return lambda: bar.update(1)


def run_jobs(
    jobs: Sequence[tuple[RunSpec, Path]], backend: str = "local", workers: int | None = None,
    address: str | None = None, quiet: bool = False,
) -> None:
    """Execute ``(job, study folder)`` pairs on a backend, taken in the order given.

    Each finished job is on disk as soon as it ends.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose one of {', '.join(BACKENDS)}")
    tick = _progress(len(jobs), quiet)
    if not jobs:
        return
    if backend == "serial":
        for spec, folder in jobs:
            execute_job(spec, str(folder))
            tick()
    elif backend == "local":
        workers = workers or min(len(jobs), os.cpu_count() or 1)
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            for future in as_completed([pool.submit(execute_job, s, str(f)) for s, f in jobs]):
                future.result()
                tick()
    else:
        import ray

        ray.init(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(execute_job)
        waiting = [remote.remote(s, str(f)) for s, f in jobs]
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            ray.get(done)
            tick()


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


def copy_job(spec: RunSpec, folder: Path, twin: RunSpec, twin_folder: Path) -> None:
    """Write ``spec``'s CSV and meta from its finished twin's (same setting, another study).

    The rows are the twin's with this study's name: byte for byte what running the job
    would write (a job's rows depend on its setting and seeds only). The meta keeps the
    twin's wall seconds and names it (``shared_with``); the CSV is written last, so an
    interrupted copy is redone on resume.
    """
    runs = Path(folder) / "runs"
    twin_runs = Path(twin_folder) / "runs"
    meta = json.loads((twin_runs / f"{twin.run_id}.meta.json").read_text())
    meta = {**meta, "run_id": spec.run_id, "shared_with": f"{twin.study}/{twin.run_id}"}
    rows = [{**row, "study": spec.study} for row in read_csv(twin_runs / f"{twin.run_id}.csv")]
    atomic_write(runs / f"{spec.run_id}.meta.json", json.dumps(meta, indent=2) + "\n")
    atomic_write(runs / f"{spec.run_id}.csv", to_csv(rows))


def _versions() -> dict[str, str]:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def _git_commit() -> str | None:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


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
) -> Path:
    """Run (or resume) a study and write its combined CSVs; return the study folder."""
    return run_studies([config], root, backend, workers, address, quiet, summarise)[0]


def run_studies(
    configs: Sequence[StudyConfig], root: str | Path = "results", backend: str = "local",
    workers: int | None = None, address: str | None = None, quiet: bool = False,
    summarise: Callable[[Path], None] | None = None,
) -> list[Path]:
    """Run (or resume) several studies (a preset's parts) with one pool; return their folders.

    Every folder is prepared first (a changed config is refused before any job runs), then
    the pending jobs of all the studies go to the backend together, `largest_first`, so no
    worker idles at the end of one study while another study's jobs wait; a setting that two
    studies share runs once (`shared_jobs`, `copy_job`). Then each study
    gets its combined CSVs, summary and ``meta.json``, as if it had run alone: its CSVs do
    not depend on what ran beside it.
    """
    names = [config.name for config in configs]
    if len(set(names)) < len(names):
        raise ValueError(f"studies run together need distinct names (one folder each); got {names}")
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    commit = _git_commit()  # the code that runs now, not whatever is checked out at the end
    folders = [prepare(config, Path(root)) for config in configs]
    pending = [pending_jobs(config, folder) for config, folder in zip(configs, folders, strict=True)]
    finished = [(spec, folder) for config, folder, jobs in zip(configs, folders, pending, strict=True)
                for spec in config.runs() if spec not in jobs]
    to_run, copies = shared_jobs(
        [(spec, folder) for jobs, folder in zip(pending, folders, strict=True) for spec in jobs], finished)
    t0 = time.perf_counter()
    run_jobs(largest_first(to_run), backend, workers, address, quiet)
    for job in copies:
        copy_job(*job)
    wall = time.perf_counter() - t0
    for config, folder, jobs in zip(configs, folders, pending, strict=True):
        shared = sum(copy[1] == folder for copy in copies)
        rows = collect(config, folder)
        atomic_write(folder / "tests.csv", _csv_of(rows["test"]))
        atomic_write(folder / "learning.csv", _csv_of(rows["learning"]))
        if rows.get("episode"):
            atomic_write(folder / "episode.csv", _csv_of(rows["episode"]))
        if summarise is not None:
            summarise(folder)
        walls = {}
        for spec in config.runs():
            meta = json.loads((folder / "runs" / f"{spec.run_id}.meta.json").read_text())
            walls[spec.run_id] = meta["wall_s"]
        meta = {
            "study": config.name, "git_commit": commit, "packages": _versions(),
            "python": sys.version.split()[0], "machine": platform.platform(), "cpus": os.cpu_count(),
            "backend": backend, "started": started,
            "ended": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "wall_s_this_invocation": wall, "jobs_run_now": len(jobs) - shared, "jobs_copied_now": shared,
            "studies_run_together": names, "wall_s_per_run": walls,
        }
        atomic_write(folder / "meta.json", json.dumps(meta, indent=2) + "\n")
    return folders


def _csv_of(rows: Iterable[dict[str, str]]) -> str:
    rows = list(rows)
    if not rows:
        return ""
    return to_csv(rows)
