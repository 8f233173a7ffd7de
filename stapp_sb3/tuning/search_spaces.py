"""Search spaces: one ``sample_<algo>_params(trial)`` per algorithm, sampling in search units and returning
``TrainConfig`` field values.

Learning rates are sampled on a log scale; SB3's TD3/DDPG have one optimizer learning rate, MADDPG/MATD3 one for
the actors and one for the critics. ``names`` restricts a study to some dimensions (the others keep the values of
the study's ``train`` section).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import optuna


@dataclass(frozen=True)
class FloatRange:
    low: float
    high: float
    log: bool = False


@dataclass(frozen=True)
class Choice:
    values: tuple[Any, ...]


Dimension = FloatRange | Choice

COMMON_SPACE: dict[str, Dimension] = {
    "sigma": FloatRange(0.0, 0.3),
    "learning_rate": FloatRange(1e-4, 1e-2, log=True),
    "gamma": Choice((0.9, 0.95, 0.98, 0.99)),
    "tau": Choice((0.005, 0.01, 0.02, 0.05)),
    "batch_size": Choice((64, 128, 256, 512)),
    "exploration_noise": FloatRange(0.05, 0.5),
}
MULTI_AGENT_SPACE: dict[str, Dimension] = {
    **COMMON_SPACE,
    "critic_learning_rate": FloatRange(1e-4, 1e-2, log=True),
}
SEARCH_SPACES: dict[str, dict[str, Dimension]] = {
    "td3": COMMON_SPACE,
    "ddpg": COMMON_SPACE,
    "maddpg": MULTI_AGENT_SPACE,
    "matd3": MULTI_AGENT_SPACE,
}


def check_search_names(algo: str, names: Sequence[str] | None) -> None:
    """ValueError naming an algorithm without a search space or a dimension it does not have."""
    if algo not in SEARCH_SPACES:
        raise ValueError(f"algo: no search space for {algo!r} (known: {', '.join(SEARCH_SPACES)})")
    unknown = sorted(set(names or ()) - set(SEARCH_SPACES[algo]))
    if unknown:
        raise ValueError(f"search: {algo} has no dimension {unknown[0]!r} (known: {', '.join(SEARCH_SPACES[algo])})")


def sample_space(trial: optuna.Trial, space: dict[str, Dimension], names: Sequence[str] | None) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for name, dimension in space.items():
        if names is not None and name not in names:
            continue
        if isinstance(dimension, FloatRange):
            params[name] = trial.suggest_float(name, dimension.low, dimension.high, log=dimension.log)
        else:
            params[name] = trial.suggest_categorical(name, dimension.values)
    return params


def sample_td3_params(trial: optuna.Trial, names: Sequence[str] | None = None) -> dict[str, Any]:
    return sample_space(trial, SEARCH_SPACES["td3"], names)


def sample_ddpg_params(trial: optuna.Trial, names: Sequence[str] | None = None) -> dict[str, Any]:
    return sample_space(trial, SEARCH_SPACES["ddpg"], names)


def sample_maddpg_params(trial: optuna.Trial, names: Sequence[str] | None = None) -> dict[str, Any]:
    return sample_space(trial, SEARCH_SPACES["maddpg"], names)


def sample_matd3_params(trial: optuna.Trial, names: Sequence[str] | None = None) -> dict[str, Any]:
    return sample_space(trial, SEARCH_SPACES["matd3"], names)


PARAM_SAMPLERS: dict[str, Callable[[optuna.Trial, Sequence[str] | None], dict[str, Any]]] = {
    "td3": sample_td3_params,
    "ddpg": sample_ddpg_params,
    "maddpg": sample_maddpg_params,
    "matd3": sample_matd3_params,
}
