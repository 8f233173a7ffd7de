"""Fly one episode of the MUTAPP env with a policy, keeping what the env reports at every step."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import Layout
from stapp_sb3.policy import Policy


@dataclass
class EpisodeRecord:
    """One episode, as the env reported it. Arrays are indexed by step; ``agents[t]`` is after step t (t=0: layout).

    :param agents: (steps + 1, n_uavs, 2) UAV positions
    :param targets: (steps + 1, n_targets, 2) target positions
    :param threats: (n_threats, 2) threat centres
    :param rewards: (steps, n_uavs) rewards; ``r1`` (steps,), ``r2`` and ``r3`` (steps, n_uavs) their terms
    :param agent_agent_collisions: (steps,) UAV-UAV pairs in real collision at each step
    :param agent_threat_collisions: (steps,) UAV-threat pairs in real collision at each step
    :param covered_by: (steps, n_targets) the covering UAV of each target, -1 if none
    :param path_lengths: (n_uavs,) distance flown by each UAV
    :param decision_seconds: (steps,) wall time of the policy's decision for all UAVs at each step
    """

    id: str
    completed: bool
    agents: np.ndarray
    targets: np.ndarray
    threats: np.ndarray
    rewards: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    r3: np.ndarray
    agent_agent_collisions: np.ndarray
    agent_threat_collisions: np.ndarray
    covered_by: np.ndarray
    path_lengths: np.ndarray
    decision_seconds: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.rewards)


def run_episode(env: raw_env, policy: Policy, layout: Layout | None = None, seed: int | None = None) -> EpisodeRecord:
    """One episode from ``layout`` (or a random layout drawn with ``seed``) until completion or ``max_steps``."""
    observations, reset_infos = env.reset(seed=seed, options={"scenario": layout} if layout is not None else None)
    policy.reset()
    agents = list(env.agents)
    positions = [env.uav_positions]
    targets = [env.target_positions]
    rewards, r1, r2, r3, uu, ud, covered, decisions = [], [], [], [], [], [], [], []
    completed = False
    infos: dict = {}
    while env.agents:
        stacked = np.stack([observations[agent] for agent in agents])
        started = time.perf_counter()
        actions = policy.act(stacked)
        decisions.append(time.perf_counter() - started)
        observations, step_rewards, terminations, _, infos = env.step(dict(zip(agents, actions)))
        first = infos[agents[0]]
        positions.append(env.uav_positions)
        targets.append(env.target_positions)
        rewards.append([step_rewards[agent] for agent in agents])
        r1.append(first["r1"])
        r2.append([infos[agent]["r2"] for agent in agents])
        r3.append([infos[agent]["r3"] for agent in agents])
        uu.append(first["agent_agent_collisions"])
        ud.append(first["agent_threat_collisions"])
        covered.append(first["covered_by"])
        completed = bool(terminations[agents[0]])
    return EpisodeRecord(
        id=reset_infos[agents[0]]["scenario_id"],
        completed=completed,
        agents=np.asarray(positions),
        targets=np.asarray(targets),
        threats=env.threat_positions,
        rewards=np.asarray(rewards),
        r1=np.asarray(r1),
        r2=np.asarray(r2),
        r3=np.asarray(r3),
        agent_agent_collisions=np.asarray(uu, dtype=np.int64),
        agent_threat_collisions=np.asarray(ud, dtype=np.int64),
        covered_by=np.asarray(covered, dtype=np.int64),
        path_lengths=np.array([infos[agent]["path_length"] for agent in agents]),
        decision_seconds=np.asarray(decisions),
    )
