"""``TrainConfig``: everything a training run depends on, one dataclass for defaults, ``stapp train``'s flags, YAML
keys and the logged table. It imports nothing heavy (the CLI builds its flags from it without loading torch)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stapp_sb3.config import config_from_dict, load_yaml, option

ALGORITHMS = ("td3", "ddpg", "maddpg", "matd3")
POLICIES = {"mlp": "MlpPolicy", "entity": "EntityPolicy"}  # --policy: the algorithm's policy alias
# Options of earlier versions, with the one value each may still carry (what every run now does) and what they
# found; a config holding one at that value (a paper run's, a study's best) still loads (config_from_dict).
RETIRED_OPTIONS = {
    "hold_in_training": (False, "training with the arrival hold in the loop cost TCR"),
    "actor_agent_index": (None, "the algorithm's own: off for matd3, on for maddpg; policy_kwargs in Python"),
}


@dataclass
class EnvOptions:
    """Environment: the mutapp_v0 keywords of the training env (and of the evaluation env, noise off)."""

    n_uavs: int = option(3, "UAVs")
    n_targets: int | None = option(None, "targets (None: as many as UAVs)")
    n_threats: int = option(2, "threat areas")
    sigma: float = option(0.1, "critical-area width of the reward")
    max_steps: int = option(50, "steps per episode")
    target_speed: float = option(0.0, "target speed (0: static targets)")
    max_speed: float = option(1.0, "UAV speed limit")
    dt: float = option(0.1, "time step")
    action_noise: float = option(0.0, "std of the Gaussian noise on UAV moves (a training option of the env)")


ENV_FIELDS = tuple(field.name for field in dataclasses.fields(EnvOptions))  # TrainConfig.env_kwargs


@dataclass
class FlightOptions:
    """Flight: what the networks read and what they fly with (recorded in the model's ModelRecord)."""

    observation_encoding: str = option(
        "assignment", "what the networks read: the assignment encoding or the env's own observations (spec)"
    )
    shield: bool = option(False, "train with the safety filter in the loop (the model then always flies behind it)")
    arrival_radius: float = option(
        0.07,
        "when the model flies (evaluation, stapp evaluate), each UAV stops this far from its target's centre (0: off)",
    )


@dataclass
class AlgorithmOptions:
    """Algorithm: the class, its policy and its hyperparameters."""

    algo: str = option("matd3", "algorithm", ALGORITHMS)
    policy: str = option(
        "mlp",
        "the networks: mlp (MLPs over flat observations) or entity (one actor over the sets of targets, UAVs and"
        " threats, with a learned assignment, that flies any N; maddpg/matd3, spec observations)",
        tuple(POLICIES),
    )
    learning_rate: float = option(1e-3, "actor learning rate (and the critics' unless critic_learning_rate is set)")
    critic_learning_rate: float | None = option(None, "critic learning rate (maddpg/matd3 only; None: learning_rate)")
    buffer_size: int = option(1_000_000, "replay buffer size in transitions")
    learning_starts: int = option(5_000, "timesteps of random actions before learning")
    batch_size: int = option(256, "minibatch size")
    tau: float = option(0.01, "polyak coefficient of the target networks")
    gamma: float = option(0.95, "discount factor")
    train_freq: int = option(1, "vector steps between updates")
    gradient_steps: int = option(1, "gradient steps per update")
    exploration_noise: float = option(0.2, "std of the Gaussian exploration noise")
    policy_delay: int = option(2, "critic updates per actor update (td3/matd3)")
    target_policy_noise: float = option(0.2, "target policy smoothing noise (td3/matd3)")
    target_noise_clip: float = option(0.5, "clip of the target policy smoothing noise (td3/matd3)")
    max_grad_norm: float | None = option(
        None, "clip each agent's network's gradient to this norm (maddpg/matd3; None: no clipping)"
    )
    policy_gradient: str | None = option(
        None,
        "what the actors ascend: their own critic with the other UAVs' actions replayed (eq. 4), or the sum of all"
        " critics at the current joint action (joint, FACMAC's) (maddpg/matd3; None: the algorithm's own, joint for"
        " matd3 and replayed for maddpg)",
    )
    net_arch: list[int] = option(
        [128, 128], "hidden layer sizes of the actors, and of the critics unless critic_net_arch is set"
    )
    critic_net_arch: list[int] | None = option(None, "hidden layer sizes of the critics (None: net_arch)")
    share_actor: bool = option(True, "one actor for all UAVs, else one per UAV (maddpg/matd3)")
    share_critic: bool = option(
        True, "one critic trunk for all UAVs with a Q head per UAV, else one per UAV (maddpg/matd3)"
    )
    sinkhorn_iterations: int | None = option(
        None, "entity policy: Sinkhorn normalisation rounds of the learned assignment (None: the policy's own, 10)"
    )
    nearest_teammates: int | None = option(
        None,
        "entity policy: the nearest teammates its flight head reads one by one, besides the pooled set (None: the"
        " policy's own, 0)",
    )
    uav_penalty_head: float | None = option(
        None,
        "the critics fit the reward's UAV-UAV penalty r2 in a head of their own, on targets this many times r2, and"
        " count it divided by this, so the objective stays the reward's (0: one head; None: the algorithm's own, 30"
        " for matd3 and 0 for maddpg) (maddpg/matd3)",
    )


@dataclass
class ImitationOptions:
    """Imitation: DAgger from the classical planner before RL (entity policy)."""

    imitation_rounds: int = option(
        0, "before RL, rounds of DAgger imitating the classical planner (entity policy only; 0: none)"
    )
    imitation_episodes: int = option(100, "episodes flown per imitation round, N drawn from imitation_n_uavs")
    imitation_gradient_steps: int = option(1000, "gradient steps per imitation round")
    imitation_batch_size: int = option(256, "labelled observations per world (N, threats) in each imitation step")
    imitation_n_uavs: list[int] = option([3, 4, 5, 6, 7, 8, 9, 10], "the N of the imitation episodes")
    imitation_n_threats: list[int] = option([2, 4], "the threat counts of the imitation episodes")
    imitation_near_weight: float = option(
        1.0, "weight of the labels of a UAV with a teammate within 0.25 in the imitation loss (1: all labels alike)"
    )


@dataclass
class RunOptions:
    """Run: seed, budget, vectorization, devices, evaluation, checkpoints and logs."""

    seed: int = option(0, "random seed of the algorithm and the envs (sub-env k gets seed + k)")
    total_timesteps: int = option(2_000_000, "training length in VecEnv rows")
    episodes: int = option(
        0, "stop after this many training episodes, counted over all sub-envs (0: total_timesteps alone decides)"
    )
    convergence_episodes: int = option(
        0,
        "with episodes: stop early once, past half of them, the TCR over the last 1,000 training episodes has not"
        " risen 1 point over this many episodes (0: never)",
    )
    n_envs: int = option(8, "copies of the env in the VecEnv")
    num_cpus: int = option(0, "worker processes for the envs (0: in this process)")
    device: str = option("auto", "torch device", ("auto", "cpu", "cuda"))
    torch_threads: int = option(
        1, "torch CPU threads (0: torch's default, one per core, which makes runs sharing few cores contend)"
    )
    eval_freq: int = option(50_000, "timesteps between evaluations (0: none)")
    eval_scenarios: str | None = option(None, "stapp-scenarios/1 file for evaluation (None: a generated set)")
    eval_episodes: int = option(100, "layouts of the generated evaluation set")
    eval_seed: int = option(20191115, "seed of the generated evaluation set")
    mcap_every: int = option(
        0, "every this many evaluations, write mcap_episodes of them to episodes/*.mcap (0: never)"
    )
    mcap_episodes: int = option(3, "evaluation episodes per MCAP file")
    checkpoint_freq: int = option(200_000, "timesteps between checkpoints (0: only at the end)")
    save_replay_buffer: bool = option(True, "keep the latest replay buffer with the checkpoints (for --resume)")
    time_limit: float | None = option(
        None, "stop training after this many seconds of wall time (a resumed run's earlier segments count)"
    )
    log_dir: str = option("logs", "folder of run folders")
    progress_bar: bool = option(True, "SB3's progress bar")
    verbose: int = option(1, "SB3 verbosity")


@dataclass
class TrainConfig(RunOptions, ImitationOptions, AlgorithmOptions, FlightOptions, EnvOptions):
    """Everything a training run depends on, in groups (the bases; ``stapp train --help`` shows one per group, the
    YAML keys are flat). Timesteps count VecEnv rows, as SB3 does (one vector step adds ``n_envs * n_uavs``)."""

    @classmethod
    def retired_keys(cls) -> dict[str, tuple[Any, str]]:
        """Retired options and env arguments, each with its inert value and finding (``config_from_dict``)."""
        from stapp_sb3.envs.mutapp import RETIRED_ARGUMENTS

        return {**RETIRED_ARGUMENTS, **RETIRED_OPTIONS}

    def validate(self) -> None:
        positive = (
            "n_envs",
            "imitation_episodes",
            "imitation_gradient_steps",
            "imitation_batch_size",
            "buffer_size",
            "batch_size",
            "train_freq",
            "gradient_steps",
            "policy_delay",
            "eval_episodes",
        )
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.total_timesteps < (0 if self.imitation_rounds else 1):
            raise ValueError(f"total_timesteps: expected >= 1 (>= 0 after imitation), got {self.total_timesteps}")
        if self.policy == "entity":
            if self.algo not in ("maddpg", "matd3"):
                raise ValueError(f"policy: the entity policy is maddpg/matd3's, not {self.algo}'s")
            if self.observation_encoding != "spec":
                raise ValueError(
                    "policy: the entity policy reads the env's own observations; set observation_encoding spec"
                )
        for name in ("sinkhorn_iterations", "nearest_teammates"):
            value = getattr(self, name)
            if value is not None and self.policy != "entity":
                raise ValueError(f"{name}: an option of the entity policy, not of {self.policy}")
            if value is not None and value < (1 if name == "sinkhorn_iterations" else 0):
                raise ValueError(f"{name}: expected >= {1 if name == 'sinkhorn_iterations' else 0}, got {value}")
        if not 0 < self.imitation_near_weight < math.inf:
            raise ValueError(f"imitation_near_weight: expected a finite number > 0, got {self.imitation_near_weight}")
        if self.imitation_rounds and self.policy != "entity":
            raise ValueError("imitation_rounds: only the entity policy imitates (it flies every N of the teacher's)")
        for name in ("imitation_n_uavs", "imitation_n_threats"):
            counts = getattr(self, name)
            if not counts or min(counts) < (1 if name == "imitation_n_uavs" else 0):
                raise ValueError(f"{name}: expected one or more counts, got {counts}")
        for name in (
            "imitation_rounds",
            "episodes",
            "convergence_episodes",
            "num_cpus",
            "torch_threads",
            "learning_starts",
            "eval_freq",
            "checkpoint_freq",
            "mcap_every",
            "mcap_episodes",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        for name in ("learning_rate", "tau", "gamma"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name}: expected a number in (0, 1], got {getattr(self, name)}")
        if self.critic_learning_rate is not None and not 0 < self.critic_learning_rate <= 1:
            raise ValueError(f"critic_learning_rate: expected a number in (0, 1], got {self.critic_learning_rate}")
        if self.critic_learning_rate is not None and self.algo in ("td3", "ddpg"):
            raise ValueError(f"critic_learning_rate: {self.algo} uses one learning rate; set learning_rate")
        if self.uav_penalty_head is not None and not 0 <= self.uav_penalty_head < math.inf:
            raise ValueError(f"uav_penalty_head: expected None or a finite number >= 0, got {self.uav_penalty_head}")
        if self.max_grad_norm is not None and (self.algo in ("td3", "ddpg") or not 0 < self.max_grad_norm < math.inf):
            raise ValueError(f"max_grad_norm: a finite number > 0 for maddpg/matd3, got {self.max_grad_norm}")
        if self.uav_penalty_head and self.algo in ("td3", "ddpg"):
            raise ValueError(f"uav_penalty_head: {self.algo}'s critic is SB3's, with one head")
        if self.policy_gradient not in (None, "replayed") and self.algo in ("td3", "ddpg"):
            raise ValueError(f"policy_gradient: {self.algo} has no centralized critics; only 'replayed' applies")
        for name in ("exploration_noise", "target_policy_noise", "target_noise_clip"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        for name in ("net_arch", "critic_net_arch"):
            sizes = getattr(self, name)
            if sizes is not None and (not sizes or min(sizes) < 1):
                raise ValueError(f"{name}: expected positive layer sizes, got {sizes}")
        if self.arrival_radius and self.observation_encoding != "assignment":
            raise ValueError(
                "arrival_radius: the arrival hold reads each UAV's target from the assignment encoding; with "
                f"observation_encoding {self.observation_encoding!r} set arrival_radius 0"
            )
        if self.time_limit is not None and self.time_limit <= 0:
            raise ValueError(f"time_limit: expected a positive number of seconds, got {self.time_limit}")
        from stapp_sb3.arrival import ArrivalHold
        from stapp_sb3.envs.encoding import ENCODINGS
        from stapp_sb3.envs.mutapp import raw_env
        from stapp_sb3.maddpg.maddpg import POLICY_GRADIENTS

        if self.observation_encoding not in ENCODINGS:
            raise ValueError(
                f"observation_encoding: expected one of {list(ENCODINGS)}, got {self.observation_encoding!r}"
            )
        if self.policy_gradient not in (None, *POLICY_GRADIENTS):
            raise ValueError(f"policy_gradient: expected one of {list(POLICY_GRADIENTS)}, got {self.policy_gradient!r}")
        env = raw_env(**self.env_kwargs)  # the env's own checks, before anything is written
        if self.arrival_radius:
            ArrivalHold.for_env(self.arrival_radius, env)  # refuses a radius outside (0, target radius)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in ENV_FIELDS}


def load_train_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    values = load_yaml(path)
    values.update(overrides or {})
    return config_from_dict(TrainConfig, values, str(path))


def env_name(config: TrainConfig) -> str:
    """``mutapp_n3d2`` (``_moving`` when targets move)."""
    return f"mutapp_n{config.n_uavs}d{config.n_threats}" + ("_moving" if config.target_speed > 0 else "")


def resume_config(run_dir: Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """The config a run folder was trained with (``config.yaml``), with ``overrides`` (e.g. a longer budget)."""
    path = Path(run_dir) / "config.yaml"
    if not path.exists():
        raise ValueError(f"--resume {run_dir}: no config.yaml (not a stapp run folder)")
    return load_train_config(path, overrides)
