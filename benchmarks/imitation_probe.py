"""A probe of the entity policy's imitation at one world: which settings cut the UAV-UAV collisions?

DAgger from the classical planner (``stapp_sb3.imitation``'s rounds, teacher and margins) at N = 5 with 4 threats
only, 8 rounds of 100 episodes and 2,500 gradient steps of 256 labels, with the squared error of each label weighed
``--near-weight`` times where the UAV has a teammate within 0.25 (``ImitationConfig.near_teammate_weight``), the
actor's ``--sinkhorn-iterations`` and ``--nearest-teammates``, and the teacher's ``--teacher-uav-separation``. The
student is then flown on 200 generated layouts (seed 30) of n3d2, n5d4 and n10d4 with torch on one thread, and the
summary printed and written to ``--out``.

    python benchmarks/imitation_probe.py --seed 0 --near-weight 1 --out /tmp/probe_base_s0.json
    python benchmarks/imitation_probe.py --seed 0 --near-weight 10 --out /tmp/probe_near10_s0.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import generate_scenarios
from stapp_sb3.evaluation import evaluate
from stapp_sb3.imitation import ImitationConfig, _episode, _label_weights, _Labels, _layout
from stapp_sb3.maddpg.entity import EntityActor
from stapp_sb3.planners.classical import ClassicalPlanner

ROUNDS, EPISODES, STEPS, BATCH = 8, 100, 2500, 256


class Student:
    """The imitated actor flying a world of ``layout``."""

    name = "student"

    def __init__(self, actor: EntityActor, layout: object) -> None:
        self.actor, self.layout = actor, layout

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return self.actor.rows(th.as_tensor(np.asarray(observations, np.float32)), self.layout).numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--near-weight", type=float, default=1.0)
    parser.add_argument("--sinkhorn-iterations", type=int, default=10)
    parser.add_argument("--nearest-teammates", type=int, default=0, help="the actor's nearest_teammates")
    parser.add_argument(
        "--teacher-uav-separation", type=float, default=None, help="the teacher's (None: ImitationConfig's)"
    )
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(args.seed)
    teacher_config, n_uavs, n_threats = ImitationConfig(near_teammate_weight=args.near_weight), 5, 4
    if args.teacher_uav_separation is not None:
        teacher_config.teacher_uav_separation = args.teacher_uav_separation
    layout = _layout((n_uavs, n_threats))
    actor = EntityActor(
        layout, 2, sinkhorn_iterations=args.sinkhorn_iterations, nearest_teammates=args.nearest_teammates
    )
    optimizer = th.optim.Adam(actor.parameters(), lr=teacher_config.learning_rate)
    generator = np.random.default_rng(args.seed)
    env = raw_env(n_uavs=n_uavs, n_threats=n_threats)
    labels = _Labels()
    started = time.perf_counter()
    for round_index in range(ROUNDS):
        teacher_flies_share = teacher_config.teacher_decay**round_index
        for _ in range(EPISODES):
            teacher = ClassicalPlanner.for_env(
                env,
                path_margin=teacher_config.teacher_path_margin,
                threat_margin=teacher_config.teacher_threat_margin,
                uav_separation=teacher_config.teacher_uav_separation,
                arrival_radius=teacher_config.teacher_arrival_radius,
            )
            episode_seed = int(generator.integers(2**31))
            teacher_flies = bool(generator.random() < teacher_flies_share)
            labels.add(*_episode(env, teacher, actor, episode_seed, teacher_flies)[:3])
        actor.train()
        for _ in range(STEPS):
            observations, actions, targets = labels.sample(BATCH, generator)
            predicted, log_alpha = actor.decide(observations, layout)
            weights = _label_weights(observations, layout, teacher_config)
            loss = (weights * (predicted - actions).square().sum(-1)).sum() / weights.sum()
            assigned = targets >= 0
            loss = (
                loss - teacher_config.assignment_weight * log_alpha[assigned].gather(1, targets[assigned, None]).mean()
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        actor.eval()
        print(f"round {round_index}: loss {loss.item():.4f}, {time.perf_counter() - started:.0f} s", flush=True)
    result = {**vars(args), "train_seconds": round(time.perf_counter() - started, 1)}
    for world_uavs, world_threats in ((5, 4), (3, 2), (10, 4)):
        layouts = generate_scenarios(200, 30, world_uavs, world_uavs, world_threats, 0.0, prefix="held").layouts
        student = Student(actor, _layout((world_uavs, world_threats)))
        summary = evaluate(student, layouts, {"n_uavs": world_uavs, "n_threats": world_threats}).summary
        row = {key: summary[key] for key in ("tcr", "cpbaa", "cpbat", "distance_ratio")}
        result[f"n{world_uavs}d{world_threats}"] = row
        print(
            f"n{world_uavs}d{world_threats}: TCR {row['tcr']:.1%} CPBAA {row['cpbaa']:.3%} CPBAT {row['cpbat']:.3%}"
            f" ratio {row['distance_ratio']:.3f}",
            flush=True,
        )
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(result, handle, indent=1)


if __name__ == "__main__":
    main()
