"""`python -m studies evaluate`'s refusals name what is missing and how to get it."""

from __future__ import annotations

import pytest

from studies.config import StudyConfig
from studies.evaluate import kept_run, load_predictor
from studies.harness import prepare


def test_a_folder_of_a_keep_models_study_without_its_models_says_they_are_not_committed(tmp_path):
    """A committed folder (config.json says keep_models, models/ is git-ignored) said "the study kept no models"."""
    config = StudyConfig(name="kept", agents=("linear_q",), grids=((2, 2),), keep_models=True)
    folder = prepare(config, tmp_path)
    spec = kept_run(folder, "linear_q", 2, 2, "corr_corr", 0)
    with pytest.raises(ValueError) as refused:
        load_predictor(folder, spec, 0)
    message = str(refused.value)
    assert "kept no models" not in message
    assert "not committed" in message and f"python -m studies run {folder / 'config.json'}" in message
    bare = prepare(config.replace(name="bare", keep_models=False), tmp_path)
    with pytest.raises(ValueError, match="the study kept no models"):
        load_predictor(bare, kept_run(bare, "linear_q", 2, 2, "corr_corr", 0), 0)
