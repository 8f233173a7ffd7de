"""Hyperparameter tuning with Optuna: search spaces, the study schema, the objective, storage, workers, reports.

The study definitions (YAML of the fixed parts of studies) live in the repository's top-level ``tuning/`` folder.
"""

from stapp_sb3.tuning.objective import TrialObjective, trial_run_dir
from stapp_sb3.tuning.report import best_train_config, best_trial, load_existing_study, trials_table, write_report
from stapp_sb3.tuning.search_spaces import (
    PARAM_SAMPLERS,
    SEARCH_SPACES,
    sample_ddpg_params,
    sample_maddpg_params,
    sample_matd3_params,
    sample_td3_params,
)
from stapp_sb3.tuning.storage import fail_dead_worker_trials, journal_path, open_storage
from stapp_sb3.tuning.study import create_or_load_study, run_study, run_worker
from stapp_sb3.tuning.study_config import StudyConfig, load_study_config, study_config_from_dict

__all__ = [
    "PARAM_SAMPLERS",
    "SEARCH_SPACES",
    "StudyConfig",
    "TrialObjective",
    "best_train_config",
    "best_trial",
    "create_or_load_study",
    "fail_dead_worker_trials",
    "journal_path",
    "load_existing_study",
    "load_study_config",
    "open_storage",
    "run_study",
    "run_worker",
    "sample_ddpg_params",
    "sample_maddpg_params",
    "sample_matd3_params",
    "sample_td3_params",
    "study_config_from_dict",
    "trial_run_dir",
    "trials_table",
    "write_report",
]
