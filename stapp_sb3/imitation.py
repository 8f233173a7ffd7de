"""Imitation of the classical planner by an entity actor, across numbers of UAVs: DAgger (Ross et al. 2011).

The planner is the teacher during training only. Each round flies episodes of MUTAPP layouts with N drawn from
``n_uavs`` and the threat count from ``n_threats``; an episode is flown by the teacher with probability
``beta_k = teacher_decay ** k`` (round k; round 0 is the teacher's alone) and by the student otherwise, and in every
step the teacher labels every UAV's observation with its action and its assigned target (``ClassicalPlanner``,
replanned along the student's own trajectory). The student (``EntityActor``) is fitted to all labels gathered so far:
squared error to the teacher's action (weighed ``near_teammate_weight`` times where the UAV has a teammate within
``near_teammate_distance``: there an error is a collision), plus ``assignment_weight`` times the negative
log-likelihood its assignment row gives the teacher's target. In flight the student reads only its observation.

With a ``state_dir``, every finished round writes the whole state there (``imitation_state.pt``: the actor, Adam's
state, the labels, the random generator and the rounds' records; tensors and plain values, loaded with torch's
``weights_only``, so the file runs no code) and the round's actor alone (``actor_round_{k}.pt``, for learning
curves); ``imitate`` on a folder with a state goes on after its last round, as if it had not stopped.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from stapp_sb3.atomic_write import atomic_path
from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.maddpg.entity import EntityActor, EntityLayout, mutapp_layout
from stapp_sb3.planners.classical import ClassicalPlanner


@dataclasses.dataclass
class ImitationConfig:
    """DAgger's settings; ``rounds = 0`` turns it off. ``stapp train``'s ``imitation_*`` options set the rounds,
    episodes, gradient steps, batch size and counts, with these defaults; the teacher's margins are fixed here."""

    rounds: int = 0
    episodes_per_round: int = 100
    gradient_steps_per_round: int = 1000
    batch_size: int = 256
    learning_rate: float = 1e-3
    assignment_weight: float = 0.1
    teacher_decay: float = 0.5
    n_uavs: tuple[int, ...] = (3, 4, 5, 6, 7, 8, 9, 10)
    n_threats: tuple[int, ...] = (2, 4)
    near_teammate_weight: float = 1.0
    near_teammate_distance: float = 0.25
    # The teacher keeps wider margins than the classical planner's own (0.03, 0.005, 0.12) and stops nearer the
    # target's centre (0.08): the student's errors then land in the margins, not in collisions or short of arrival.
    teacher_path_margin: float = 0.07
    teacher_threat_margin: float = 0.03
    teacher_uav_separation: float = 0.22
    teacher_arrival_radius: float = 0.03

    def __post_init__(self) -> None:
        for name in ("rounds", "episodes_per_round", "gradient_steps_per_round", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "rounds" else 1):
                raise ValueError(
                    f"imitation {name}: expected an integer >= {0 if name == 'rounds' else 1}, got {value!r}"
                )
        for name in ("near_teammate_weight", "near_teammate_distance"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0 < value < float("inf"):
                raise ValueError(f"imitation {name}: expected a finite number > 0, got {value!r}")
        if not 0 <= self.teacher_decay <= 1:
            raise ValueError(f"imitation teacher_decay: expected a number in [0, 1], got {self.teacher_decay!r}")
        for name in ("n_uavs", "n_threats"):
            values = tuple(getattr(self, name))
            if not values or any(
                not isinstance(value, int) or value < (1 if name == "n_uavs" else 0) for value in values
            ):
                raise ValueError(f"imitation {name}: expected one or more counts, got {values!r}")
            setattr(self, name, values)


class _Labels:
    """The labelled observations of one (N, threats) world: observations (rows, obs_dim), the teacher's actions
    (rows, 2) and assigned targets (rows,), grown round by round."""

    def __init__(self) -> None:
        self.chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.tensors: tuple[th.Tensor, th.Tensor, th.Tensor] | None = None

    def add(self, observations: np.ndarray, actions: np.ndarray, targets: np.ndarray) -> None:
        self.chunks.append((observations, actions, targets))
        self.tensors = None

    def all(self) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        if self.tensors is None:
            self.tensors = tuple(th.as_tensor(np.concatenate(part)) for part in zip(*self.chunks))  # type: ignore[assignment]
        return self.tensors  # type: ignore[return-value]

    def sample(self, batch_size: int, generator: np.random.Generator) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        observations, actions, targets = self.all()
        rows = th.as_tensor(generator.integers(0, len(targets), batch_size))
        return observations[rows], actions[rows], targets[rows]


def imitate(
    actor: EntityActor,
    config: ImitationConfig,
    env_kwargs: dict[str, Any],
    seed: int = 0,
    log: Callable[[str], None] = print,
    state_dir: Path | None = None,
) -> list[dict[str, Any]]:
    """Fit ``actor`` to the classical planner by DAgger (module docstring); returns one record per round (student
    TCR per N over the round's student episodes, loss, labels, seconds since the start, over resumes).

    :param env_kwargs: the MUTAPP env's arguments other than the counts (sigma and max_steps do not change what the
        teacher does; target_speed does)
    :param state_dir: where each round's state is written, and read back to go on after the last finished round
    """
    generator = np.random.default_rng(seed)
    optimizer = th.optim.Adam(actor.parameters(), lr=config.learning_rate)
    worlds = [(n, d) for n in config.n_uavs for d in config.n_threats]
    labels = {world: _Labels() for world in worlds}
    envs: dict[tuple[int, int], Any] = {}
    history: list[dict[str, Any]] = []
    if state_dir is not None and (state_dir / STATE_FILE).exists():
        history = _load_state(state_dir / STATE_FILE, actor, optimizer, labels, generator, config)
        log(f"imitation: going on after round {len(history) - 1} of {state_dir / STATE_FILE}")
    start = time.perf_counter() - (history[-1]["seconds"] if history else 0.0)
    for round_index in range(len(history), config.rounds):
        beta = config.teacher_decay**round_index
        completed: dict[int, list[bool]] = {}
        for _ in range(config.episodes_per_round):
            world = worlds[generator.integers(len(worlds))]
            if world not in envs:
                kwargs: dict[str, Any] = {**env_kwargs, "n_uavs": world[0], "n_threats": world[1], "n_targets": None}
                envs[world] = raw_env(**kwargs)
            teacher_flies = bool(generator.random() < beta)
            teacher = ClassicalPlanner.for_env(
                envs[world],
                path_margin=config.teacher_path_margin,
                threat_margin=config.teacher_threat_margin,
                uav_separation=config.teacher_uav_separation,
                arrival_radius=config.teacher_arrival_radius,
            )
            observations, actions, targets, complete = _episode(
                envs[world], teacher, actor, int(generator.integers(2**31)), teacher_flies
            )
            labels[world].add(observations, actions, targets)
            if not teacher_flies:
                completed.setdefault(world[0], []).append(complete)
        losses, nlls = [], []
        actor.train()
        for _ in range(config.gradient_steps_per_round):
            loss = th.zeros(())
            for world in worlds:
                if not labels[world].chunks:
                    continue
                batch_observations, batch_actions, batch_targets = labels[world].sample(config.batch_size, generator)
                layout = _layout(world)
                predicted, log_alpha = actor.decide(batch_observations, layout)
                weights = _label_weights(batch_observations, layout, config)
                loss = loss + (weights * (predicted - batch_actions).square().sum(-1)).sum() / weights.sum()
                assigned = batch_targets >= 0
                if config.assignment_weight and assigned.any():
                    nll = -log_alpha[assigned].gather(1, batch_targets[assigned, None]).mean()
                    loss = loss + config.assignment_weight * nll
                    nlls.append(nll.item())
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        actor.eval()
        record: dict[str, Any] = {
            "round": round_index,
            "teacher_share": beta,
            "labels": sum(len(t) for world in worlds for _, _, t in labels[world].chunks),
            "loss": float(np.mean(losses)) if losses else None,
            "assignment_nll": float(np.mean(nlls)) if nlls else None,
            "student_tcr": {n: float(np.mean(values)) for n, values in sorted(completed.items())},
            "seconds": round(time.perf_counter() - start, 1),
        }
        history.append(record)
        if state_dir is not None:
            _save_state(state_dir, round_index, actor, optimizer, labels, generator, history, config)
        tcr = ", ".join(f"N={n}: {value:.2f}" for n, value in record["student_tcr"].items()) or "teacher only"
        nll_text = "-" if record["assignment_nll"] is None else f"{record['assignment_nll']:.3f}"
        log(
            f"imitation round {round_index}: loss {record['loss']:.4f} (assignment NLL {nll_text}), student TCR {tcr},"
            f" {record['seconds']} s"
        )
    return history


STATE_FILE = "imitation_state.pt"


def _save_state(
    state_dir: Path,
    round_index: int,
    actor: EntityActor,
    optimizer: th.optim.Optimizer,
    labels: dict[tuple[int, int], _Labels],
    generator: np.random.Generator,
    history: list[dict[str, Any]],
    config: ImitationConfig,
) -> None:
    """The state after ``round_index`` (module docstring), each file written atomically."""
    with atomic_path(state_dir / f"actor_round_{round_index}.pt") as temporary:
        th.save(actor.state_dict(), temporary)
    state = {
        "config": dataclasses.asdict(config),
        "actor": actor.state_dict(),
        "optimizer": optimizer.state_dict(),
        "labels": {
            f"{n},{d}": list(world_labels.all()) for (n, d), world_labels in labels.items() if world_labels.chunks
        },
        "generator": generator.bit_generator.state,
        "history": history,
    }
    with atomic_path(state_dir / STATE_FILE) as temporary:
        th.save(state, temporary)


def _load_state(
    path: Path,
    actor: EntityActor,
    optimizer: th.optim.Optimizer,
    labels: dict[tuple[int, int], _Labels],
    generator: np.random.Generator,
    config: ImitationConfig,
) -> list[dict[str, Any]]:
    """Restore the state of ``path`` into the arguments; its rounds' records. A state of other settings than
    ``config`` (other than the number of rounds) is refused, naming the file and the settings."""
    try:
        state = th.load(path, weights_only=True)
    except Exception as error:  # a torn or foreign file: say which
        raise ValueError(f"{path}: not an imitation state ({error})") from None
    saved = dict(state.get("config", {}))
    current = dataclasses.asdict(config)
    differing = sorted(key for key in current if key != "rounds" and _plain(saved.get(key)) != _plain(current[key]))
    if differing:
        raise ValueError(
            f"{path}: written with other imitation settings ({', '.join(differing)}); remove it to start over"
        )
    actor.load_state_dict(state["actor"])
    optimizer.load_state_dict(state["optimizer"])
    for key, (observations, actions, targets) in state["labels"].items():
        n, d = (int(part) for part in key.split(","))
        labels[(n, d)].add(observations.numpy(), actions.numpy(), targets.numpy())
    generator.bit_generator.state = state["generator"]
    return list(state["history"])


def _plain(value: Any) -> Any:
    """Tuples as lists, as a saved config holds them."""
    return list(value) if isinstance(value, tuple) else value


def _label_weights(observations: th.Tensor, layout: EntityLayout, config: ImitationConfig) -> th.Tensor:
    """Each label's weight in the action loss (rows,): ``near_teammate_weight`` where the UAV's nearest teammate is
    within ``near_teammate_distance``, else 1."""
    teammates = layout.split(observations)[2]  # (rows, M, 2), relative positions
    if teammates.shape[1] == 0:
        return observations.new_ones(observations.shape[0])
    near = teammates.norm(dim=-1).amin(dim=1) < config.near_teammate_distance
    return th.where(near, config.near_teammate_weight, 1.0).to(observations.dtype)


def _layout(world: tuple[int, int]) -> EntityLayout:
    """The entity layout of MUTAPP's observation with N UAVs and targets and the given threats."""
    n_uavs, n_threats = world
    return mutapp_layout(ObservationLayout(n_uavs, n_uavs, n_threats).obs_dim, n_uavs)


def _episode(
    env: Any, teacher: ClassicalPlanner, actor: EntityActor, seed: int, teacher_flies: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """One episode, labelled by the teacher at every step: (observations (T * N, obs_dim), teacher actions,
    teacher targets, whether the task was completed)."""
    layout = _layout((env.n_uavs, env.n_threats))
    agents = env.possible_agents
    observations_by_agent, _ = env.reset(seed=seed)
    seen, taught, assigned = [], [], []
    complete = False
    while env.agents:
        observations = np.stack([observations_by_agent[agent] for agent in agents])
        teacher_actions = teacher.act(observations)
        seen.append(observations)
        taught.append(teacher_actions)
        assigned.append(teacher.assignment.copy())
        if teacher_flies:
            actions = teacher_actions
        else:
            with th.no_grad():
                actions = actor.rows(th.as_tensor(observations), layout).numpy()
        observations_by_agent, _, _, _, infos = env.step(dict(zip(agents, actions)))
        complete = bool(infos[agents[0]]["task_complete"])
    return (
        np.concatenate(seen).astype(np.float32),
        np.concatenate(taught).astype(np.float32),
        np.concatenate(assigned).astype(np.int64),
        complete,
    )
