"""``train``: one training run in its folder, from a ``TrainConfig``, new or resumed from its newest checkpoint."""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecEnv

from stapp_sb3.atomic_write import write_json_atomic, write_text_atomic
from stapp_sb3.config import config_table, save_yaml
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.training.callbacks import (
    RUN_INFO_EVERY,
    CheckpointEveryCallback,
    RunInfoCallback,
    ScenarioEvalCallback,
    SigtermStop,
    Terminated,
    WallTimeLimitCallback,
    env_workers_ignore_signals,
    evaluation_layouts,
)
from stapp_sb3.training.checkpoints import latest_checkpoint, load_replay_buffer, save_model
from stapp_sb3.training.config import TrainConfig
from stapp_sb3.training.episodes import TrainingEpisodes
from stapp_sb3.training.model import RESUMABLE, algorithm_class, algorithm_keywords, build_model
from stapp_sb3.training.run_folder import git_revision, keep_previous_log, new_run_dir, read_run_info, write_run_info
from stapp_sb3.vec import make_vec_env
from stapp_sb3.version import __version__


@dataclass
class TrainResult:
    run_dir: Path
    model: BaseAlgorithm
    eval_history: list[dict[str, float]]
    interrupted: bool
    interrupted_by: str = ""  # SIGINT or SIGTERM when interrupted


def resume_model(config: TrainConfig, run_dir: Path, env: VecEnv) -> BaseAlgorithm:
    """The model (and replay buffer) of ``run_dir``'s newest complete checkpoint, with ``config``'s overrides."""
    checkpoint = latest_checkpoint(run_dir, config.save_replay_buffer)
    buffer = f" and {checkpoint.replay_buffer.name}" if checkpoint.replay_buffer is not None else ""
    print(f"resuming from {checkpoint.model}{buffer}", flush=True)
    overrides = {key: value for key, value in algorithm_keywords(config).items() if key in RESUMABLE}
    # The overrides go to SB3 as custom_objects, so that the zip's own values of them are not unpickled (an older
    # version's action noise names a class that is gone), and as keyword arguments, since SB3 applies
    # custom_objects only to keys the zip has and a checkpoint of an older version may lack one (policy_gradient
    # before 0.2.2)
    data, _, _ = load_from_zip_file(checkpoint.model, device="cpu", load_data=True, custom_objects=overrides)
    trained_on = ModelRecord.from_data(data or {}).observation_encoding
    if trained_on != config.observation_encoding:
        raise ValueError(
            f"observation_encoding: {checkpoint.model} was trained on {trained_on!r}, "
            f"not {config.observation_encoding!r}"
        )
    model = algorithm_class(config.algo).load(
        checkpoint.model, env=env, device=config.device, custom_objects=overrides, **overrides
    )
    # a resumed run may go on behind the filter, or fly with another hold
    ModelRecord.of(model).replace(safety_filter=config.shield, arrival_radius=config.arrival_radius).attach(model)
    if checkpoint.replay_buffer is not None:
        load_replay_buffer(model, checkpoint.replay_buffer)
    keep_previous_log(run_dir, model.num_timesteps)
    save_yaml(run_dir / "config.yaml", config)  # with the overrides the resumed part runs under
    earlier = read_run_info(run_dir / "run_info.json")
    write_run_info(
        run_dir / "run_info.json", {"resumed_at_revisions": [*earlier.get("resumed_at_revisions", []), git_revision()]}
    )
    return model


def imitate_teacher(model: BaseAlgorithm, config: TrainConfig, run_dir: Path) -> None:
    """DAgger from the classical planner into the entity actor (``stapp_sb3.imitation``), before any RL; its
    record per round in ``run_dir/imitation.json``, its seconds in ``run_info.json`` (``imitation_seconds``, and
    counted in ``wall_seconds``), its state after each round in ``run_dir/imitation/`` (a killed run goes on from
    there). The target actor starts as the imitated one."""
    from stapp_sb3.imitation import ImitationConfig, imitate
    from stapp_sb3.maddpg.entity import EntityPolicy

    policy = model.policy
    if not isinstance(policy, EntityPolicy):
        raise ValueError(f"imitation_rounds: the model's policy is {type(policy).__name__}, not the entity policy")

    imitation = ImitationConfig(
        rounds=config.imitation_rounds,
        episodes_per_round=config.imitation_episodes,
        gradient_steps_per_round=config.imitation_gradient_steps,
        batch_size=config.imitation_batch_size,
        n_uavs=tuple(config.imitation_n_uavs),
        n_threats=tuple(config.imitation_n_threats),
        near_teammate_weight=config.imitation_near_weight,
    )
    env_kwargs = {key: value for key, value in config.env_kwargs.items() if key not in ("n_uavs", "n_threats")}
    log = functools.partial(print, flush=True) if config.verbose else _quiet
    history = imitate(policy.actor, imitation, env_kwargs, config.seed, log, run_dir / "imitation")
    policy.actor_target.load_state_dict(policy.actor.state_dict())
    write_json_atomic(run_dir / "imitation.json", {"config": dataclasses.asdict(imitation), "rounds": history})
    seconds = history[-1]["seconds"] if history else 0.0  # the run's wall time counts the imitation's
    info = read_run_info(run_dir / "run_info.json")
    write_run_info(
        run_dir / "run_info.json",
        {"wall_seconds": float(info.get("wall_seconds", 0.0)) + seconds, "imitation_seconds": seconds},
    )


