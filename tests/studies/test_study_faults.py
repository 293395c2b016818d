"""The study harness under faults: verified resumes, provenance, the folder lock, partial files,
permissions, an unreachable Ray cluster, and stopping with Ctrl-C, SIGTERM and SIGKILL."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from studies import harness, provenance, run_files, stops
from studies.config import StudyConfig
from studies.harness import run_study
from studies.stops import StudyRefused

CODE_PROVENANCE = provenance.code_provenance  # the fixture below stands in for it in most tests
TINY = dict(name="tiny", agents=("report_at_once", "seek"), grids=((2, 2),), seeds=(0, 1, 2),
            test_episodes=15, max_steps=60)


@pytest.fixture(autouse=True)
def one_code_version(monkeypatch):
    """The code's provenance taken once per test (others' edits to a shared tree would change it)."""
    once = provenance.code_provenance()
    monkeypatch.setattr(provenance, "code_provenance", lambda: once)
    return once


def _count_calls(monkeypatch):
    calls = []
    real = harness.execute_job
    monkeypatch.setattr(harness, "execute_job",
                        lambda spec, f, *rest: calls.append(spec.run_id) or real(spec, f, *rest))
    return calls


def _damage_empty(path: Path) -> None:
    path.write_text("")


def _damage_line(path: Path) -> None:  # cut at a line boundary: 10 rows lost
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-10]))


def _damage_mid_line(path: Path) -> None:
    text = path.read_text()
    path.write_text(text[: len(text) // 2])


def _damage_same_length(path: Path) -> None:  # one digit changed: only the hash sees it
    text = path.read_text()
    at = text.index(",-") + 2
    path.write_text(text[:at] + ("1" if text[at] != "1" else "2") + text[at + 1:])


@pytest.mark.parametrize("damage", [_damage_empty, _damage_line, _damage_mid_line, _damage_same_length])
def test_a_damaged_run_csv_is_named_and_run_again(tmp_path, monkeypatch, capsys, damage):
    """Resume took any existing CSV as finished: an empty one lost 20 test rows, one cut at a line
    boundary changed a mean, one cut mid-line made every later run fail."""
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    clean = (folder / "tests.csv").read_bytes()
    victim = sorted((folder / "runs").glob("seek-*.csv"))[0]
    damage(victim)
    calls = _count_calls(monkeypatch)
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == [victim.stem]
    assert victim.stem in capsys.readouterr().err
    assert (folder / "tests.csv").read_bytes() == clean


def test_a_csv_without_its_meta_is_run_again(tmp_path, monkeypatch):
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    victim = sorted((folder / "runs").glob("*.meta.json"))[0]
    victim.unlink()
    calls = _count_calls(monkeypatch)
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == [victim.name.removesuffix(".meta.json")]


def test_every_run_records_its_provenance_and_a_study_refuses_to_mix(tmp_path, monkeypatch, one_code_version):
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    meta = json.loads(next((folder / "runs").glob("*.meta.json")).read_text())
    for key in ("git_commit", "git_dirty", "git_diff_sha256", "packages", "cpu_model", "cpu_flags"):
        assert key in meta["provenance"], key
    assert meta["provenance"]["packages"]["numpy"] and meta["provenance"] == one_code_version
    assert json.loads((folder / "meta.json").read_text())["mixed"] is False
    # A run lost (seek's job: all its seeds), then the code changes (a new commit): resuming
    # would mix two code versions.
    for lost in (folder / "runs").glob("seek-*.csv"):
        lost.unlink()
    other = {**one_code_version, "git_commit": "f" * 40, "git_dirty": False, "git_diff_sha256": None}
    monkeypatch.setattr(provenance, "code_provenance", lambda: other)
    calls = _count_calls(monkeypatch)
    with pytest.raises(StudyRefused, match=r"would mix code versions.*commit ffffffffff.*--allow-mixed"):
        run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == []
    run_study(config, tmp_path, backend="serial", quiet=True, allow_mixed=True)
    study = json.loads((folder / "meta.json").read_text())
    assert study["mixed"] is True and study["git_commit"] is None
    commits = [p["git_commit"] for p in study["provenance_per_run"].values()]
    assert commits.count("f" * 40) == 1 and len(commits) == 2
    # Uncommitted changes differ by their hash: the same commit with other edits is other code.
    edited = {**one_code_version, "git_dirty": True, "git_diff_sha256": "0" * 64}
    assert provenance.code_key(edited) != provenance.code_key(one_code_version)


def test_the_code_provenance_names_a_dirty_tree(tmp_path, monkeypatch):
    """A dirty tree was recorded as plain HEAD."""
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    (repo / "a.py").write_text("x = 1\n")
    subprocess.run([*git, "add", "a.py"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "a"], check=True)
    monkeypatch.setattr(provenance, "_REPO", repo)
    clean = CODE_PROVENANCE()
    assert clean["git_dirty"] is False and len(clean["git_commit"]) == 40
    (repo / "a.py").write_text("x = 2\n")
    dirty = CODE_PROVENANCE()
    assert dirty["git_dirty"] is True and dirty["git_commit"] == clean["git_commit"]
    (repo / "a.py").write_text("x = 3\n")
    assert CODE_PROVENANCE()["git_diff_sha256"] != dirty["git_diff_sha256"]
    assert CODE_PROVENANCE()["cpu_model"]


def test_a_study_folder_in_use_is_refused(tmp_path):
    """Two invocations at once were both accepted and left config.json beside other rows."""
    config = StudyConfig(**TINY)
    with stops.locked([tmp_path / "tiny"]):
        with pytest.raises(StudyRefused, match="in use by another run"):
            run_study(config, tmp_path, backend="serial", quiet=True)
        assert not (tmp_path / "tiny" / "config.json").exists()
    run_study(config, tmp_path, backend="serial", quiet=True)  # the lock went with its holder


def test_partial_files_of_a_killed_run_are_removed_and_results_follow_the_umask(tmp_path):
    config = StudyConfig(**TINY)
    runs = tmp_path / "tiny" / "runs"
    runs.mkdir(parents=True)
    stale = [runs / ".seek-x.csv.abc123.tmp", tmp_path / "tiny" / ".tests.csv.def456.tmp"]
    for path in stale:
        path.write_text("half a fi")
    old = os.umask(0o022)
    try:
        folder = run_study(config, tmp_path, backend="serial", quiet=True)
    finally:
        os.umask(old)
    assert not any(path.exists() for path in stale)
    for path in [folder / "tests.csv", folder / "config.json", *runs.iterdir()]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path  # mkstemp's files are 0600


def test_a_write_stopped_as_its_temporary_file_is_created_leaves_nothing(tmp_path, monkeypatch):
    """A stop can land right after the temporary file is created, before any other line of the
    write runs: the stopped worker's `run_files.remove_partial_files` must know the file already
    (it did not when the name was registered after ``mkstemp`` made the file: a CI run left one)."""
    real_open = os.open
    left: list[str] = []

    def stopped_after_open(file, flags, *args, **kwargs):
        fd = real_open(file, flags, *args, **kwargs)
        if str(file).endswith(".tmp"):
            run_files.remove_partial_files()  # what the worker's SIGTERM handler does, then it exits
            left.extend(p.name for p in tmp_path.iterdir())
            os.close(fd)
            raise KeyboardInterrupt
        return fd

    monkeypatch.setattr(os, "open", stopped_after_open)
    with pytest.raises(KeyboardInterrupt):
        run_files.atomic_write(tmp_path / "run-1.csv", "a\n1\n")
    monkeypatch.undo()
    assert left == [], "the temporary file outlived the stop"
    assert list(tmp_path.iterdir()) == []


def test_a_worker_stopped_between_a_runs_csv_and_its_meta_leaves_neither(tmp_path, monkeypatch):
    """A stopped worker runs `run_files.remove_partial_files` and exits; stopped after the run's CSV
    and before its meta (the stop lands in the meta's write), it must not leave the CSV behind:
    a stop leaves only finished runs (the interrupt tests below hit this window by chance)."""
    write = run_files.atomic_write

    def stopped_before_meta(path, text):
        if path.name.endswith(".meta.json"):
            run_files.remove_partial_files()  # what the worker's SIGTERM handler does, then it exits
            raise KeyboardInterrupt
        write(path, text)

    runs = tmp_path / "runs"
    monkeypatch.setattr(run_files, "atomic_write", stopped_before_meta)
    with pytest.raises(KeyboardInterrupt):
        run_files.write_run(runs, "run-1", [{"a": 1}], {})
    assert list(runs.iterdir()) == []
    monkeypatch.setattr(run_files, "atomic_write", write)
    run_files.write_run(runs, "run-1", [{"a": 1}], {})  # not stopped: both files, the meta vouching for the CSV
    run_files.remove_partial_files()  # after a finished write nothing is removed
    assert sorted(p.name for p in runs.iterdir()) == ["run-1.csv", "run-1.meta.json"]
    assert run_files.run_problem(tmp_path, "run-1") is None


def test_an_unreachable_ray_address_fails_in_bounded_time(tmp_path, monkeypatch):
    """``--address 127.0.0.1:1`` retried for minutes with warnings only."""
    from studies import backends

    monkeypatch.setattr(backends, "RAY_CONNECT_TIMEOUT_S", 1.0)
    start = time.monotonic()
    with pytest.raises(StudyRefused, match=r"127\.0\.0\.1:1.*no Ray cluster answered within 1 s"):
        run_study(StudyConfig(**TINY), tmp_path, backend="ray", address="127.0.0.1:1", quiet=True)
    assert time.monotonic() - start < 10
    assert not (tmp_path / "tiny").exists()


# ---------------------------------------------------------------- stopping

SLOW = ["--set", 'agents=["linear_q"]', "--set", 'representations=["ego_0","ego_1","ego_2","ego_full"]',
        "--set", "grids=[[3,3]]", "--set", "seeds=[0]", "--set", 'scenarios=["corr_corr","wrong_corr"]',
        "--set", "learning_episodes=400", "--set", "block_episodes=400", "--set", "test_episodes=10",
        "--backend", "local", "--workers", "2", "--no-figures", "--allow-mixed"]
"""Eight jobs of a few seconds each on two workers. ``--allow-mixed``: the resume is not what
these tests are about, and others' edits to a shared tree would otherwise refuse it."""


def _children(pid: int) -> set[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return set()
    return {int(p) for p in text.split()}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _start(root: Path) -> tuple[subprocess.Popen, set[int]]:
    cmd = [sys.executable, "-m", "studies", "run", "smoke", "--root", str(root), "--quiet", "--name", "slow", *SLOW]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    runs = root / "slow" / "runs"
    deadline = time.time() + 240
    workers: set[int] = set()
    while time.time() < deadline and len(list(runs.glob("*.csv"))) < 1:
        workers |= {c for c in _children(proc.pid) if "spawn_main" in _cmdline(c)}
        time.sleep(0.05)
    workers |= {c for c in _children(proc.pid) if "spawn_main" in _cmdline(c)}
    assert proc.poll() is None, proc.stderr.read()
    assert len(workers) == 2
    return proc, workers


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.time() + seconds
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if _alive(p)}


def _finished(root: Path) -> int:
    """The number of finished runs (CSV and .meta.json agree) while the study runs: a worker may
    be writing a CSV, or be between a run's CSV and its .meta.json, right now."""
    runs = [p.stem for p in (root / "slow" / "runs").glob("*.csv")]
    return sum(run_files.run_problem(root / "slow", run_id) is None for run_id in runs)


def _check_stopped(root: Path) -> int:
    """After the study stopped: no partial file is left, and every run with a CSV is whole."""
    assert not list((root / "slow").rglob("*.tmp")), "a partial file was left behind"
    finished = [p.stem for p in (root / "slow" / "runs").glob("*.csv")]
    assert all(run_files.run_problem(root / "slow", run_id) is None for run_id in finished)
    return len(finished)


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_one_interrupt_stops_within_seconds_and_the_next_run_resumes(tmp_path, how):
    """Ctrl-C ran every queued job on (1 of 16 done -> 14 of 16 at exit, 11.7 s later)."""
    proc, workers = _start(tmp_path)
    finished_before = _finished(tmp_path)
    start = time.monotonic()
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)  # the terminal signals the whole process group
    else:
        proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    assert time.monotonic() - start < 10
    assert proc.returncode == 130, proc.stderr.read()
    assert _wait_gone(workers, 5) == set(), "a worker outlived the study"
    finished = _check_stopped(tmp_path)
    assert finished_before <= finished < 8, "queued jobs were cancelled"
    cmd = [sys.executable, "-m", "studies", "run", "smoke", "--root", str(tmp_path), "--quiet", "--name", "slow",
           *SLOW]
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((tmp_path / "slow" / "meta.json").read_text())["jobs_run_now"] == 8 - finished


