"""Model numbers: sensor models (CPTs), the six scenarios, and the full parameter set.

Structure (grid shape, representation) lives in constructor arguments; the numbers of the model
live here, in frozen, validated dataclasses (SPEC.md sections 2, 3 and 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SENSORS = ("ion", "cond", "mems")
"""Sensor types in the order used by every array with a sensor axis."""

READINGS_PER_STEP = (5, 3, 1)
"""Readings per step of Ion and Cond in every cell, and of MEMS on a sense action."""

STRUCTURES = ("causal", "direct")


def _is_real(value: object) -> bool:
    """True for Python and NumPy real numbers (not bools)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _check_open_unit(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 < value < 1.0:
        raise ValueError(f"{name} must lie strictly inside (0, 1); got {value!r}")
    return value


@dataclass(frozen=True)
class SensorModel:
    """One DPN sensor model (or Mother Nature's): structure plus CPTs (thesis Tables 1-4, 7, 8).

    Attributes:
        structure: ``"causal"`` (``Gas -> X_s -> readings``, Fig. 20) or ``"direct"``
            (``Gas -> readings``, Fig. 26).
        latent: ``(P(X=T | Gas=T), P(X=T | Gas=F))`` for the causal structure (Table 1).
        ion: ``(P(S=T | X=T), P(S=T | X=F))`` for causal, ``(P(S=T | Gas=T), P(S=T | Gas=F))``
            for direct; likewise ``cond`` and ``mems``.
        name: a label carried into results.
    """

    structure: str = "causal"
    latent: tuple[float, float] = (0.8, 0.4)
    ion: tuple[float, float] = (0.6, 0.4)
    cond: tuple[float, float] = (0.75, 0.25)
    mems: tuple[float, float] = (0.9, 0.1)
    name: str = "custom"

    def __post_init__(self) -> None:
        if self.structure not in STRUCTURES:
            raise ValueError(
                f"structure {self.structure!r} is unknown; choose one of {', '.join(STRUCTURES)}"
            )
        for field_name in ("latent", *SENSORS):
            pair = getattr(self, field_name)
            if len(pair) != 2:
                raise ValueError(f"{field_name} must be a pair (given T, given F); got {pair!r}")
            checked = tuple(
                _check_open_unit(f"{field_name}[{i}]", v) for i, v in enumerate(pair)
            )
            object.__setattr__(self, field_name, checked)

    def reading_table(self) -> np.ndarray:
        """``P(S=T | parent)`` per sensor: float64 array (3, 2), parent order (T, F)."""
        return np.array([self.ion, self.cond, self.mems], dtype=np.float64)

    def marginalised(self, name: str | None = None) -> SensorModel:
        """The direct model with ``P(S=T | g) = sum_x P(x | g) P(S=T | x)`` (SPEC.md section 3)."""
        if self.structure != "causal":
            raise ValueError("only a causal sensor model can be marginalised")
        a1, a0 = self.latent

        def marginal(pair: tuple[float, float]) -> tuple[float, float]:
            t, f = pair
            return (a1 * t + (1 - a1) * f, a0 * t + (1 - a0) * f)

        return SensorModel(
            structure="direct",
            latent=self.latent,
            ion=marginal(self.ion),
            cond=marginal(self.cond),
            mems=marginal(self.mems),
            name=name or f"{self.name}_direct",
        )


def _scenarios() -> dict[str, SensorModel]:
    causal = {
        "corr": SensorModel(ion=(0.6, 0.4), cond=(0.75, 0.25), name="corr_corr"),
        "soft": SensorModel(ion=(0.51, 0.49), cond=(0.65, 0.35), name="corr_soft"),
        "hard": SensorModel(ion=(0.7, 0.3), cond=(0.85, 0.15), name="corr_hard"),
    }
    out = {f"corr_{k}": v for k, v in causal.items()}
    out.update({f"wrong_{k}": v.marginalised(f"wrong_{k}") for k, v in causal.items()})
    return out


SCENARIOS: dict[str, SensorModel] = _scenarios()
"""The six DPN sensor models of thesis Section 7.3 (SPEC.md section 3), by name."""

NATURE = SCENARIOS["corr_corr"]
"""Mother Nature's model (thesis Tables 1-4): the true generative model in every scenario."""


def resolve_scenario(scenario: str | SensorModel) -> SensorModel:
    """Return the sensor model named by ``scenario`` (or ``scenario`` itself if it is one)."""
    if isinstance(scenario, SensorModel):
        return scenario
    if scenario not in SCENARIOS:
        raise ValueError(
            f"scenario {scenario!r} is unknown; choose one of {', '.join(SCENARIOS)} "
            "or pass a leak_env.SensorModel"
        )
    return SCENARIOS[scenario]


LATENT_READINGS = ("episode", "step")
"""The two readings of Mother Nature's latents: A (once per episode) and B (every step)."""


@dataclass(frozen=True)
class ModelParams:
    """Every number of the model (SPEC.md sections 2-5), validated.

    Attributes:
        dpn: the helicopter's DPN sensor model (the scenario).
        nature: Mother Nature's model; must be causal (readings share a latent per cell).
        p: ``P(Gas | leak here)``, in (0, 1].
        rho: contamination smoothing factor of eq. 42, in [0, 1].
        max_steps: actions after which an episode without a report aborts.
        step_reward: reward of a move or sense action.
        wrong_report_reward: reward of reporting a cell that is not the leak.
        correct_report_reward: reward of reporting the leak.
        abort_reward: extra reward on the step that hits ``max_steps``.
        latents: when Mother Nature draws the sensor latents (SPEC.md section 2):
            ``"episode"`` (reading A, the default) once per episode, or ``"step"`` (reading B)
            afresh every non-report step, shared by that step's readings of a sensor in a cell.
            The DPN is the exact posterior of the reading's network in both.
    """

    dpn: SensorModel = field(default_factory=lambda: SCENARIOS["corr_corr"])
    nature: SensorModel = field(default_factory=lambda: NATURE)
    p: float = 1.0
    rho: float = 0.2
    max_steps: int = 1000
    step_reward: float = -1.0
    wrong_report_reward: float = -1000.0
    correct_report_reward: float = 0.0
    abort_reward: float = -2000.0
    latents: str = "episode"

    def __post_init__(self) -> None:
        if self.latents not in LATENT_READINGS:
            raise ValueError(f"latents must be one of {list(LATENT_READINGS)}; got {self.latents!r}")
        if not isinstance(self.dpn, SensorModel) or not isinstance(self.nature, SensorModel):
            raise ValueError("dpn and nature must be leak_env.SensorModel instances")
        if self.nature.structure != "causal":
            raise ValueError("nature must be a causal SensorModel (SPEC.md section 2)")
        if not (_is_real(self.p) and 0.0 < self.p <= 1.0):
            raise ValueError(f"p must be a number in (0, 1]; got {self.p!r}")
        if not (_is_real(self.rho) and 0.0 <= self.rho <= 1.0):
            raise ValueError(f"rho must be a number in [0, 1]; got {self.rho!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)):
            raise ValueError(f"max_steps must be an integer >= 1; got {self.max_steps!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1; got {self.max_steps!r}")
        for name in ("step_reward", "wrong_report_reward", "correct_report_reward", "abort_reward"):
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number; got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "p", float(self.p))
        object.__setattr__(self, "rho", float(self.rho))
        object.__setattr__(self, "max_steps", int(self.max_steps))
