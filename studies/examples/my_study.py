"""A study of your own, without editing `studies.presets`: ``python studies/examples/my_study.py``.

Linear Q-learning on two representations against seek-and-sense and reporting at once, on the
3x3 grid with the correct and a wrong sensor model, three seeds. It writes
``results/my_study/`` (config.json first, then one CSV per run, tests.csv, summary.csv, then the
figures in ``figures/``, unless ``--no-figures``) and resumes where it stopped if run again.
``--tiny`` runs a budget of seconds (the tests run it so, without figures). The same study as a
file: ``python -m studies run studies/examples/my_study.toml``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from studies import StudyConfig, run_study
from studies.summary import summarise

STUDY = StudyConfig(
    name="my_study", agents=("linear_q", "seek", "report_at_once"), representations=("ego_0", "ego_1"),
    grids=((3, 3),), scenarios=("corr_corr", "wrong_corr"), gammas=(1.0,), seeds=(0, 1, 2),
    learning_episodes=3_000, block_episodes=1_000, test_episodes=100, max_steps=1000,
)
TINY = dict(grids=((2, 2),), scenarios=("corr_corr",), seeds=(0, 1), learning_episodes=40, block_episodes=20,
            test_episodes=5, max_steps=40)
"""A budget of seconds, for the tests (the same factors, fewer of them)."""


def main(root: str | Path = "results", tiny: bool = False, backend: str = "serial", figures: bool = False) -> Path:
    """Run (or resume) the study, then with ``figures`` draw them (`studies.figures.draw_study`); return its folder."""
    config = STUDY.replace(**TINY) if tiny else STUDY
    folder = run_study(config, root=root, backend=backend, summarise=summarise)
    if figures:
        from studies.figures import draw_study

        draw_study(folder)
    print(f"{config.name}: {len(config.runs())} runs -> {folder}")
    return folder


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", default="results", help="results folder (default: %(default)s)")
    parser.add_argument("--tiny", action="store_true", help="a budget of seconds")
    parser.add_argument("--backend", default="local", help="serial, local or ray (default: %(default)s)")
    parser.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    args = parser.parse_args()
    main(args.root, args.tiny, args.backend, figures=not args.no_figures)
