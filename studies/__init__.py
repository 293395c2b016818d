"""studies: comparable studies across grids, sensor models, representations and agents.

``python -m studies run <preset>`` runs a preset (see `studies.presets`) into
``results/<study>/``; ``python -m studies run my_study.toml`` (or ``.json``) runs a study of your
own. From Python::

    from studies import StudyConfig, run_study

    folder = run_study(StudyConfig(name="mine", agents=("linear_q", "seek")), root="results")

`studies.harness` runs jobs resumably on a local process pool or Ray, `studies.summary`
computes the statistics and `studies.figures` draws every figure; ``studies/examples/`` holds
a worked script.
"""

from __future__ import annotations

from typing import Any

__all__ = ["StudyConfig", "run_study"]


def __getattr__(name: str) -> Any:
    # Imported on first use: `python -m studies list` answers without loading the model.
    if name == "StudyConfig":
        from studies.config import StudyConfig

        return StudyConfig
    if name == "run_study":
        from studies.harness import run_study

        return run_study
    raise AttributeError(f"module 'studies' has no attribute {name!r}")