def test_workers_die_with_a_killed_study(tmp_path):
    """SIGKILL of the main process left workers running on, then idle forever at 230 MB each."""
    proc, workers = _start(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert _wait_gone(workers, 10) == set(), "a worker outlived the study"
    _check_stopped(tmp_path)  # the stopped workers removed their partial files


def test_study_outputs_under_results_are_not_code_changes():
    """A study's own files under results/ (untracked until committed) must not make the next
    invocation's code look changed: resuming a study would otherwise be refused as mixing."""
    import uuid

    from studies import provenance

    before = provenance._changes_sha256()
    folder = provenance._REPO / "results" / f"_probe_{uuid.uuid4().hex[:8]}"
    folder.mkdir()
    try:
        (folder / "config.json").write_text("{}\n")
        assert provenance._changes_sha256() == before
    finally:
        (folder / "config.json").unlink()
        folder.rmdir()


# ---------------------------------------------------------------- issue 34: hashless metas, re-runs, dead workers

def test_a_run_whose_meta_records_no_hash_is_run_again(tmp_path, monkeypatch, capsys):
    """A meta without ``csv_sha256`` was checked by its row count only: an edited CSV passed."""
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    clean = (folder / "tests.csv").read_bytes()
    victim = sorted((folder / "runs").glob("seek-*.csv"))[0]
    meta_path = victim.with_suffix(".meta.json")
    meta = json.loads(meta_path.read_text())
    del meta["csv_sha256"]
    meta_path.write_text(json.dumps(meta))
    _damage_same_length(victim)  # the row count is the meta's
    calls = _count_calls(monkeypatch)
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == [victim.stem]
    err = capsys.readouterr().err
    assert victim.stem in err and "sha256" in err
    assert (folder / "tests.csv").read_bytes() == clean
    assert "csv_sha256" in json.loads(meta_path.read_text())


def test_a_finished_study_rerun_by_other_code_is_refused(tmp_path, monkeypatch, one_code_version):
    """Every run finished, a re-run by changed code rewrote the summaries and meta.json as ``mixed: false``."""
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    before = {name: (folder / name).read_bytes() for name in ("tests.csv", "learning.csv", "meta.json")}
    other = {**one_code_version, "git_commit": "f" * 40, "git_dirty": False, "git_diff_sha256": None}
    monkeypatch.setattr(provenance, "code_provenance", lambda: other)
    calls = _count_calls(monkeypatch)
    with pytest.raises(StudyRefused, match=r"'tiny' is finished.*commit ffffffffff.*--allow-mixed") as refused:
        run_study(config, tmp_path, backend="serial", quiet=True)
    assert "\n" not in str(refused.value)
    assert calls == []
    assert {name: (folder / name).read_bytes() for name in before} == before
    run_study(config, tmp_path, backend="serial", quiet=True, allow_mixed=True)
    study = json.loads((folder / "meta.json").read_text())
    assert calls == [] and study["mixed"] is True
    assert study["provenance"] == one_code_version and study["combined_by"]["git_commit"] == "f" * 40


def test_a_study_rerun_by_the_same_code_resumes_or_recombines(tmp_path, monkeypatch):
    """The refusal above leaves the same code's re-runs alone: a finished folder re-combines and
    runs nothing, an unfinished one runs what it lacks."""
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    clean = (folder / "tests.csv").read_bytes()
    calls = _count_calls(monkeypatch)
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == [] and (folder / "tests.csv").read_bytes() == clean
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["mixed"] is False and "combined_by" not in meta and meta["jobs_run_now"] == 0
    lost = sorted((folder / "runs").glob("seek-*.csv"))[0]
    lost.unlink()
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert calls == [lost.stem] and (folder / "tests.csv").read_bytes() == clean


def _dies_once(marker: str, index: int) -> int:
    """Job 1 SIGKILLs its own worker (as the OOM killer would) the first time it runs."""
    if index == 1 and not os.path.exists(marker):
        Path(marker).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    Path(f"{marker}.done{index}").touch()
    return index


def _last_always_dies(marker: str, index: int) -> int:
    if index == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    Path(f"{marker}.done{index}").touch()
    return index


def test_a_killed_worker_is_named_and_its_unfinished_jobs_run_again_once(tmp_path, capsys):
    """One killed worker ended the study with a 23-line BrokenProcessPool traceback and no retry."""
    from studies import backends

    marker = str(tmp_path / "marker")
    ticked: list[tuple] = []
    backends.run(_dies_once, [(marker, i) for i in range(4)], "local", 2, None,
                 lambda *args: ticked.append(args), run_files.remove_partial_files)
    assert sorted(args[0][1] for args in ticked) == [0, 1, 2, 3]  # each job once
    assert all(Path(f"{marker}.done{i}").exists() for i in range(4))
    (line,) = [line for line in capsys.readouterr().err.splitlines() if "died" in line]
    assert repr((marker, 1)) in line and "SIGKILL" in line and "again in a fresh pool" in line


def test_a_worker_killed_again_after_the_retry_ends_in_one_line_keeping_the_finished_jobs(tmp_path, capsys):
    from studies import backends

    marker = str(tmp_path / "marker")
    with pytest.raises(stops.WorkerDied, match=r"killed by SIGKILL.*again after a retry in a fresh pool") as died:
        backends.run(_last_always_dies, [(marker, i) for i in range(4)], "local", 1, None,
                     lambda *args: None, run_files.remove_partial_files)
    assert "\n" not in str(died.value) and repr((marker, 3)) in str(died.value)
    assert all(Path(f"{marker}.done{i}").exists() for i in range(3))


_EXECUTE_JOB = harness.execute_job


def _seek_always_dies(spec, folder, origin=None):
    """`harness.execute_job`, but seek's job SIGKILLs its worker (in a spawned worker too: pickled by name)."""
    if spec.agent == "seek":
        os.kill(os.getpid(), signal.SIGKILL)
    return _EXECUTE_JOB(spec, folder, origin)


def test_the_command_line_prints_a_dead_worker_in_one_line_saying_what_is_kept(tmp_path, monkeypatch, capsys):
    """A worker dead twice said "N of M job(s) finished and are kept", not where, unlike every other failure."""
    from studies import __main__ as cli

    monkeypatch.setattr(harness, "execute_job", _seek_always_dies)
    argv = ["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "local", "--workers", "1", "--quiet",
            "--no-figures"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    retry, line = err.splitlines()  # the first death's line (the retry), then the error's
    assert "Traceback" not in err and retry.endswith("unfinished job(s) again in a fresh pool")
    assert re.search(r"a pool worker died running tiny/seek\S* \(killed by SIGKILL", line), line
    assert re.search(rf"; [01] finished run\(s\) of 2 are kept in {re.escape(str(tmp_path / 'tiny'))}; ", line), line
    assert line.endswith("use fewer --workers, then run the same command to resume")


# ---------------------------------------------------------------- issue 34: full disks, read-only folders, Ray, figures

def _study_file(tmp_path: Path) -> str:
    path = tmp_path / "tiny.json"
    path.write_text(StudyConfig(**TINY).to_json())
    return str(path)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


_REAL_OPEN = os.open


def _refuse_creating(monkeypatch, code: int, after: int) -> None:
    """``os.open`` refuses, with ``code``, to create a run's .meta.json once ``after`` of them were written.

    At the level of the operating system, so every writer meets it as it would a full or
    read-only disk, and so it holds where tests run as root (chmod does not stop root's writes).
    """
    metas = []

    def refusing_open(file, flags, *args, **kwargs):
        if flags & os.O_CREAT and ".meta.json." in os.fsdecode(file):
            if len(metas) >= after:
                raise OSError(code, os.strerror(code), file)
            metas.append(file)
        return _REAL_OPEN(file, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", refusing_open)


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_a_full_disk_or_a_read_only_folder_ends_in_one_line_and_keeps_the_finished_runs(
        tmp_path, monkeypatch, capsys, code):
    """A full disk or a read-only folder ended in a 16-82-line traceback, saying nothing of what was kept."""
    from studies import __main__ as cli

    _refuse_creating(monkeypatch, code, after=1)
    argv = ["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "serial", "--quiet", "--no-figures"]
    assert cli.main(argv) == 1
    line = _one_line(capsys)
    folder = tmp_path / "tiny"
    assert os.strerror(code) in line and "1 finished run(s) of 2 are kept in " + str(folder) in line
    assert line.endswith("then run the same command to resume")
    metas = sorted(p.name for p in (folder / "runs").glob("*.meta.json"))
    assert re.search(r": \S+/runs/(\S+)\.meta\.json;", line)[1] + ".meta.json" not in metas  # the file, not its .tmp
    # The run whose meta failed left no CSV (nothing a resume must check); no temporary file is left.
    assert sorted(p.stem for p in (folder / "runs").glob("*.csv")) == [m.removesuffix(".meta.json") for m in metas]
    assert not list(folder.rglob("*.tmp")) and not (folder / "tests.csv").exists()
    monkeypatch.setattr(os, "open", _REAL_OPEN)
    calls = _count_calls(monkeypatch)
    assert cli.main(argv) == 0
    assert len(calls) == 1 and calls[0] + ".meta.json" not in metas  # only the unfinished run ran


def test_a_finished_study_in_a_read_only_folder_fails_in_one_line_and_loses_nothing(tmp_path, monkeypatch, capsys):
    """Re-running a finished study combines it again: in a read-only folder that write fails."""
    from studies import __main__ as cli

    argv = ["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "serial", "--quiet", "--no-figures"]
    assert cli.main(argv) == 0
    folder = tmp_path / "tiny"
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    capsys.readouterr()

    def read_only(file, flags, *args, **kwargs):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), file)
        return _REAL_OPEN(file, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    assert cli.main(argv) == 1
    line = _one_line(capsys)
    assert f"Read-only file system: {folder / 'tests.csv'}; 2 finished run(s) of 2 are kept in {folder}" in line
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before


def _serve(reply: bytes) -> tuple[str, socket.socket]:
    """A local server that answers every connection with ``reply``: something other than a Ray cluster."""
    server = socket.create_server(("127.0.0.1", 0))

    def answer() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed: the test is over
                return
            with conn:
                conn.sendall(reply)
                conn.settimeout(2.0)
                try:
                    conn.recv(64)
                except OSError:
                    pass

    threading.Thread(target=answer, daemon=True).start()
    return f"127.0.0.1:{server.getsockname()[1]}", server


def test_a_ray_address_where_something_else_answers_is_refused_before_anything_is_written(tmp_path, capsys):
    """A web server's port passed the connection check: config.json was written, then ray.init failed
    in a 30-line traceback (or retried for minutes)."""
    from studies import __main__ as cli

    address, server = _serve(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
    try:
        start = time.monotonic()
        with pytest.raises(SystemExit) as refused:
            cli.main(["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "ray", "--address", address,
                      "--quiet"])
    finally:
        server.close()
    # Refused at once, not after minutes of retries (30 s: importing Ray alone took 15 s on a loaded 2-core machine).
    assert refused.value.code == 2 and time.monotonic() - start < 30
    line = _one_line(capsys)
    assert address in line and "not a Ray cluster" in line and "HTTP/1.1" in line
    assert not (tmp_path / "tiny").exists()


def test_a_ray_cluster_that_refuses_the_connection_is_one_line_before_anything_is_written(
        tmp_path, monkeypatch, capsys):
    """Past the protocol check (the server answers HTTP/2 as Ray's GCS does), ``ray.init`` can still
    fail (no auth token, another Ray version): one line, and still no folder."""
    ray = pytest.importorskip("ray")
    from studies import __main__ as cli

    def refused(*args, **kwargs):
        raise ConnectionError("the GCS refused this client\nand a second line of detail")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", refused)
    address, server = _serve(bytes(3) + b"\x04" + bytes(5))  # an empty SETTINGS frame on stream 0
    try:
        with pytest.raises(SystemExit) as refused:
            cli.main(["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "ray", "--address", address,
                      "--quiet"])
    finally:
        server.close()
    assert refused.value.code == 2
    line = _one_line(capsys)
    assert address in line and "ConnectionError: the GCS refused this client" in line
    assert not (tmp_path / "tiny").exists()


@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))],
                         ids=["ctrl-c", "full-disk"])
def test_a_stop_while_figures_are_drawn_is_one_line_under_the_lock_and_keeps_the_study(
        tmp_path, monkeypatch, capsys, stop):
    """Ctrl-C while the figures were drawn ended in a traceback; they were drawn after the folder's
    lock was released, so another run could rewrite the CSVs being drawn."""
    from matplotlib.figure import Figure

    from studies import __main__ as cli

    folder, saves, locked_out = tmp_path / "tiny", [], []
    real_savefig = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        try:
            with stops.locked([folder]):
                pass
        except StudyRefused:
            locked_out.append(fname)
        saves.append(fname)
        if len(saves) == 2:  # the second figure stops half written
            Path(fname).write_bytes(b"\x89PNG half")
            raise stop
        return real_savefig(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    code = cli.main(["run", _study_file(tmp_path), "--root", str(tmp_path), "--backend", "serial", "--quiet"])
    line = _one_line(capsys)
    assert code == (130 if stop is KeyboardInterrupt else 1)
    assert f"drawing the figures of {folder}" in line and f"2 finished run(s) of 2 are kept in {folder}" in line
    assert line.endswith("run the same command to resume")
    assert len(locked_out) == len(saves) == 2, "a figure was drawn without the study folder's lock"
    assert not list(tmp_path.rglob("*.tmp"))
    assert [p.read_bytes()[:8] for p in (folder / "figures").glob("*.png")] == [b"\x89PNG\r\n\x1a\n"]
    for name in ("tests.csv", "summary.csv", "meta.json"):
        assert (folder / name).exists()


def test_the_harness_draws_each_study_under_its_lock_once_it_is_combined(tmp_path):
    drawn = []

    def draw(folder: Path) -> None:
        with pytest.raises(StudyRefused, match="in use by another run"):
            with stops.locked([folder]):
                pass
        drawn.append(sorted(p.name for p in folder.iterdir()))

    run_study(StudyConfig(**TINY), tmp_path, backend="serial", quiet=True, draw=draw)
    assert len(drawn) == 1 and {"tests.csv", "meta.json"} <= set(drawn[0])


# ---------------------------------------------------------------- a combined preset's ranking across its parts

def _tiny_combined_preset(monkeypatch) -> list[str]:
    """``tinies``: a combined preset (`studies.presets.COMBINED`) of two tiny parts; returns their names."""
    from studies import presets

    parts = [StudyConfig(**{**TINY, "name": "tiny_a"}), StudyConfig(**{**TINY, "name": "tiny_b", "grids": ((3, 3),)})]
    real = presets.preset
    monkeypatch.setattr(presets, "preset", lambda name: parts if name == "tinies" else real(name))
    monkeypatch.setattr(presets, "COMBINED", (*presets.COMBINED, "tinies"))
    return [part.name for part in parts]


_TINIES = ["run", "tinies", "--backend", "serial", "--quiet", "--no-figures"]


@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))],
                         ids=["ctrl-c", "full-disk"])
