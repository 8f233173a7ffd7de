"""Training runs: one config schema, the algorithms built from it, evaluation, checkpoints and resuming.

A run folder ``logs/{env}__{algo}__{seed}__{time}/`` holds ``config.yaml`` (the config used), ``hyperparameters.md``
(the table logged at start), SB3's logs (``progress.csv``, tensorboard events; ``progress_until_{N}.csv`` the
logs of the segments before a resume at N), ``checkpoints/`` (``model_{N}_steps.zip`` every ``checkpoint_freq``
timesteps, and ``replay_buffer_{N}_steps.pkl`` of the newest), ``episodes/`` (MCAP files of evaluation
episodes, with ``mcap_every``), ``evaluations.json`` (every evaluation's metrics, timesteps and wall seconds),
``best_model.zip`` (best evaluation TCR), ``final_model.zip`` and ``run_info.json`` (git revision, wall time of
each segment between resumes). Every file but SB3's logs is written atomically (``stapp_sb3.atomic_write``): a
kill leaves the previous version.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pickle
import re
import signal
import subprocess
import threading
import time
import warnings
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecEnv

from stapp_sb3.atomic_write import atomic_path, write_json_atomic, write_text_atomic
from stapp_sb3.config import config_table, save_yaml
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import Layout, generate_scenarios, load_scenarios
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.train_config import POLICIES, TrainConfig, env_name, load_train_config
from stapp_sb3.training_episodes import TrainingEpisodes
from stapp_sb3.vec import make_vec_env
from stapp_sb3.version import __version__


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    if algo == "td3":
        return TD3
    if algo == "ddpg":
        return DDPG
    from stapp_sb3.maddpg import MADDPG, MATD3

    return {"maddpg": MADDPG, "matd3": MATD3}[algo]


# Hyperparameters a resumed run takes from its (possibly overridden) config rather than from the checkpoint; the
# others fix the networks' or the replay buffer's shape.
RESUMABLE = (
    "learning_rate",
    "critic_learning_rate",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "action_noise",
    "policy_delay",
    "target_policy_noise",
    "target_noise_clip",
    "policy_gradient",
    "max_grad_norm",
)


# stapp train's uav_penalty_head where the config leaves it None: the UAV-UAV collisions of MATD3 at N = 3 halve
# with it (docs/results/learning_n3d2.md, first section); MADDPG stays the paper's algorithm.
UAV_PENALTY_HEADS = {"matd3": 30.0}


def reward_term_head(config: TrainConfig) -> tuple[str, float] | None:
    """The multi-agent algorithms' ``reward_term_head``: MUTAPP's UAV-UAV penalty, reported as ``infos["r2"]``, at
    the config's ``uav_penalty_head`` scale, else the algorithm's own; 0 is none."""
    scale = UAV_PENALTY_HEADS.get(config.algo, 0.0) if config.uav_penalty_head is None else config.uav_penalty_head
    return ("r2", float(scale)) if scale else None


def policy_net_arch(config: TrainConfig) -> list[int] | dict[str, list[int]]:
    """``net_arch`` of the policy: one list for actors and critics, or SB3's ``{"pi": ..., "qf": ...}``."""
    if config.critic_net_arch is None:
        return list(config.net_arch)
    return {"pi": list(config.net_arch), "qf": list(config.critic_net_arch)}


def algorithm_keywords(config: TrainConfig) -> dict[str, Any]:
    """The keyword arguments of ``config.algo``'s constructor, every hyperparameter explicit."""
    common: dict[str, Any] = dict(
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=(config.train_freq, "step"),
        gradient_steps=config.gradient_steps,
        action_noise=NormalActionNoise(np.zeros(2), config.exploration_noise * np.ones(2)),
        policy_kwargs={"net_arch": policy_net_arch(config)},
        verbose=config.verbose,
        seed=config.seed,
        device=config.device,
    )
    smoothing: dict[str, Any] = dict(
        policy_delay=config.policy_delay,
        target_policy_noise=config.target_policy_noise,
        target_noise_clip=config.target_noise_clip,
    )
    multi_agent: dict[str, Any] = dict(
        critic_learning_rate=config.critic_learning_rate,
        share_actor=config.share_actor,
        share_critic=config.share_critic,
        reward_term_head=reward_term_head(config),
        max_grad_norm=config.max_grad_norm,
    )
    if config.policy_gradient is not None:  # None: the algorithm's own default (a resumed run keeps its own)
        multi_agent.update(policy_gradient=config.policy_gradient)
    return {
        "td3": {**common, **smoothing},
        "ddpg": common,
        "matd3": {**common, **smoothing, **multi_agent},
        "maddpg": {**common, **multi_agent},
    }[config.algo]


