"""Building reference policies by name, and the statistics of their evaluation rows.

Rows are `leak_env.evaluation.evaluate`'s; summaries hold numbers (``mean, ci_low, ci_high``).
Every interval is a 95% percentile bootstrap over the bank's episodes; comparisons are paired
on the bank (the same seeds give the same worlds and fixed-sensor readings).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reference import (
    CentreConfig,
    CentreThenSense,
    RandomPolicy,
    ReferencePolicy,
    ReportAtOnce,
    SeekAndSense,
    SeekConfig,
    WaitConfig,
    WaitThenReport,
)
from baselines.reference_infotaxis import Infotaxis, InfotaxisConfig
from leak_env.env import LeakDetectionEnv
from leak_env.evaluation import bootstrap_ci
from leak_env.model import ModelParams

POLICY_NAMES = ("random", "report_at_once", "wait", "seek", "centre", "infotaxis")
"""Names `make_policy` knows, in the order tables list them."""

_CONFIGS: dict[str, tuple[type[ReferencePolicy], type | None]] = {
    "random": (RandomPolicy, None),
    "report_at_once": (ReportAtOnce, None),
    "wait": (WaitThenReport, WaitConfig),
    "seek": (SeekAndSense, SeekConfig),
    "centre": (CentreThenSense, CentreConfig),
    "infotaxis": (Infotaxis, InfotaxisConfig),
}


TUNED_REFERENCES = Path(__file__).resolve().parent / "configs" / "references"
"""Where the reference policies' per-setting tuned configs live (`tuned_reference_file`)."""
TUNABLE = ("wait", "seek", "centre", "infotaxis")
"""The reference policies with parameters, each tuned per grid, scenario and reading."""


def tuned_reference_file(policy: str, rows: int, cols: int, scenario: str, latents: str) -> Path:
    """The tuned config of a reference policy on one setting: ``<policy>_<R>x<C>_<scenario>_<latents>.json``."""
    return TUNED_REFERENCES / f"{policy}_{rows}x{cols}_{scenario}_{latents}.json"


def tuned_reference_options(policy: str, rows: int, cols: int, scenario: str, latents: str) -> dict[str, Any]:
    """The config fields `python -m baselines.reference_eval tune-files` chose for one setting.

    A missing file is a ValueError naming it and the command that writes it; a file tuned on
    another setting or policy (its ``"setting"``) is a ValueError too.
    """
    if policy not in TUNABLE:
        raise ValueError(f"policy {policy!r} has no tuned configs; the tunable ones are {', '.join(TUNABLE)}")
    path = tuned_reference_file(policy, rows, cols, scenario, latents)
    if not path.is_file():
        raise ValueError(
            f"tuned reference {path} does not exist; write it with python -m baselines.reference_eval tune-files "
            f"--policies {policy} --shapes {rows}x{cols} --scenarios {scenario} --latents {latents}")
    record = json.loads(path.read_text())
    wanted = {"policy": policy, "rows": rows, "cols": cols, "scenario": scenario, "latents": latents}
    tuned_on = {**record.get("setting", {}), "policy": record.get("policy")}
    wrong = {k: tuned_on.get(k) for k in wanted if tuned_on.get(k) != wanted[k]}
    if wrong:
        raise ValueError(f"tuned reference {path} was tuned on {wrong}, not {({k: wanted[k] for k in wrong})}")
    config = dict(record["config"])
    make_policy(policy, rows, cols, None, **config)  # a field the policy lacks, or a bad value, names itself
    return config


def env_params(env_kwargs: Mapping[str, Any]) -> ModelParams:
    """The validated `ModelParams` of a `LeakDetectionEnv`'s keyword arguments."""
    return LeakDetectionEnv(**{**env_kwargs, "representation": "belief_state"}).params


def make_policy(
    name: str, rows: int, cols: int, params: ModelParams | None = None, **overrides: Any
) -> ReferencePolicy:
    """Build the reference policy ``name`` with its (tuned) default config and ``overrides``.

    ``random`` takes ``seed``; the others take the fields of their config dataclass.
    """
    if name not in _CONFIGS:
        raise ValueError(f"policy {name!r} is unknown; choose one of {', '.join(POLICY_NAMES)}")
    cls, config_cls = _CONFIGS[name]
    if config_cls is None:
        return cls(rows, cols, params, **overrides)
    return cls(rows, cols, params, config=replace(config_cls(), **overrides))


def policy_config(policy: ReferencePolicy) -> dict[str, Any]:
    """The JSON-ready parameters of a policy (its config fields; ``seed`` is not recoverable)."""
    config = getattr(policy, "config", None)
    return {} if config is None else dict(vars(config))


def summarise(rows: Sequence[Mapping[str, Any]], rng: np.random.Generator) -> dict[str, float]:
    """Mean return, expected return and correct-report rate with bootstrap intervals; outcome and action rates."""
    ret = np.array([r["return"] for r in rows], dtype=np.float64)
    expected = np.array([r["expected_return"] for r in rows], dtype=np.float64)
    correct = np.array([r["outcome"] == "correct" for r in rows], dtype=np.float64)
    ret_low, ret_high = bootstrap_ci(ret, rng)
    cor_low, cor_high = bootstrap_ci(correct, rng)
    exp_low, exp_high = bootstrap_ci(expected, rng)  # drawn last: the other intervals keep their draws
    return {
        "episodes": len(rows),
        "mean_return": float(ret.mean()), "return_ci_low": ret_low, "return_ci_high": ret_high,
        "mean_expected_return": float(expected.mean()), "expected_return_ci_low": exp_low,
        "expected_return_ci_high": exp_high,
        "correct": float(correct.mean()), "correct_ci_low": cor_low, "correct_ci_high": cor_high,
        "abort": float(np.mean([r["outcome"] == "abort" for r in rows])),
        "length": float(np.mean([r["length"] for r in rows])),
        "sense": float(np.mean([r["sense"] for r in rows])),
        "move": float(np.mean([r["move"] for r in rows])),
    }


def paired_difference(
    a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]], rng: np.random.Generator, key: str = "return",
) -> dict[str, float]:
    """Mean of ``a[key] - b[key]`` (the return by default) per bank episode with its paired bootstrap interval.

    Also the one-sided paired t-test p-value of "a's mean return exceeds b's".
    """
    from scipy.stats import ttest_rel

    if [r["episode_seed"] for r in a] != [r["episode_seed"] for r in b]:
        raise ValueError("paired comparisons need rows of the same bank, in the same order")
    ra = np.array([r[key] for r in a], dtype=np.float64)
    rb = np.array([r[key] for r in b], dtype=np.float64)
    low, high = bootstrap_ci(ra - rb, rng)
    # Identical returns are no evidence either way (and make the t statistic undefined).
    p = 1.0 if np.all(ra == rb) else float(ttest_rel(ra, rb, alternative="greater").pvalue)
    return {"difference": float((ra - rb).mean()), "ci_low": low, "ci_high": high, "p_greater": p}
