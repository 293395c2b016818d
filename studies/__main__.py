"""Command line: ``python -m studies run <preset> [--set field=value ...]``.

``python -m studies list`` lists the presets; ``python -m studies figures <folder>`` redraws
the figures of a finished study from its CSVs; ``python -m studies summarise <folder>`` rewrites
its summaries (from ``tests.csv``, or from ``curves.csv`` where that is not committed);
``python -m studies animate <folder> --seed N`` writes a GIF of run N's recorded episode;
``python -m studies evaluate <folder> --agent A --grid RxC --seed N`` tests a kept model again.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn


def _override(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--set wants field=value; got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


def _parts(name: str, preset: Any) -> list[Any]:
    """A preset's parts, or a study file's (a name ending in .toml or .json)."""
    if name.endswith((".toml", ".json")):
        from studies.config import configs_from_file

        return configs_from_file(name)
    return preset(name)


def _refuse(message: str) -> NoReturn:
    """A one-line error (no usage text: the message says what to change), exit status 2."""
    print(f"python -m studies run: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run it."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["list"]:  # answered without importing the model (numba and SciPy take seconds)
        from studies.catalogue import lines

        print("\n".join(lines()))
        return 0
    from leak_env.cli_help import HelpFormatter as _HelpFormatter
    from studies.config import StudyConfig
    from studies.harness import BACKENDS, Combined, run_studies
    from studies.presets import ASSEMBLED, COMBINED, PRESETS, assembled_parts, assembled_renames, preset

    parser = argparse.ArgumentParser(prog="python -m studies", description=__doc__, formatter_class=_HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run (or resume) a preset or a study file", formatter_class=_HelpFormatter)
    run.add_argument("preset", metavar="PRESET_OR_FILE",
                     help=f"a preset ({', '.join(PRESETS)}) or a .toml / .json study file")
    field_names = ", ".join(f.name for f in fields(StudyConfig))
    run.add_argument("--set", dest="overrides", type=_override, action="append", default=[],
                     metavar="FIELD=VALUE", help="override a config field (JSON value), e.g. seeds=[0,1]; the "
                     f"fields, each documented in studies/config.py (StudyConfig): {field_names}")
    run.add_argument("--name", help="study folder name (one-part presets only)")
    run.add_argument("--part", dest="only", action="append", default=[], metavar="PART",
                     help="run only this part of the preset (repeatable), e.g. to split a preset over sittings; "
                     "a combined preset's ranking is then left to `summarise`")
    run.add_argument("--root", default="results", help="results folder")
    run.add_argument("--backend", default="local", choices=BACKENDS, help="where the jobs run")
    run.add_argument("--workers", type=int, default=None, help="local processes (None: one per core)")
    run.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    run.add_argument("--no-figures", action="store_true", help="skip drawing figures")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--allow-mixed", action="store_true",
                     help="resume even if finished runs came from other code (meta.json lists each run's)")
    sub.add_parser("list", help="list the presets: purpose, budget, expected wall time")
    fig = sub.add_parser("figures", help="draw the figures of a finished study folder", formatter_class=_HelpFormatter)
    fig.add_argument("folder")
    summ = sub.add_parser("summarise", formatter_class=_HelpFormatter,
                          help="rewrite summary.csv, paired.csv, aggregate.csv of study folders")
    summ.add_argument("folders", nargs="+", help="study folders; a combined preset's folder (e.g. results/compare) "
                      "is combined from its parts beside it, an assembled ranking's (results/compare_full_parts: "
                      "compare_full from the presets that ran it) from those presets' parts")
    summ.add_argument("--replay", action="store_true",
                      help="a folder without tests.csv: rewrite only summary.csv's intervals over episodes, its "
                      "deterministic reference policies re-played on the study's bank (minutes)")
    anim = sub.add_parser("animate", help="GIF of one recorded test episode of a study's best learner",
                          formatter_class=_HelpFormatter)
    anim.add_argument("folder")
    anim.add_argument("--seed", type=int, default=0, help="run seed of the recorded episode (a folder without "
                      "episode.csv: index of seek-and-sense's test-bank episode)")
    anim.add_argument("--out", default=None, help="GIF path (default: <folder>/figures/episode_seed<N>.gif)")
    anim.add_argument("--fps", type=int, default=4, help="frames (steps) per second")
    ev = sub.add_parser("evaluate", help="test a kept model (a study run with keep_models) on the study's bank",
                        formatter_class=_HelpFormatter)
    ev.add_argument("folder")
    ev.add_argument("--agent", required=True, help="a learner of the study, e.g. dqn")
    ev.add_argument("--grid", required=True, help="ROWSxCOLS, e.g. 5x5")
    ev.add_argument("--scenario", default="corr_corr", help="sensor model")
    ev.add_argument("--seed", type=int, default=0, help="run seed")
    ev.add_argument("--representation", default=None, help="where the study ran the agent on several")
    ev.add_argument("--gamma", type=float, default=None, help="where the study ran several")
    ev.add_argument("--episodes", type=int, default=None, help="the first N episodes of the bank (default: all)")
    ev.add_argument("--render", choices=("ansi", "rgb_array"), default=None,
                    help="also show the bank's first episode: text frames, or a GIF (rgb_array)")
    ev.add_argument("--out", default=None, help="GIF path of --render rgb_array (default: <folder>/figures/"
                    "evaluate_<agent>_seed<N>.gif)")
    rep = sub.add_parser("report", help="write results/README.md's generated tables from the committed CSVs",
                         formatter_class=_HelpFormatter)
    rep.add_argument("--check", action="store_true",
                     help="write nothing; exit 1 if the committed file differs from what it would write (CI)")
    args = parser.parse_args(argv)

    if args.command == "report":
        from studies.report import report_all

        try:
            changed = report_all(check=args.check)
        except (OSError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        for readme, names in changed.items():
            if args.check and names:
                print(f"{readme}: the tables {', '.join(names)} differ from what the code writes; run python -m "
                      "studies report", file=sys.stderr)
            else:
                print(f"{readme}: " + (f"wrote {', '.join(names)}" if names else "every generated table as the "
                                        "code writes it"))
        return 1 if args.check and any(changed.values()) else 0
    if args.command == "list":
        from studies.catalogue import lines

        print("\n".join(lines()))
        return 0
    if args.command == "figures":
        from studies.figures import draw_combined, draw_study

        folder = Path(args.folder)
        for path in (draw_combined(folder) if folder.name in (*COMBINED, *ASSEMBLED) else draw_study(folder)):
            print(path)
        return 0
    if args.command == "summarise":
        from studies.summary import combine, replay_summary, resummarise, summarise

        for folder in map(Path, args.folders):
            if folder.name in COMBINED:
                combine([folder.parent / p.name for p in preset(folder.name)], folder)
            elif folder.name in ASSEMBLED:
                combine([folder.parent / name for name in assembled_parts(folder.name)], folder, committed=True,
                        renames=assembled_renames(folder.name))
            elif (folder / "tests.csv").exists():
                summarise(folder)
            elif args.replay:
                print(f"{folder}: no tests.csv; the reference policies re-played for summary.csv's intervals over "
                      "episodes, every other number kept", file=sys.stderr)
                replay_summary(folder)
            else:
                print(f"{folder}: no tests.csv; summary.csv and aggregate.csv from curves.csv, paired.csv kept",
                      file=sys.stderr)
                resummarise(folder)
        return 0
    if args.command == "animate":
        from studies.figures import animate_study

        try:
            path, frames = animate_study(Path(args.folder), args.seed, args.out, args.fps)
        except ValueError as err:
            parser.error(str(err))
        print(f"{path} ({frames} frames)")
        return 0
    if args.command == "evaluate":
        return _evaluate(args, parser)
    from studies.stops import StudyInterrupted, StudyRefused, StudyStopped, WorkerDied

    try:
        parts = _parts(args.preset, preset)
        names = [p.name for p in parts]
        for name in args.only:
            if name not in names:
                raise ValueError(f"--part {name!r} is not a part of {args.preset}; choose from {', '.join(names)}")
        parts = [p for p in parts if not args.only or p.name in args.only]
        if args.name and len(names) > 1:
            raise ValueError("--name applies to one-part studies only")
        changes = dict(args.overrides)
        if args.name:
            changes["name"] = args.name
        parts = [p.replace(**changes) if changes else p for p in parts]
    except (ValueError, TypeError) as err:
        _refuse(str(err))
    from studies.summary import combine, summarise

    draw = draw_combined = None
    if not args.no_figures:  # drawn by the harness, each study folder still locked
        from studies.figures import draw_combined, draw_study

        draw = draw_study
    # A combined preset's ranking is written by the harness too, under its folder's lock and its parts'.
    every = {p.name for p in parts} == set(names)  # --part may name a subset
    ranking = Combined(args.preset, combine, draw_combined) if args.preset in COMBINED and every else None
    start = time.perf_counter()
    try:
        folders = run_studies(parts, args.root, args.backend, args.workers, args.address, args.quiet, summarise,
                              args.allow_mixed, draw, ranking)
    except StudyRefused as err:
        _refuse(str(err))
    except (StudyStopped, WorkerDied) as err:  # the finished runs are kept; the message says what to change
        print(f"python -m studies run: error: {err}", file=sys.stderr)
        return 1
    except StudyInterrupted as err:
        print(f"python -m studies run: {err}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:  # before the study folders were locked
        print(f"{args.preset}: stopped; every finished run is kept under {args.root}, and the same command "
              "resumes the rest", file=sys.stderr)
        return 130
    for part, folder in zip(parts, folders, strict=True):
        print(f"{part.name}: done -> {folder}", file=sys.stderr)
    print(f"{args.preset}: {len(parts)} part(s) in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    if ranking is not None:
        print(f"{args.preset}: ranking across its parts -> {Path(args.root) / args.preset}", file=sys.stderr)
    return 0


def _evaluate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``python -m studies evaluate``: a kept model's row on the study's bank (and one episode shown)."""
    from studies.evaluate import bank, evaluate_kept, kept_run, load_predictor, summary_line

    folder = Path(args.folder)
    rows_cols = args.grid.lower().split("x")
    if len(rows_cols) != 2 or not all(v.isdigit() for v in rows_cols):
        parser.error(f"--grid wants ROWSxCOLS, e.g. 5x5; got {args.grid!r}")
    if not (folder / "config.json").exists():
        parser.error(f"{folder} is not a study folder (no config.json)")
    try:
        spec = kept_run(folder, args.agent, int(rows_cols[0]), int(rows_cols[1]), args.scenario, args.seed,
                        args.representation, args.gamma)
        tests = evaluate_kept(folder, spec, args.seed, args.episodes)
    except ValueError as err:
        parser.error(str(err))
    print(summary_line(spec, args.seed, tests))
    if args.render is not None:
        from leak_env.evaluation import episode_trace

        seed = bank(spec)[0]
        trace = episode_trace(load_predictor(folder, spec, args.seed), spec.env_kwargs, seed)
        actions = [int(a) for a in trace["actions"].split()]
        if args.render == "ansi":
            from leak_env import LeakDetectionEnv

            env = LeakDetectionEnv(**spec.env_kwargs, render_mode="ansi")
            env.reset(seed=seed)
            print(env.render())
            for action in actions:
                env.step(action)
                print(env.render())
        else:
            from studies.figures import animate_episode, replay

            out = Path(args.out) if args.out else folder / "figures" / f"evaluate_{args.agent}_seed{args.seed}.gif"
            out.parent.mkdir(parents=True, exist_ok=True)
            frames = animate_episode(replay(spec.env_kwargs, seed, actions), out,
                                     f"{args.agent} run {args.seed}, test episode {seed}")
            print(f"{out} ({frames} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