def test_a_stop_while_a_combined_preset_is_ranked_is_one_line_under_the_locks(tmp_path, monkeypatch, capsys, stop):
    """The ranking (results/compare from its parts) was written after every lock was released, and a
    full disk or Ctrl-C there ended in a traceback."""
    from studies import __main__ as cli
    from studies import summary

    names, ranking, locked_out = _tiny_combined_preset(monkeypatch), tmp_path / "tinies", []
    real_combine = summary.combine

    def combine(folders, out):
        for folder in [out, *folders]:
            try:
                with stops.locked([folder]):
                    pass
            except StudyRefused:
                locked_out.append(folder)
        raise stop

    monkeypatch.setattr(summary, "combine", combine)
    code = cli.main([*_TINIES, "--root", str(tmp_path)])
    line = _one_line(capsys)
    assert code == (130 if stop is KeyboardInterrupt else 1)
    assert f"combining {ranking} from its parts" in line
    assert f"2 finished run(s) of 2 are kept in {tmp_path / names[0]}, 2 of 2 in {tmp_path / names[1]}" in line
    assert line.endswith("run the same command to resume")
    assert locked_out == [ranking, *(tmp_path / name for name in names)], "ranked without every folder's lock"
    monkeypatch.setattr(summary, "combine", real_combine)
    assert cli.main([*_TINIES, "--root", str(tmp_path)]) == 0
    assert (ranking / "aggregate.csv").exists()


