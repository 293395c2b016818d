"""Command line: ``python -m studies run <preset> [--set field=value ...]``.

``python -m studies list`` lists the presets; ``python -m studies figures <folder>`` redraws
the figures of a finished study from its CSVs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

from studies.harness import BACKENDS, run_studies
from studies.presets import COMBINED, PRESETS, preset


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
    parser = argparse.ArgumentParser(prog="python -m studies", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run (or resume) a preset or a study file")
    run.add_argument("preset", metavar="PRESET_OR_FILE",
                     help=f"a preset ({', '.join(PRESETS)}) or a .toml / .json study file")
    run.add_argument("--set", dest="overrides", type=_override, action="append", default=[],
                     metavar="FIELD=VALUE", help="override a config field (JSON value), e.g. seeds=[0,1]")
    run.add_argument("--name", help="study folder name (one-part presets only)")
    run.add_argument("--root", default="results", help="results folder")
    run.add_argument("--backend", default="local", choices=BACKENDS)
    run.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    run.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    run.add_argument("--no-figures", action="store_true", help="skip drawing figures")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--allow-mixed", action="store_true",
                     help="resume even if finished runs came from other code (meta.json lists each run's)")
    sub.add_parser("list", help="list the presets")
    fig = sub.add_parser("figures", help="draw the figures of a finished study folder")
    fig.add_argument("folder")
    args = parser.parse_args(argv)

    if args.command == "list":
        for name, parts in PRESETS.items():
            print(f"{name}: {', '.join(p.name for p in parts)}")
        return 0
    if args.command == "figures":
        from studies.figures import draw_study

        for path in draw_study(Path(args.folder)):
            print(path)
        return 0
    from studies.harness import StudyRefused

    try:
        parts = _parts(args.preset, preset)
        if args.name and len(parts) > 1:
            raise ValueError("--name applies to one-part studies only")
        changes = dict(args.overrides)
        if args.name:
            changes["name"] = args.name
        parts = [p.replace(**changes) if changes else p for p in parts]
    except (ValueError, TypeError) as err:
        _refuse(str(err))
    from studies.summary import summarise

    start = time.perf_counter()
    try:
        folders = run_studies(parts, args.root, args.backend, args.workers, args.address, args.quiet, summarise,
                              args.allow_mixed)
    except StudyRefused as err:
        _refuse(str(err))
    except KeyboardInterrupt:
        print(f"{args.preset}: stopped; every finished run is kept under {args.root}, and the same command "
              "resumes the rest", file=sys.stderr)
        return 130
    for part, folder in zip(parts, folders, strict=True):
        if not args.no_figures:
            from studies.figures import draw_study

            draw_study(folder)
        print(f"{part.name}: done -> {folder}", file=sys.stderr)
    print(f"{args.preset}: {len(parts)} part(s) in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    if args.preset in COMBINED:
        from studies.summary import combine

        combine(folders, Path(args.root) / args.preset)
        if not args.no_figures:
            from studies.figures import draw_combined

            draw_combined(Path(args.root) / args.preset)
        print(f"{args.preset}: ranking across its parts -> {Path(args.root) / args.preset}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