def build_model(config: TrainConfig, env: VecEnv) -> BaseAlgorithm:
    """The algorithm of ``config.algo`` on ``env``; its replay buffer no larger than the budget needs."""
    if 0 < config.total_timesteps <= config.learning_starts:
        warnings.warn(
            f"total_timesteps {config.total_timesteps} <= learning_starts {config.learning_starts}: the run takes"
            " random actions only and learns nothing (lower --learning-starts or raise --total-timesteps)",
            stacklevel=2,
        )
    keywords = algorithm_keywords(config)
    keywords["buffer_size"] = max(min(config.buffer_size, config.total_timesteps), 1)  # never more than it will hold
    model = algorithm_class(config.algo)(POLICIES[config.policy], env, **keywords)
    ModelRecord(config.env_kwargs, config.observation_encoding, config.arrival_radius, config.shield).attach(model)
    return model


def evaluation_layouts(config: TrainConfig) -> list[Layout]:
    """The fixed evaluation set: ``eval_scenarios`` or ``eval_episodes`` layouts drawn from ``eval_seed``."""
    if config.eval_scenarios is not None:
        return load_scenarios(config.eval_scenarios).layouts
    return generate_scenarios(
        config.eval_episodes,
        config.eval_seed,
        config.n_uavs,
        config.n_targets,
        config.n_threats,
        config.target_speed,
        prefix="eval",
    ).layouts


class ScenarioEvalCallback(BaseCallback):
    """Every ``eval_freq`` timesteps: evaluate the current policy on fixed layouts, log ``eval/*`` through the
    SB3 logger, and keep the best model by TCR (ties: fewer collisions) as ``best_model.zip``.
    ``on_evaluation(metrics)`` returning False stops training (Optuna's pruning uses it). Every ``mcap_every``
    evaluations, the first ``mcap_episodes`` evaluated episodes go to ``episodes/eval_{timesteps}.mcap``."""

    def __init__(
        self,
        layouts: list[Layout],
        env_kwargs: dict[str, Any],
        eval_freq: int,
        run_dir: Path,
        on_evaluation: Callable[[dict[str, float]], bool] | None = None,
        mcap_every: int = 0,
        mcap_episodes: int = 3,
    ) -> None:
        super().__init__()
        self.on_evaluation = on_evaluation
        self.mcap_every = mcap_every
        self.mcap_episodes = mcap_episodes
        self.layouts = layouts
        self.env_kwargs: dict[str, Any] = dict(env_kwargs, action_noise=0.0)
        self._env = raw_env(**self.env_kwargs)  # the layout that the model's observation encoding reads
        self.eval_freq = eval_freq
        self.run_dir = run_dir
        self.best_score: tuple[float, float] | None = None
        self.history: list[dict[str, float]] = []
        self._last_eval_at = 0
        self._started = time.monotonic()
        self.wall_offset = 0.0

    def _on_training_start(self) -> None:
        self._started = time.monotonic()

    def continue_from(self, history: list[dict[str, float]]) -> None:
        """Resume a run's evaluations: its history, its clock and the score of its best model."""
        self.history = list(history)
        self.best_score = max((entry["tcr"], -(entry["cpbaa"] + entry["cpbat"])) for entry in history)
        self.wall_offset = history[-1]["wall_seconds"]
        self._last_eval_at = int(history[-1]["timesteps"])

    def _on_step(self) -> bool:
        if self.eval_freq and self.num_timesteps - self._last_eval_at >= self.eval_freq:
            self._last_eval_at = self.num_timesteps
            metrics = self.evaluate_now()
            if self.on_evaluation is not None and not self.on_evaluation(metrics):
                return False
        return True

    def evaluate_now(self) -> dict[str, float]:
        from stapp_sb3.evaluation import evaluate
        from stapp_sb3.policy import model_policy

        result = evaluate(model_policy(self.model, "training", self._env), self.layouts, self.env_kwargs)
        summary = result.summary
        metrics = {
            "tcr": summary["tcr"],
            "cpbaa": summary["cpbaa"],
            "cpbat": summary["cpbat"],
            "mean_reward": float(np.mean([record.rewards.sum(axis=0).mean() for record in result.records])),
            "mean_steps": summary["mean_steps"],
        }
        if summary.get("distance_ratio") is not None:
            metrics["distance_ratio"] = summary["distance_ratio"]
        for key, value in metrics.items():
            self.logger.record(f"eval/{key}", value)
        elapsed = self.wall_offset + time.monotonic() - self._started
        self.logger.record("eval/wall_seconds", elapsed)
        self.history.append({"timesteps": self.num_timesteps, "time": time.time(), "wall_seconds": elapsed, **metrics})
        write_json_atomic(self.run_dir / "evaluations.json", self.history)
        self.logger.record("time/total_timesteps", self.num_timesteps)
        self.logger.dump(self.num_timesteps)
        if self.mcap_every and len(self.history) % self.mcap_every == 0:
            from stapp_sb3.recording import write_mcap

            write_mcap(
                self.run_dir / "episodes" / f"eval_{self.num_timesteps}.mcap",
                result.records[: self.mcap_episodes],
                {
                    "env_config": self.env_kwargs,
                    "policy": f"training@{self.num_timesteps}",
                    "seed": None,
                    "scenarios": None,
                },
            )
        score = (metrics["tcr"], -(metrics["cpbaa"] + metrics["cpbat"]))
        if self.best_score is None or score > self.best_score:
            self.best_score = score
            save_model(self.model, self.run_dir / "best_model.zip")
        return metrics


