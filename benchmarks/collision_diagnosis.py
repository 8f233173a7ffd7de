"""Where do a joint (entity) policy's UAV-UAV collisions happen? Counts over generated layouts of one world.

Flies ``--policy`` (a shipped name or a model zip of ``EntityPolicy``, flown as ``stapp evaluate`` flies it) on
``--layouts`` layouts drawn by the env's own spawning from ``--seed``, and reads the actor's soft assignment alpha
(``EntityActor.decide``) at every step. A *collision* is a UAV pair closer than two UAV radii after a step (the
env's real collision, eq. 5; each pair counted once a step). For each, with each UAV's *goal* the target of its
largest alpha at the step's decision:

- ``near own goal``: one of the two UAVs is within ``--near`` of its goal;
- ``goals close``: the two goals are within ``--goals-apart`` of each other (the same target included);
- ``same goal``: both UAVs' largest alpha points at the same target;
- ``soft``: one of the two UAVs' largest alpha is under ``--soft`` (its goal a mixture of targets), against the
  share of all UAV-steps whose largest alpha is under it.

    python benchmarks/collision_diagnosis.py --policy joint-n5d4 --layouts 300 --seed 30
"""

from __future__ import annotations

import argparse

import numpy as np
import torch as th

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import generate_scenarios
from stapp_sb3.maddpg.entity import EntityPolicy, mutapp_layout
from stapp_sb3.policy import ModelPolicy, Policy, load_policy
from stapp_sb3.rollout import run_episode


class AssignmentRecorder:
    """A policy that flies as ``policy`` and keeps each decision's largest alpha of ``actor`` (reading
    observations as ``layout``) and its target, one row per UAV."""

    def __init__(self, policy: Policy, actor: th.nn.Module, layout: object) -> None:
        self.policy, self.name, self.actor, self.layout = policy, policy.name, actor, layout
        self.largest: list[np.ndarray] = []  # per step, (n_uavs,)
        self.goal: list[np.ndarray] = []  # per step, (n_uavs,) target index

    def reset(self) -> None:
        self.policy.reset()
        self.largest, self.goal = [], []

    def act(self, observations: np.ndarray) -> np.ndarray:
        with th.no_grad():
            _, log_alpha = self.actor.decide(th.as_tensor(np.asarray(observations, np.float32)), self.layout)
        alpha = log_alpha.exp().numpy()
        self.largest.append(alpha.max(axis=1))
        self.goal.append(alpha.argmax(axis=1))
        return self.policy.act(observations)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="joint-n5d4", help="a shipped joint name or an EntityPolicy zip")
    parser.add_argument("--n-uavs", type=int, default=5)
    parser.add_argument("--n-threats", type=int, default=4)
    parser.add_argument("--layouts", type=int, default=300)
    parser.add_argument("--seed", type=int, default=30)
    parser.add_argument("--near", type=float, default=0.1, help="distance of 'near own goal'")
    parser.add_argument("--goals-apart", type=float, default=0.3, help="distance of 'goals close'")
    parser.add_argument("--soft", type=float, default=0.8, help="largest alpha under which an assignment is soft")
    args = parser.parse_args()
    th.set_num_threads(1)  # as stapp evaluate's default

    env = raw_env(n_uavs=args.n_uavs, n_threats=args.n_threats)
    policy = load_policy(args.policy, env)
    model = getattr(policy, "model", None)
    if not isinstance(policy, ModelPolicy) or not isinstance(model.policy, EntityPolicy):
        parser.error(f"--policy {args.policy}: not an entity policy flown unfiltered (no assignment to read)")
    obs_dim = env.observation_space(env.possible_agents[0]).shape[0]
    recorder = AssignmentRecorder(policy, model.policy.actor, mutapp_layout(obs_dim, env.n_uavs, env.n_targets))
    reach = 2 * env.sizes["agent"]
    layouts = generate_scenarios(args.layouts, seed=args.seed, n_uavs=args.n_uavs, n_threats=args.n_threats).layouts
    counts = dict.fromkeys(("collisions", "near own goal", "goals close", "same goal", "soft"), 0)
    uav_steps = soft_uav_steps = 0
    first, second = np.triu_indices(args.n_uavs, k=1)
    for layout in layouts:
        record = run_episode(env, recorder, layout)
        largest, goal = np.array(recorder.largest), np.array(recorder.goal)  # (steps, n_uavs)
        uav_steps += largest.size
        soft_uav_steps += int((largest < args.soft).sum())
        for step in range(record.steps):
            uavs, targets = record.agents[step + 1], record.targets[step + 1]
            in_collision = np.linalg.norm(uavs[first] - uavs[second], axis=1) < reach
            for i, j in zip(first[in_collision], second[in_collision]):
                goal_i, goal_j = targets[goal[step, i]], targets[goal[step, j]]
                counts["collisions"] += 1
                counts["near own goal"] += bool(
                    min(np.linalg.norm(uavs[i] - goal_i), np.linalg.norm(uavs[j] - goal_j)) < args.near
                )
                counts["goals close"] += bool(np.linalg.norm(goal_i - goal_j) < args.goals_apart)
                counts["same goal"] += bool(goal[step, i] == goal[step, j])
                counts["soft"] += bool(min(largest[step, i], largest[step, j]) < args.soft)

    total = counts["collisions"]
    print(
        f"{args.policy} on {args.layouts} generated layouts (seed {args.seed}) of N = {args.n_uavs}, "
        f"{args.n_threats} threats: {total} UAV pair-steps in collision"
    )
    for name, value in counts.items():
        if name != "collisions":
            print(f"  {name}: {value} ({value / max(total, 1):.0%})")
    print(f"  all UAV-steps with largest alpha under {args.soft}: {soft_uav_steps / uav_steps:.0%}")


if __name__ == "__main__":
    main()