def test_a_combined_preset_whose_ranking_folder_is_in_use_is_refused_before_any_job_runs(
        tmp_path, monkeypatch, capsys):
    from studies import __main__ as cli

    names = _tiny_combined_preset(monkeypatch)
    with stops.locked([tmp_path / "tinies"]):
        with pytest.raises(SystemExit) as refused:
            cli.main([*_TINIES, "--root", str(tmp_path)])
    assert refused.value.code == 2 and "tinies is in use by another run" in _one_line(capsys)
    assert not any((tmp_path / name / "config.json").exists() for name in names)


def test_a_refused_combined_preset_leaves_no_empty_folder_behind(tmp_path, monkeypatch, capsys):
    """A refusal after the locks were taken left the ranking's folder created and empty."""
    from studies import __main__ as cli

    names = _tiny_combined_preset(monkeypatch)
    held = tmp_path / names[1] / "config.json"
    held.parent.mkdir()
    held.write_text(StudyConfig(**{**TINY, "name": names[1], "seeds": (7,)}).to_json())
    with pytest.raises(SystemExit) as refused:
        cli.main([*_TINIES, "--root", str(tmp_path)])
    assert refused.value.code == 2 and "holds a different config" in _one_line(capsys)
    assert not (tmp_path / "tinies").exists()
    assert held.exists()  # a folder that held something stays as it was


def test_a_refused_run_never_removes_the_folder_another_run_made_and_holds(tmp_path, monkeypatch):
    """Between this run's mkdir and its lock, another run may lock the new folder: the refused
    run must leave it to its holder (removing the empty folder would break the holder's writes)."""
    import fcntl

    folder, real_open, held = tmp_path / "tiny", os.open, []

    def open_after_another_run_locks(path, flags, *args):
        if Path(path) == folder and not held:  # the other run gets there first
            held.append(real_open(path, flags, *args))
            fcntl.flock(held[0], fcntl.LOCK_EX | fcntl.LOCK_NB)
        return real_open(path, flags, *args)

    monkeypatch.setattr(stops.os, "open", open_after_another_run_locks)
    try:
        with pytest.raises(StudyRefused, match="in use by another run"):
            with stops.locked([folder]):
                pass
        assert folder.is_dir()  # still there for the run that holds it
    finally:
        for fd in held:
            os.close(fd)
    monkeypatch.setattr(stops.os, "open", real_open)
    with stops.locked([tmp_path / "other"]):
        assert (tmp_path / "other").is_dir()
    assert not (tmp_path / "other").exists()  # made, locked and left empty by this call: removed