class CheckpointEveryCallback(BaseCallback):
    """A checkpoint (``save_checkpoint``) every ``checkpoint_freq`` timesteps, counted from where training starts."""

    def __init__(self, checkpoint_dir: Path, checkpoint_freq: int, save_replay_buffer: bool) -> None:
        super().__init__()
        self.checkpoint_dir = checkpoint_dir
        self.checkpoint_freq = checkpoint_freq
        self.save_replay_buffer = save_replay_buffer
        self._last_save_at = 0

    def _on_training_start(self) -> None:
        # num_timesteps is the model's only from here on (0 in _init_callback): a resumed run saved at this step
        self._last_save_at = self.num_timesteps

    def _on_rollout_start(self) -> None:
        # Between two rounds the last step's transitions are in the buffer and its gradient steps done; in _on_step
        # they are not yet (SB3 stores a step's transitions after the callback), and a resume would lose them.
        if self.checkpoint_freq and self.model.num_timesteps - self._last_save_at >= self.checkpoint_freq:
            self.save_now()

    def _on_step(self) -> bool:
        return True

    def save_now(self) -> Path:
        """A checkpoint of the current step, unless this step's is already on disk."""
        path = self.checkpoint_dir / f"model_{self.model.num_timesteps}_steps.zip"
        if self._last_save_at != self.model.num_timesteps or not path.exists():
            self._last_save_at = self.model.num_timesteps
            save_checkpoint(self.model, self.checkpoint_dir, self.save_replay_buffer)
        return path


class WallTimeLimitCallback(BaseCallback):
    """Stops ``learn`` once ``seconds`` of wall time have passed since this callback started."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds
        self._deadline = 0.0

    def _on_training_start(self) -> None:
        self._deadline = time.monotonic() + self.seconds

    def _on_step(self) -> bool:
        return time.monotonic() < self._deadline


class Terminated(Exception):
    """Raised by ``SigtermStop`` between two rounds of collecting and training."""


class SigtermStop(BaseCallback):
    """Ends ``learn`` after SIGTERM (what systemd, docker and Slurm send before SIGKILL), so that train() saves a
    checkpoint as it does for Ctrl-C. The handler only sets a flag; ``Terminated`` is raised at the start of the next
    rollout, where the last step's transitions are stored and its gradient steps done (an ``_on_step`` returning
    False would drop that step's transitions: SB3 stores them after the callback)."""

    def __init__(self) -> None:
        super().__init__()
        self.received = False

    @contextmanager
    def installed(self) -> Iterator[None]:
        """The SIGTERM handler, for the duration of the block (signal handlers exist only in the main thread)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = signal.signal(signal.SIGTERM, self._handle)
        try:
            yield
        finally:
            signal.signal(signal.SIGTERM, previous)

    def _handle(self, signum: int, frame: Any) -> None:
        self.received = True

    def _on_rollout_start(self) -> None:
        if self.received:
            raise Terminated

    def _on_step(self) -> bool:
        return True


@contextmanager
def env_workers_ignore_signals() -> Iterator[None]:
    """SIGINT and SIGTERM ignored while the env worker processes (``num_cpus > 0``) start, which they inherit: a
    signal sent to the whole process group (Ctrl-C, systemd, Slurm) then stops only this process, which saves its
    checkpoint and closes them (a worker ended by it broke the next step, and no checkpoint was saved)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, signal.SIG_IGN) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


