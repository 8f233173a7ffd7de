"""Training episodes as the paper counts them: a budget in episodes, TCR over the last 1,000 training episodes
(eq. 5, exploration included), and a convergence rule that may end a run before its budget.

``TrainingEpisodes`` reads every step's infos on the MUTAPP VecEnv (rows ``k * n_uavs + i``): an episode of
sub-env k ends when its rows are done; it completed the task when its last step's infos say ``task_complete``.
Its record lives on the model (``model.training_episodes``, a JSON-able dict that SB3 keeps in the zip), so every
checkpoint holds the record of exactly the episodes before it, and a resumed run counts on from there (episodes
in progress when a run stops are not counted: the env is reset on resume).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

WINDOW = 1000  # eq. 5: TCR over the last 1,000 training episodes; also the block of the learning curves
RISE = 0.01  # the convergence rule's 1 point of TCR


class TrainingEpisodes(BaseCallback):
    """Counts training episodes; stops ``learn`` after ``budget`` of them, or once converged.

    Converged: past half the budget, the training TCR of each of the last ``convergence_episodes // WINDOW``
    blocks of ``WINDOW`` episodes has not risen ``RISE`` above the best block before them (so a run still
    learning, or one that has not started to by half its budget, goes on). ``convergence_episodes=0``: the budget
    alone decides.

    ``model.training_episodes``: ``episodes``, ``env_steps``, ``wall_seconds``, ``last`` (0/1 outcomes of the
    last ``WINDOW`` episodes), ``stopped`` ("budget", "converged" or None) and ``blocks``, one per ``WINDOW``
    episodes: ``episodes``, ``env_steps``, ``timesteps``, ``wall_seconds``, ``tcr``, ``cpbaa``, ``cpbat`` (of the
    block's episodes) and ``mean_reward`` (a UAV's episode return, averaged).
    """

    def __init__(self, budget: int, n_uavs: int, convergence_episodes: int = 0) -> None:
        super().__init__()
        self.budget = budget
        self.n_uavs = n_uavs
        self.convergence_episodes = convergence_episodes
        self.record: dict[str, Any] = {}
        self._started = time.monotonic()
        self._wall_offset = 0.0

    def _on_training_start(self) -> None:
        earlier = getattr(self.model, "training_episodes", None)
        self.record = dict(earlier) if earlier else new_record()
        if self.record["episodes"] < self.budget:  # a run resumed with a larger budget goes on
            self.record["stopped"] = None
        self.model.training_episodes = self.record  # type: ignore[attr-defined]
        self._wall_offset = float(self.record["wall_seconds"])
        self._started = time.monotonic()
        n_sub_envs = self.training_env.num_envs // self.n_uavs
        self._steps = np.zeros(n_sub_envs, dtype=np.int64)  # of each sub-env's episode in progress
        self._returns = np.zeros(n_sub_envs)
        self._block: list[tuple[float, ...]] = []  # (completed, steps, uav-uav collisions, uav-threat, return)
        self._collisions = np.zeros((n_sub_envs, 2), dtype=np.int64)

    def _on_step(self) -> bool:
        infos, dones, rewards = self.locals["infos"], self.locals["dones"], self.locals["rewards"]
        n = self.n_uavs
        self._steps += 1
        self._returns += np.asarray(rewards, dtype=np.float64).reshape(-1, n).mean(axis=1)
        for k in range(len(self._steps)):
            info = infos[k * n]
            self._collisions[k] += (info["agent_agent_collisions"], info["agent_threat_collisions"])
            if dones[k * n] and self.record["episodes"] < self.budget:  # several may end on the last step
                self._end_episode(k, bool(info["task_complete"]))
        if self.record["episodes"] >= self.budget:
            self.record["stopped"] = "budget"
        return self.record["stopped"] is None

    def _end_episode(self, k: int, completed: bool) -> None:
        record = self.record
        steps = int(self._steps[k])
        self._block.append((int(completed), steps, *map(int, self._collisions[k]), float(self._returns[k])))
        self._steps[k], self._returns[k], self._collisions[k] = 0, 0.0, 0
        record["episodes"] += 1
        record["env_steps"] += steps
        record["last"] = [*record["last"][-(WINDOW - 1) :], int(completed)]
        record["wall_seconds"] = round(self._wall_offset + time.monotonic() - self._started, 3)
        if len(self._block) == WINDOW:
            self._close_block()

    def _close_block(self) -> None:
        completed, steps, uav_uav, uav_threat, returns = np.array(self._block, dtype=np.float64).T
        uav_steps = steps.sum() * self.n_uavs
        record = self.record
        record["blocks"].append(
            {
                "episodes": record["episodes"],
                "env_steps": record["env_steps"],
                "timesteps": int(self.num_timesteps),
                "wall_seconds": record["wall_seconds"],
                "tcr": float(completed.mean()),
                "cpbaa": float(uav_uav.sum() / uav_steps),
                "cpbat": float(uav_threat.sum() / uav_steps),
                "mean_reward": float(returns.mean()),
            }
        )
        self._block = []
        past_half = record["episodes"] >= self.budget / 2
        if (
            past_half
            and self.convergence_episodes
            and converged([b["tcr"] for b in record["blocks"]], self.convergence_episodes)
        ):
            record["stopped"] = "converged"


def new_record() -> dict[str, Any]:
    return {"episodes": 0, "env_steps": 0, "wall_seconds": 0.0, "last": [], "stopped": None, "blocks": []}


def training_tcr(record: dict[str, Any]) -> float | None:
    """TCR over the last ``WINDOW`` training episodes (fewer if the run had fewer), as eq. 5 counts it."""
    return float(np.mean(record["last"])) if record["last"] else None


def converged(block_tcrs: list[float], convergence_episodes: int) -> bool:
    """The rule of ``TrainingEpisodes``: over the last ``convergence_episodes`` the block TCR has not risen
    ``RISE`` above the best before them."""
    recent = convergence_episodes // WINDOW
    if recent < 1 or len(block_tcrs) <= recent:
        return False
    return max(block_tcrs[-recent:]) < max(block_tcrs[:-recent]) + RISE
