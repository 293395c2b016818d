"""A study's run files: one CSV per finished job, then its ``.meta.json`` vouching for it.

The meta records the CSV's row count and sha256 (and the code, packages and CPU that made it);
a job is finished exactly when its CSV matches its meta (`run_problem`). Both are written
atomically (`leak_env.files.atomic_write`), and a stopped worker removes what it was writing
(`remove_partial_files`), so a stop leaves only finished runs.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from leak_env.files import atomic_write, remove_partial_writes
from studies.config import RunSpec

FIRST_COLUMNS = (
    "kind", "study", "agent", "representation", "rows", "cols", "scenario", "gamma", "run_seed",
    "block", "learning_episodes", "learning_steps", "test_episode", "episode_seed", "return", "expected_return",
    "length", "outcome", "sense", "move", "distance",
)

_UNVOUCHED: dict[str, Path] = {}
"""Run CSV -> its meta, while `write_run` is between the two (`remove_partial_files` removes a CSV without its meta)."""


def remove_partial_files() -> None:
    """Remove the temporary files of writes in progress and a run CSV whose meta is not written yet.

    A stopped worker calls it before it exits, so a stop leaves only finished runs.
    """
    remove_partial_writes()
    for csv_path, meta_path in list(_UNVOUCHED.items()):
        if not meta_path.exists():
            Path(csv_path).unlink(missing_ok=True)


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def write_run(runs: Path, run_id: str, rows: Sequence[dict[str, Any]], meta: dict[str, Any]) -> None:
    """A run's CSV, then its meta with the CSV's row count and sha256: the meta vouches for the CSV."""
    text = to_csv(rows)
    csv_path, meta_path = runs / f"{run_id}.csv", runs / f"{run_id}.meta.json"
    meta = {**meta, "run_id": run_id, "rows": len(rows), "csv_sha256": _sha256(text)}
    _UNVOUCHED[str(csv_path)] = meta_path
    try:
        atomic_write(csv_path, text)
        atomic_write(meta_path, json.dumps(meta, indent=2) + "\n")
    except BaseException:  # a full disk, say: a CSV without its meta is no finished run, so none is left
        csv_path.unlink(missing_ok=True)
        raise
    finally:
        del _UNVOUCHED[str(csv_path)]


def run_problem(folder: Path, run_id: str) -> str | None:
    """Why run ``run_id`` does not count as finished (None when its CSV matches its meta).

    A meta written before the hash was recorded cannot vouch for its CSV (a row count misses an
    edited number): such a run is unverified, and runs again.
    """
    csv_path, meta_path = folder / "runs" / f"{run_id}.csv", folder / "runs" / f"{run_id}.meta.json"
    if not csv_path.exists():
        return "no CSV"
    try:
        meta = json.loads(meta_path.read_text())
        expected = int(meta["rows"])
    except FileNotFoundError:
        return "its CSV has no .meta.json (stopped between the two)"
    except (ValueError, KeyError, TypeError):
        return "its .meta.json is unreadable"
    if "csv_sha256" not in meta:
        return "its .meta.json records no sha256 of its CSV (written before the hash was), so the CSV is unverified"
    text = csv_path.read_bytes().decode(errors="replace")
    if _sha256(text) != meta["csv_sha256"]:
        return "its CSV's sha256 differs from the one its .meta.json recorded"
    found = len(list(csv.DictReader(io.StringIO(text))))
    if found != expected or not text.endswith("\n"):
        return f"its CSV has {found} rows where its .meta.json recorded {expected}"
    return None


def copy_job(spec: RunSpec, folder: Path, twin: RunSpec, twin_folder: Path) -> None:
    """Write ``spec``'s CSV and meta from its finished twin's (same setting, another study).

    The rows are the twin's with this study's name: byte for byte what running the job
    would write (a job's rows depend on its setting and seeds only). The meta keeps the
    twin's wall seconds and provenance and names it (``shared_with``).
    """
    twin_runs = Path(twin_folder) / "runs"
    meta = json.loads((twin_runs / f"{twin.run_id}.meta.json").read_text())
    meta = {**meta, "shared_with": f"{twin.study}/{twin.run_id}"}
    rows = [{**row, "study": spec.study} for row in read_csv(twin_runs / f"{twin.run_id}.csv")]
    write_run(Path(folder) / "runs", spec.run_id, rows, meta)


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
