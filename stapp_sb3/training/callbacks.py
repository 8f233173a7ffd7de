"""The SB3 callbacks of a training run: evaluation on fixed layouts (with the best model), checkpoints, the wall-time
limit, SIGTERM, and the run record kept current."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from stapp_sb3.atomic_write import write_json_atomic
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import Layout, generate_scenarios, load_scenarios
from stapp_sb3.training.checkpoints import save_checkpoint, save_model
from stapp_sb3.training.config import TrainConfig
from stapp_sb3.training.run_folder import read_run_info, write_run_info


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
        self.last_eval_at = 0
        self._started = time.monotonic()
        self.wall_offset = 0.0

    def _on_training_start(self) -> None:
        self._started = time.monotonic()

    def continue_from(self, history: list[dict[str, float]]) -> None:
        """Resume a run's evaluations: its history, its clock and the score of its best model."""
        self.history = list(history)
        self.best_score = max((entry["tcr"], -(entry["cpbaa"] + entry["cpbat"])) for entry in history)
        self.wall_offset = history[-1]["wall_seconds"]
        self.last_eval_at = int(history[-1]["timesteps"])

    def _on_step(self) -> bool:
        if self.eval_freq and self.num_timesteps - self.last_eval_at >= self.eval_freq:
            self.last_eval_at = self.num_timesteps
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
    """Stops ``learn`` once the run has trained ``seconds`` of wall time: the wall time its earlier segments spent
    (``run_info``'s ``wall_seconds``, for a resumed run) counts, so a run killed and resumed keeps its budget."""

    def __init__(self, seconds: float, run_info: Path | None = None) -> None:
        super().__init__()
        self.seconds = seconds
        self.run_info = run_info
        self._deadline = 0.0

    def _on_training_start(self) -> None:
        spent = float(read_run_info(self.run_info).get("wall_seconds", 0.0)) if self.run_info else 0.0
        self._deadline = time.monotonic() + self.seconds - spent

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
        info = read_run_info(self.path)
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
        write_run_info(
            self.path,
            {
                "wall_seconds": self._earlier_seconds + elapsed,
                "timesteps": self.model.num_timesteps,
                "segments": [*self._earlier_segments, self.segment],
            },
        )
        self._written = time.monotonic()