# Seconds between run_info.json updates during training: what a SIGKILL can take off a segment's wall time.
RUN_INFO_EVERY = 30.0


class RunInfoCallback(BaseCallback):
    """Keeps ``run_info.json`` current during training: ``wall_seconds`` and ``timesteps`` of the run, and its
    ``segments`` (one per ``train`` call: ``from_timesteps``, ``timesteps``, ``wall_seconds`` and ``end``, one of
    running, completed, SIGINT, SIGTERM or killed). It is rewritten every ``every`` seconds, so a killed segment
    keeps its time; a segment still "running" when the next one starts was killed."""

    def __init__(self, run_dir: Path, every: float) -> None:
        super().__init__()
        self.path = run_dir / "run_info.json"
        self.every = every
        self.segment: dict[str, Any] = {}
        self._earlier_segments: list[dict[str, Any]] = []
        self._earlier_seconds = 0.0
        self._started = self._written = time.monotonic()

    def _on_training_start(self) -> None:
        info = _read_run_info(self.path)
        self._earlier_seconds = float(info.get("wall_seconds", 0.0))
        self._earlier_segments = [
            {**segment, "end": "killed"} if segment["end"] == "running" else segment
            for segment in info.get("segments", [])
        ]
        self.segment = {"from_timesteps": self.num_timesteps}
        self._started = time.monotonic()
        self.write("running")

    def _on_step(self) -> bool:
        if time.monotonic() - self._written >= self.every:
            self.write("running")
        return True

    def write(self, end: str) -> None:
        elapsed = time.monotonic() - self._started
        self.segment.update(timesteps=self.model.num_timesteps, wall_seconds=round(elapsed, 3), end=end)
        _write_run_info(
            self.path,
            {
                "wall_seconds": self._earlier_seconds + elapsed,
                "timesteps": self.model.num_timesteps,
                "segments": [*self._earlier_segments, self.segment],
            },
        )
        self._written = time.monotonic()


def save_model(model: BaseAlgorithm, path: Path) -> None:
    with atomic_path(path) as temporary:
        model.save(temporary)


def replay_buffer_path(checkpoint_dir: Path, timesteps: int) -> Path:
    return checkpoint_dir / f"replay_buffer_{timesteps}_steps.pkl"


def save_checkpoint(model: BaseAlgorithm, checkpoint_dir: Path, with_replay_buffer: bool) -> Path:
    """``model_{N}_steps.zip`` and (``with_replay_buffer``) ``replay_buffer_{N}_steps.pkl``, each written
    atomically, the buffer first. Buffers are large: once both files of step N are in place, the others go, so the
    newest pair is the only one with a buffer (a kill before that leaves the previous pair whole)."""
    path = checkpoint_dir / f"model_{model.num_timesteps}_steps.zip"
    buffer = replay_buffer_path(checkpoint_dir, model.num_timesteps)
    with_replay_buffer = with_replay_buffer and hasattr(model, "save_replay_buffer")
    if with_replay_buffer:
        with atomic_path(buffer) as temporary:
            model.save_replay_buffer(temporary)  # type: ignore[attr-defined]
    save_model(model, path)
    if with_replay_buffer:
        for older in checkpoint_dir.glob("replay_buffer*.pkl"):
            if older != buffer:
                older.unlink()
    return path


def checkpoint_step(path: Path) -> int:
    return int(re.findall(r"model_(\d+)_steps", path.name)[0])


