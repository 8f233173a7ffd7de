"""Training runs: one config schema, the algorithms built from it, evaluation, checkpoints and resuming.

- ``config``: ``TrainConfig`` (every option of a run: env, flight, algorithm, run), its YAML files, resume's config;
  it imports nothing heavy, so the command line builds its flags without torch;
- ``model``: the algorithm a config describes, built on a VecEnv (``build_model``, ``algorithm_keywords``);
- ``callbacks``: evaluation on fixed layouts, checkpoints, the wall-time limit, SIGTERM, the run record;
- ``episodes``: the episode budget, the training TCR and the convergence rule;
- ``checkpoints`` and ``run_folder``: what a run writes, and what ``--resume`` finds again;
- ``run``: ``train``, one run from its config to its result;
- ``ship``: a run's model copied into ``stapp_sb3/pretrained/`` as a named policy, with its manifest entry
  (``python -m stapp_sb3.training.ship``).

A run folder ``logs/{env}__{algo}__{seed}__{time}/`` holds ``config.yaml`` (the config used), ``hyperparameters.md``
(the table logged at start), SB3's logs (``progress.csv``, tensorboard events; ``progress_until_{N}.csv`` the
logs of the segments before a resume at N), ``checkpoints/`` (``model_{N}_steps.zip`` every ``checkpoint_freq``
timesteps, and ``replay_buffer_{N}_steps.pkl`` of the newest), ``episodes/`` (MCAP files of evaluation
episodes, with ``mcap_every``), ``evaluations.json`` (every evaluation's metrics, timesteps and wall seconds),
``best_model.zip`` (best evaluation TCR), ``final_model.zip``, ``imitation.json`` and ``imitation/`` (with
``imitation_rounds``: each round's record, the state to go on from and each round's actor) and ``run_info.json``
(git revision, wall time of each segment between resumes). Every file but SB3's logs is written atomically
(``stapp_sb3.atomic_write``): a kill leaves the previous version.

The names below load on first use (PEP 562): ``stapp_sb3.training.config`` alone does not load torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stapp_sb3.lazy_imports import lazy_getattr

if TYPE_CHECKING:
    from stapp_sb3.training.checkpoints import latest_checkpoint
    from stapp_sb3.training.config import TrainConfig, load_train_config, resume_config
    from stapp_sb3.training.model import algorithm_keywords, build_model
    from stapp_sb3.training.run import TrainResult, train

_LAZY = {
    "TrainConfig": "stapp_sb3.training.config",
    "load_train_config": "stapp_sb3.training.config",
    "resume_config": "stapp_sb3.training.config",
    "algorithm_keywords": "stapp_sb3.training.model",
    "build_model": "stapp_sb3.training.model",
    "latest_checkpoint": "stapp_sb3.training.checkpoints",
    "TrainResult": "stapp_sb3.training.run",
    "train": "stapp_sb3.training.run",
}
__all__ = [
    "TrainConfig",
    "TrainResult",
    "algorithm_keywords",
    "build_model",
    "latest_checkpoint",
    "load_train_config",
    "resume_config",
    "train",
]


__getattr__ = lazy_getattr(__name__, _LAZY)
