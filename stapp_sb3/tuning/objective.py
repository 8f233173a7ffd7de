"""The objective of a trial: train the sampled parameters for the study's budget and return the final evaluation.

Single objective: TCR of the last evaluation on the fixed evaluation set, with every evaluation reported to the
pruner (``trial.report`` / ``trial.should_prune``). ``multi``: (TCR, CPBAA + CPBAT), maximized and minimized; Optuna
cannot prune multi-objective trials (``trial.report`` is single-objective only), so they always run the full
budget. A run whose metrics or network weights stop being finite (or that raises once they have) is a pruned trial.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import optuna
import torch
from stable_baselines3.common.callbacks import BaseCallback

from stapp_sb3.training.run import train
from stapp_sb3.tuning.search_spaces import PARAM_SAMPLERS
from stapp_sb3.tuning.storage import worker_identity
from stapp_sb3.tuning.study_config import StudyConfig

REPORTED_METRICS = ("tcr", "cpbaa", "cpbat", "mean_reward", "mean_steps")


def trial_run_dir(log_dir: str | Path, study_name: str, number: int) -> Path:
    return Path(log_dir) / "optuna" / study_name / f"trial_{number:04d}"


class EvaluationReporter:
    """``on_evaluation`` hook of one trial: stops training on non-finite metrics, or when the pruner says so."""

    def __init__(self, trial: optuna.Trial, prune: bool) -> None:
        self.trial = trial
        self.prune = prune
        self.evaluations = 0
        self.stop_reason: str | None = None

    def __call__(self, metrics: dict[str, float]) -> bool:
        self.evaluations += 1
        broken = [name for name, value in metrics.items() if not math.isfinite(value)]
        if broken:
            self.stop_reason = f"diverged: {broken[0]} is {metrics[broken[0]]} at evaluation {self.evaluations}"
            return False
        if self.prune:
            self.trial.report(metrics["tcr"], step=self.evaluations)
            if self.trial.should_prune():
                self.stop_reason = f"pruned at evaluation {self.evaluations} (TCR {metrics['tcr']:.3f})"
                return False
        return True


class DivergenceCallback(BaseCallback):
    """Stops training once a policy weight is NaN or infinite (checked every ``check_every`` vector steps)."""

    def __init__(self, check_every: int = 500) -> None:
        super().__init__()
        self.check_every = check_every
        self.diverged = False

    def weights_finite(self) -> bool:
        """Whether every policy weight is finite (True before a model is attached)."""
        if getattr(self, "model", None) is None:
            return True
        return all(bool(torch.isfinite(parameter).all()) for parameter in self.model.policy.parameters())

    def _on_step(self) -> bool:
        if self.n_calls % self.check_every == 0 and not self.weights_finite():
            self.diverged = True
        return not self.diverged


class TrialObjective:
    """``objective(trial)`` for ``study.optimize``; trial run folders go to ``<log_dir>/optuna/<study>/``."""

    def __init__(self, study_config: StudyConfig, study_name: str, log_dir: str | Path) -> None:
        self.study_config = study_config
        self.study_name = study_name
        self.log_dir = Path(log_dir)

    def __call__(self, trial: optuna.Trial) -> float | tuple[float, float]:
        trial.set_user_attr("worker", worker_identity())
        params = PARAM_SAMPLERS[self.study_config.algo](trial, self.study_config.search)
        run_dir = trial_run_dir(self.log_dir, self.study_name, trial.number)
        config = self.study_config.trial_config(params, str(run_dir.parent))
        trial.set_user_attr("train_config", dataclasses.asdict(config))
        trial.set_user_attr("run_dir", str(run_dir))
        single = self.study_config.objective == "tcr"
        reporter = EvaluationReporter(trial, prune=single and self.study_config.pruner != "none")
        divergence = DivergenceCallback()
        try:
            result = train(config, run_dir=run_dir, extra_callbacks=[divergence], on_evaluation=reporter)
        except Exception as error:
            if divergence.weights_finite():
                raise
            reason = f"diverged: {type(error).__name__} with non-finite weights"
            trial.set_user_attr("stop_reason", reason)
            raise optuna.TrialPruned(reason) from error
        if result.interrupted:  # Ctrl-C: train() kept a checkpoint; the trial is FAIL, not a short COMPLETE one
            raise KeyboardInterrupt
        if divergence.diverged:
            reporter.stop_reason = "diverged: non-finite network weights"
        if reporter.stop_reason is not None:
            trial.set_user_attr("stop_reason", reporter.stop_reason)
            raise optuna.TrialPruned(reporter.stop_reason)
        final = result.eval_history[-1]
        trial.set_user_attr("final_metrics", {name: float(final[name]) for name in REPORTED_METRICS})
        if single:
            return float(final["tcr"])
        return float(final["tcr"]), float(final["cpbaa"] + final["cpbat"])