def zip_problem(path: Path) -> str | None:
    """Why ``path`` is not a whole SB3 model zip (None: it is one)."""
    try:
        with zipfile.ZipFile(path) as archive:
            corrupt = archive.testzip()
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError) as error:
        return f"not a readable zip ({error})"
    if corrupt is not None:
        return f"entry {corrupt!r} fails its CRC check"
    return None if "data" in names else "no 'data' entry (not an SB3 model)"


@dataclass
class Checkpoint:
    model: Path
    replay_buffer: Path | None


def latest_checkpoint(run_dir: Path, with_replay_buffer: bool = False) -> Checkpoint:
    """The newest complete checkpoint of ``run_dir``: a whole model zip and (``with_replay_buffer``) the replay
    buffer of the same step. Newer incomplete ones are named on the terminal and skipped."""
    checkpoint_dir = run_dir / "checkpoints"
    models = sorted(checkpoint_dir.glob("model_*_steps.zip"), key=checkpoint_step, reverse=True)
    if not models:
        raise ValueError(f"--resume {run_dir}: no checkpoints/model_*_steps.zip to resume from")
    legacy = checkpoint_dir / "replay_buffer.pkl"  # before 0.3: one buffer, overwritten, of the newest model
    for newest, model in enumerate(models):
        buffer = replay_buffer_path(checkpoint_dir, checkpoint_step(model))
        if newest == 0 and legacy.exists() and not buffer.exists():
            buffer = legacy
        problem = zip_problem(model)
        if problem is None and with_replay_buffer and not buffer.exists():
            problem = f"no replay buffer {buffer.name} (resume with --save-replay-buffer false to go on without)"
        if problem is None:
            return Checkpoint(model, buffer if with_replay_buffer else None)
        print(f"skipping {model}: {problem}", flush=True)
    raise ValueError(f"--resume {run_dir}: no complete checkpoint (the reasons are above)")


def load_replay_buffer(model: BaseAlgorithm, path: Path) -> None:
    try:
        model.load_replay_buffer(path)  # type: ignore[attr-defined]
    except (EOFError, pickle.UnpicklingError, ValueError, AttributeError) as error:
        raise ValueError(f"{path}: not a whole replay buffer ({type(error).__name__}: {error})") from None


@dataclass
class TrainResult:
    run_dir: Path
    model: BaseAlgorithm
    eval_history: list[dict[str, float]]
    interrupted: bool
    interrupted_by: str = ""  # SIGINT or SIGTERM when interrupted


def new_run_dir(config: TrainConfig) -> Path:
    name = f"{env_name(config)}__{config.algo}__{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(config.log_dir) / name
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = Path(config.log_dir) / f"{name}-{suffix}"
    return run_dir


@functools.cache
def git_revision() -> str:
    """The revision of the source tree this package runs from ("unknown" outside a git checkout), read once per
    process: a long-lived worker (``stapp reproduce``, ``stapp tune``) keeps the code it imported, so a commit made
    while it runs must not be recorded as its runs' revision."""
    try:
        revision = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return revision + ("-dirty" if dirty else "")


def _read_run_info(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}


def _write_run_info(path: Path, info: dict[str, Any]) -> None:
    write_json_atomic(path, {**_read_run_info(path), **info})


def keep_previous_log(run_dir: Path, timesteps: int) -> None:
    """SB3's CSV writer truncates ``progress.csv``: move the earlier log aside as ``progress_until_{timesteps}.csv``
    (``-2``, ``-3``... when a run resumed from the same checkpoint before)."""
    previous = run_dir / "progress.csv"
    if not previous.exists():
        return
    target = run_dir / f"progress_until_{timesteps}.csv"
    copy = 1
    while target.exists():
        copy += 1
        target = run_dir / f"progress_until_{timesteps}-{copy}.csv"
    previous.rename(target)


