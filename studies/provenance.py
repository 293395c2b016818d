"""Where a run's numbers came from: the code (commit, uncommitted changes), packages and CPU.

Every run's ``.meta.json`` records `code_provenance` as the study started; `check_unmixed`
refuses to let one study hold runs of different code, and `check_combined_by` to let other code
than its runs' rewrite a finished study's summaries, unless asked to (``--allow-mixed``).
A dirty tree is told apart by a hash of its changes (`git diff HEAD` and the untracked,
not ignored files), so resuming from the same uncommitted edits is not mixing.
"""

from __future__ import annotations

import hashlib
import platform
import subprocess
import sys
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = ("numpy", "numba", "gymnasium", "scipy", "pandas", "torch", "stable-baselines3", "sb3-contrib", "ray")
CODE_KEYS = ("git_commit", "git_dirty", "git_diff_sha256")
"""The fields that say which code ran; runs that differ in one of them are mixed."""
_REPO = Path(__file__).resolve().parent.parent


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that compute or store the numbers."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def _git(*args: str) -> bytes | None:
    try:
        return subprocess.run(["git", *args], capture_output=True, check=True, cwd=_REPO).stdout
    except (OSError, subprocess.CalledProcessError):
        return None


def _cpu() -> dict[str, str]:
    """Model name and flags of the first CPU in /proc/cpuinfo (Linux), else what platform knows."""
    found = {"cpu_model": platform.processor() or platform.machine(), "cpu_flags": ""}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return found
    for line in text.splitlines():  # the first processor's lines come first
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            found["cpu_model"] = value.strip()
        elif key.strip() == "flags":
            found["cpu_flags"] = value.strip()
            break
    return found


_NOT_CODE = ":(exclude)results"
"""Studies write their own outputs under results/: they are not the code that made them."""


def _changes_sha256() -> str | None:
    """sha256 of ``git diff HEAD`` and of every untracked, not ignored file outside results/ (None when clean)."""
    diff = _git("diff", "HEAD", "--binary", "--", ".", _NOT_CODE)
    untracked = _git("ls-files", "--others", "--exclude-standard", "-z", "--", ".", _NOT_CODE)
    if diff is None or untracked is None or (not diff and not untracked):
        return None
    digest = hashlib.sha256(diff)
    for name in sorted(n for n in untracked.split(b"\0") if n):
        digest.update(b"\0" + name + b"\0")
        try:
            digest.update((_REPO / name.decode()).read_bytes())
        except OSError:
            continue
    return digest.hexdigest()


def code_provenance() -> dict[str, Any]:
    """This process's code, packages and machine, for a run's ``.meta.json``."""
    commit = _git("rev-parse", "HEAD")
    changes = _changes_sha256() if commit is not None else None
    return {
        "git_commit": None if commit is None else commit.decode().strip(),
        "git_dirty": changes is not None, "git_diff_sha256": changes,
        "packages": package_versions(), "python": sys.version.split()[0],
        "machine": platform.platform(), **_cpu(),
    }


def code_key(provenance: Mapping[str, Any] | None) -> tuple[Any, ...]:
    """What `check_unmixed` compares (a run written before provenance was recorded: all None)."""
    return tuple((provenance or {}).get(k) for k in CODE_KEYS)


def describe(key: tuple[Any, ...]) -> str:
    """A code key in words: ``commit 1a2b3c4d`` / ``... with uncommitted changes 9f8e7d6c``."""
    commit, dirty, changes = key
    if commit is None:
        return "code of unknown version (no provenance recorded)"
    return f"commit {commit[:10]}" + (f" with uncommitted changes {changes[:8]}" if dirty else "")


def check_unmixed(study: str, runs: Mapping[str, Mapping[str, Any] | None]) -> None:
    """Raise a ValueError if ``runs`` (run id -> provenance) come from more than one code version."""
    by_key: dict[tuple[Any, ...], list[str]] = {}
    for run_id, provenance in runs.items():
        by_key.setdefault(code_key(provenance), []).append(run_id)
    if len(by_key) > 1:
        parts = "; ".join(f"{len(ids)} run(s) from {describe(key)} (e.g. {ids[0]})" for key, ids in by_key.items())
        raise ValueError(
            f"study {study!r} would mix code versions: {parts}. Resume with the code that made its runs, "
            "start a new folder (--name), or pass --allow-mixed to keep each run's provenance in meta.json"
        )


def check_combined_by(study: str, runs: Mapping[str, Mapping[str, Any] | None],
                      combining: Mapping[str, Any] | None) -> None:
    """Raise a ValueError if ``runs``, of one code version (`check_unmixed`), are not of ``combining``'s.

    ``combining`` is the code that would write the study's summaries and ``meta.json`` now: other
    code than the runs' only gets there by re-running a study whose every run is finished.
    """
    keys = {code_key(provenance) for provenance in runs.values()}
    if len(keys) == 1 and (key := next(iter(keys))) != code_key(combining):
        raise ValueError(
            f"study {study!r} is finished: its {len(runs)} run(s) are from {describe(key)}, and re-running it "
            f"with {describe(code_key(combining))} would rewrite its summaries and meta.json with other code than "
            "made its runs. Re-run it with that code, start a new folder (--name), or pass --allow-mixed "
            "(meta.json then names the code that combined it)"
        )
