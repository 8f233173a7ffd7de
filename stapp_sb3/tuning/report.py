"""What a study found: the trials table, the best parameters as a ``stapp train --config`` file, and plots.

Plots come from ``optuna.visualization.matplotlib``: optimization history, parameter importances (needs two or
more COMPLETE trials) and a sigma-vs-TCR slice (single objective), or the Pareto front (``multi``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from stapp_sb3.atomic_write import atomic_path, write_text_atomic
from stapp_sb3.config import config_from_dict, save_yaml
from stapp_sb3.training.config import TrainConfig

# Run bookkeeping a trial sets for itself; the best config gets TrainConfig's defaults back.
BOOKKEEPING_FIELDS = ("log_dir", "progress_bar", "verbose")
FINAL_METRIC_COLUMNS = {"cpbaa": "CPBAA", "cpbat": "CPBAT", "mean_reward": "mean reward"}


def load_existing_study(storage: optuna.storages.BaseStorage, study_name: str) -> optuna.Study:
    try:
        return optuna.load_study(study_name=study_name, storage=storage)
    except KeyError:
        names = [summary.study_name for summary in optuna.get_all_study_summaries(storage)]
        raise ValueError(f"no study {study_name!r} in this storage (studies: {', '.join(names) or 'none'})") from None


def format_value(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "-" if value is None else str(value)


def trials_table(study: optuna.Study) -> str:
    """Markdown table: number, state, value(s), the final evaluation's other metrics (COMPLETE trials), duration,
    then one column per parameter."""
    trials = study.get_trials(deepcopy=False)
    param_names = sorted({name for trial in trials for name in trial.params})
    value_names = ["TCR"] if len(study.directions) == 1 else ["TCR", "CPBAA+CPBAT"]
    header = ["number", "state", *value_names, *FINAL_METRIC_COLUMNS.values(), "seconds", *param_names]
    rows = ["|" + "|".join(header) + "|", "|" + "|".join("-" for _ in header) + "|"]
    for trial in trials:
        values = list(trial.values) if trial.values is not None else [None] * len(value_names)
        final = trial.user_attrs.get("final_metrics", {})
        metrics = [final.get(name) for name in FINAL_METRIC_COLUMNS]
        seconds = trial.duration.total_seconds() if trial.duration is not None else None
        cells = [
            trial.number,
            trial.state.name,
            *values,
            *metrics,
            seconds,
            *(trial.params.get(name) for name in param_names),
        ]
        rows.append("|" + "|".join(format_value(cell) for cell in cells) + "|")
    return "\n".join(rows)


def best_trial(study: optuna.Study) -> FrozenTrial | None:
    """The best COMPLETE trial; on a Pareto front, the one with the highest TCR (ties: fewer collisions)."""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        return None
    if len(study.directions) == 1:
        return study.best_trial
    return max(study.best_trials, key=lambda trial: (trial.values[0], -trial.values[1]))


def best_train_config(trial: FrozenTrial) -> TrainConfig:
    """The TrainConfig the trial trained with (its budget included), run bookkeeping reset to the defaults."""
    values = dict(trial.user_attrs["train_config"])
    defaults = TrainConfig()
    values.update({name: getattr(defaults, name) for name in BOOKKEEPING_FIELDS})
    return config_from_dict(TrainConfig, values, f"trial {trial.number}")


def save_plots(study: optuna.Study, out_dir: Path) -> list[Path]:
    """The PNGs the study has enough trials for; none without COMPLETE trials."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as optuna_plots

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    single = len(study.directions) == 1
    tcr = None if single else (lambda trial: trial.values[0])
    plots: dict[str, Callable[[], Any]] = {}
    if complete:
        plots["optimization_history.png"] = lambda: optuna_plots.plot_optimization_history(
            study, target=tcr, target_name="TCR"
        )
        if any("sigma" in trial.params for trial in complete):
            plots["slice_sigma.png"] = lambda: optuna_plots.plot_slice(
                study, params=["sigma"], target=tcr, target_name="TCR"
            )
    if len(complete) >= 2:  # the importance evaluator ranks by low target values: -TCR on a Pareto front
        plots["param_importances.png"] = lambda: optuna_plots.plot_param_importances(
            study, target=None if single else (lambda trial: -trial.values[0]), target_name="TCR"
        )
    if not single and complete:
        plots["pareto_front.png"] = lambda: optuna_plots.plot_pareto_front(study, target_names=["TCR", "CPBAA+CPBAT"])
    written = []
    for name, draw in plots.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            draw()
        figure = plt.gcf()
        with atomic_path(out_dir / name) as temporary:
            figure.savefig(temporary, format="png", dpi=120, bbox_inches="tight")
        plt.close(figure)
        written.append(out_dir / name)
    return written


def write_report(study: optuna.Study, out_dir: str | Path) -> list[Path]:
    """``trials.md``, ``best_config.yaml`` (if a trial completed) and the plots into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "trials.md", trials_table(study) + "\n")
    written = [out_dir / "trials.md"]
    best = best_trial(study)
    if best is not None and "train_config" in best.user_attrs:
        save_yaml(out_dir / "best_config.yaml", best_train_config(best))
        written.append(out_dir / "best_config.yaml")
    return written + save_plots(study, out_dir)


def study_summary(study: optuna.Study) -> str:
    counts = {state.name: len(study.get_trials(deepcopy=False, states=(state,))) for state in TrialState}
    line = ", ".join(f"{count} {name}" for name, count in counts.items() if count)
    best = best_trial(study)
    if best is None:
        return f"study {study.study_name}: {line or 'no trials'}; no COMPLETE trial yet"
    values = ", ".join(format_value(value) for value in best.values)
    params = ", ".join(f"{name}={format_value(value)}" for name, value in best.params.items())
    return f"study {study.study_name}: {line}; best trial {best.number} ({values}): {params}"