def _quiet(message: str) -> None:
    pass


def start_model(config: TrainConfig, run_dir: Path, env: VecEnv, resumed: bool = False) -> BaseAlgorithm:
    """A new model of ``config``; ``resumed``: of a run killed while it imitated, whose record keeps the revision it
    started at and adds this one to ``resumed_at_revisions``."""
    model = build_model(config, env)
    save_yaml(run_dir / "config.yaml", config)
    table = config_table(config)
    write_text_atomic(run_dir / "hyperparameters.md", table + "\n")
    if config.verbose:
        print(table)
    info: dict[str, Any]
    if resumed:
        earlier = read_run_info(run_dir / "run_info.json")
        info = {"resumed_at_revisions": [*earlier.get("resumed_at_revisions", []), git_revision()]}
    else:
        info = {"git_revision": git_revision(), "stapp_sb3": __version__}
    write_run_info(run_dir / "run_info.json", info)
    return model


def train(
    config: TrainConfig,
    run_dir: Path | None = None,
    resume: bool = False,
    extra_callbacks: list[BaseCallback] | None = None,
    on_evaluation: Callable[[dict[str, float]], bool] | None = None,
) -> TrainResult:
    """Train ``config`` in ``run_dir`` (a new run folder if None); ``resume`` continues its newest complete
    checkpoint.

    :param extra_callbacks: more SB3 callbacks for ``learn``
    :param on_evaluation: called with the ``eval/*`` metrics after every evaluation; False stops training
    Ctrl-C or SIGTERM saves a checkpoint and returns with ``interrupted=True`` and ``interrupted_by`` its name.
    """
    config.validate()
    if config.torch_threads:
        th.set_num_threads(config.torch_threads)
    layouts = evaluation_layouts(config) if config.eval_freq else []
    run_dir = Path(run_dir) if run_dir is not None else new_run_dir(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    with env_workers_ignore_signals():
        env = make_vec_env(
            config.n_envs,
            config.num_cpus,
            config.seed,
            observation_encoding=config.observation_encoding,
            shield=config.shield,
            **config.env_kwargs,
        )
    # A run killed while imitating has no checkpoint yet: its model starts again, and the imitation goes on from its
    # last finished round (imitate_teacher)
    imitating = bool(config.imitation_rounds) and not (resume and any((run_dir / "checkpoints").glob("model_*.zip")))
    if resume and not imitating:
        model = resume_model(config, run_dir, env)
    else:
        model = start_model(config, run_dir, env, resumed=resume)
    model.set_logger(configure(str(run_dir), ["stdout", "csv", "tensorboard"] if config.verbose else ["csv"]))

    evaluation = ScenarioEvalCallback(
        layouts,
        config.env_kwargs,
        config.eval_freq,
        run_dir,
        on_evaluation,
        config.mcap_every,
        config.mcap_episodes,
    )
    if resume and (run_dir / "evaluations.json").exists():
        evaluation.continue_from(json.loads((run_dir / "evaluations.json").read_text()))
    checkpoints = CheckpointEveryCallback(run_dir / "checkpoints", config.checkpoint_freq, config.save_replay_buffer)
    sigterm = SigtermStop()
    run_info = RunInfoCallback(run_dir, RUN_INFO_EVERY)
    callbacks: list[BaseCallback] = [sigterm, run_info, evaluation, checkpoints, *(extra_callbacks or [])]
    if config.time_limit is not None:  # of the whole run: a resumed one has what its earlier segments left
        callbacks.append(WallTimeLimitCallback(config.time_limit, run_dir / "run_info.json" if resume else None))
    if config.episodes:
        callbacks.append(TrainingEpisodes(config.episodes, config.n_uavs, config.convergence_episodes))
    if imitating:
        try:
            imitate_teacher(model, config, run_dir)
        except KeyboardInterrupt:  # the rounds finished so far are in run_dir/imitation/
            env.close()
            return TrainResult(run_dir, model, evaluation.history, True, "SIGINT")
        started = CallbackList(callbacks)  # as learn() starts them, for the records of the imitated actor
        started.init_callback(model)
        started.on_training_start({}, {})
        if config.eval_freq:
            evaluation.evaluate_now()
        checkpoints.save_now()  # a resume starts after the imitation
    remaining = max(config.total_timesteps - model.num_timesteps, 0) if resume else config.total_timesteps
    interrupted_by = None
    with sigterm.installed():
        try:
            if remaining:
                model.learn(
                    remaining,
                    callback=CallbackList(callbacks),
                    reset_num_timesteps=not resume,
                    progress_bar=config.progress_bar,
                    log_interval=10 * env.num_envs,  # SB3 counts episodes per row: every 10 rounds of all sub-envs
                )
        except KeyboardInterrupt:
            interrupted_by = "SIGINT"
        except Terminated:
            interrupted_by = "SIGTERM"
        checkpoints.save_now()
        if interrupted_by is None:
            if config.eval_freq and evaluation.last_eval_at != model.num_timesteps:
                evaluation.evaluate_now()
            save_model(model, run_dir / "final_model.zip")
        run_info.write(interrupted_by or "completed")
    env.close()
    return TrainResult(run_dir, model, evaluation.history, interrupted_by is not None, interrupted_by or "")
