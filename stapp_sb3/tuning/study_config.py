"""The fixed parts of a study (budget, evaluation set, sampler, pruner, search dimensions) as one schema.

``StudyConfig()`` equals ``tuning/default.yaml``; ``stapp tune --study-config FILE`` reads others, with safe YAML
loading and the same checks as a train config (unknown key, wrong type: ValueError naming the file and key).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stapp_sb3.config import config_from_dict, load_yaml, option
from stapp_sb3.training.config import ALGORITHMS, TrainConfig
from stapp_sb3.tuning.search_spaces import check_search_names

OBJECTIVES = ("tcr", "multi")
# Set by the study for every trial, so a ``train`` section may not hold them.
TRIAL_FIELDS = ("algo", "total_timesteps", "eval_freq", "log_dir")
DEFAULT_TRAIN_VALUES: dict[str, Any] = {
    "n_uavs": 3,
    "n_envs": 8,
    "learning_starts": 2400,
    "eval_episodes": 50,
    "eval_seed": 20191115,
    "checkpoint_freq": 0,
    "save_replay_buffer": False,
    "progress_bar": False,
    "verbose": 0,
}


@dataclass
class StudyConfig:
    """What every trial of a study shares. ``budget`` counts VecEnv rows like ``total_timesteps``."""

    algo: str = option("matd3", "algorithm whose parameters are tuned", ALGORITHMS)
    objective: str = option(
        "tcr", "maximize TCR (tcr), or TCR and -(CPBAA + CPBAT) on a Pareto front (multi)", OBJECTIVES
    )
    budget: int = option(1_500_000, "training timesteps of one trial")
    n_evaluations: int = option(4, "evaluations per trial (eval_freq = budget // n_evaluations); the last is the value")
    search: list[str] | None = option(None, "dimensions to sample (None: the algorithm's whole search space)")
    sampler: str = option("auto", "auto: TPE for tcr, NSGA-II for multi", ("auto", "tpe", "random", "nsga2"))
    n_startup_trials: int = option(10, "random trials before TPE models, and trials before the median pruner prunes")
    pruner: str = option("median", "pruner of single-objective studies", ("median", "halving", "none"))
    n_warmup_evaluations: int = option(1, "evaluations of a trial before the median pruner may stop it")
    population_size: int = option(20, "NSGA-II population")
    seed: int = option(0, "sampler seed (worker k of a run uses seed + k + trials already in the study)")
    max_retry: int = option(2, "reruns of a trial whose worker died")
    heartbeat_interval: int = option(60, "seconds between heartbeats of a running trial (RDB storage)")
    grace_period: int = option(180, "seconds without heartbeat after which an RDB trial counts as dead")
    train: dict[str, Any] = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_TRAIN_VALUES),
        metadata={"help": "TrainConfig values of every trial (sampled parameters override them)", "choices": None},
    )

    def validate(self) -> None:
        check_search_names(self.algo, self.search)
        for name in ("budget", "n_evaluations", "population_size", "heartbeat_interval"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("n_startup_trials", "n_warmup_evaluations", "max_retry"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        if self.grace_period <= self.heartbeat_interval:
            raise ValueError(
                f"grace_period: expected more than heartbeat_interval ({self.heartbeat_interval} s), "
                f"got {self.grace_period}"
            )
        if self.budget // self.n_evaluations < 1:
            raise ValueError(f"n_evaluations: {self.n_evaluations} evaluations do not fit a budget of {self.budget}")
        if not isinstance(self.train, dict):
            raise ValueError(f"train: expected a mapping of TrainConfig keys, got {self.train!r}")
        fixed = sorted(set(self.train) & set(TRIAL_FIELDS))
        if fixed:
            raise ValueError(f"train.{fixed[0]}: set by the study (algo, budget, n_evaluations, --log-dir)")
        self.trial_config({}, "logs")

    def trial_config(self, params: dict[str, Any], log_dir: str) -> TrainConfig:
        """The TrainConfig of one trial: the ``train`` section, then the sampled ``params``, then the budget."""
        values = dict(self.train)
        values.update(params)
        values.update(
            algo=self.algo, total_timesteps=self.budget, eval_freq=self.budget // self.n_evaluations, log_dir=log_dir
        )
        return config_from_dict(TrainConfig, values, "train")

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def study_config_from_dict(values: dict[str, Any], source: str = "study config") -> StudyConfig:
    return config_from_dict(StudyConfig, dict(values), source)


def load_study_config(path: str | Path, overrides: dict[str, Any] | None = None) -> StudyConfig:
    """``path`` (YAML) with ``overrides`` (flags given on the command line) on top."""
    values = load_yaml(path)
    values.update(overrides or {})
    return study_config_from_dict(values, str(path))