def resume_model(config: TrainConfig, run_dir: Path, env: VecEnv) -> BaseAlgorithm:
    """The model (and replay buffer) of ``run_dir``'s newest complete checkpoint, with ``config``'s overrides."""
    checkpoint = latest_checkpoint(run_dir, config.save_replay_buffer)
    buffer = f" and {checkpoint.replay_buffer.name}" if checkpoint.replay_buffer is not None else ""
    print(f"resuming from {checkpoint.model}{buffer}", flush=True)
    data, _, _ = load_from_zip_file(checkpoint.model, device="cpu", load_data=True)
    trained_on = ModelRecord.from_data(data or {}).observation_encoding
    if trained_on != config.observation_encoding:
        raise ValueError(
            f"observation_encoding: {checkpoint.model} was trained on {trained_on!r}, "
            f"not {config.observation_encoding!r}"
        )
    overrides = {key: value for key, value in algorithm_keywords(config).items() if key in RESUMABLE}
    # As keyword arguments, not custom_objects: SB3 applies those only to keys the zip has, and a checkpoint of
    # an older version may lack one (policy_gradient before 0.2.2)
    model = algorithm_class(config.algo).load(checkpoint.model, env=env, device=config.device, **overrides)
    # a resumed run may go on behind the filter, or fly with another hold
    ModelRecord.of(model).replace(safety_filter=config.shield, arrival_radius=config.arrival_radius).attach(model)
    if checkpoint.replay_buffer is not None:
        load_replay_buffer(model, checkpoint.replay_buffer)
    keep_previous_log(run_dir, model.num_timesteps)
    save_yaml(run_dir / "config.yaml", config)  # with the overrides the resumed part runs under
    earlier = _read_run_info(run_dir / "run_info.json")
    _write_run_info(
        run_dir / "run_info.json", {"resumed_at_revisions": [*earlier.get("resumed_at_revisions", []), git_revision()]}
    )
    return model


def imitate_teacher(model: BaseAlgorithm, config: TrainConfig, run_dir: Path) -> None:
    """DAgger from the classical planner into the entity actor (``stapp_sb3.imitation``), before any RL; its
    record per round in ``run_dir/imitation.json``, its seconds in ``run_info.json`` (``imitation_seconds``, and
    counted in ``wall_seconds``). The target actor starts as the imitated one."""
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
    )
    env_kwargs = {key: value for key, value in config.env_kwargs.items() if key not in ("n_uavs", "n_threats")}
    log = functools.partial(print, flush=True) if config.verbose else _quiet
    history = imitate(policy.actor, imitation, env_kwargs, config.seed, log)
    policy.actor_target.load_state_dict(policy.actor.state_dict())
    write_json_atomic(run_dir / "imitation.json", {"config": dataclasses.asdict(imitation), "rounds": history})
    seconds = history[-1]["seconds"] if history else 0.0  # the run's wall time counts the imitation's
    info = _read_run_info(run_dir / "run_info.json")
    _write_run_info(
        run_dir / "run_info.json",
        {"wall_seconds": float(info.get("wall_seconds", 0.0)) + seconds, "imitation_seconds": seconds},
    )


def _quiet(message: str) -> None:
    pass


def start_model(config: TrainConfig, run_dir: Path, env: VecEnv) -> BaseAlgorithm:
    model = build_model(config, env)
    save_yaml(run_dir / "config.yaml", config)
    table = config_table(config)
    write_text_atomic(run_dir / "hyperparameters.md", table + "\n")
    if config.verbose:
        print(table)
    _write_run_info(run_dir / "run_info.json", {"git_revision": git_revision(), "stapp_sb3": __version__})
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
    model = resume_model(config, run_dir, env) if resume else start_model(config, run_dir, env)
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
    if config.time_limit is not None:
        callbacks.append(WallTimeLimitCallback(config.time_limit))
    if config.episodes:
        callbacks.append(TrainingEpisodes(config.episodes, config.n_uavs, config.convergence_episodes))
    if config.imitation_rounds and not resume:
        imitate_teacher(model, config, run_dir)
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
            if config.eval_freq and evaluation._last_eval_at != model.num_timesteps:
                evaluation.evaluate_now()
            save_model(model, run_dir / "final_model.zip")
        run_info.write(interrupted_by or "completed")
    env.close()
    return TrainResult(run_dir, model, evaluation.history, interrupted_by is not None, interrupted_by or "")


def resume_config(run_dir: Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """The config a run folder was trained with (``config.yaml``), with ``overrides`` (e.g. a longer budget)."""
    path = Path(run_dir) / "config.yaml"
    if not path.exists():
        raise ValueError(f"--resume {run_dir}: no config.yaml (not a stapp run folder)")
    return load_train_config(path, overrides)
