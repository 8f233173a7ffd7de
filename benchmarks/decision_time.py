"""Decision time for all UAVs at one step through the public ``predict`` path, against peers in the same process.

For N = 3, 5, 10: an untrained MATD3 of the default architecture (the time does not depend on the weights) on the
env's own observations through ``MATD3.predict`` (numpy actor on the CPU) and through SB3's generic
``BaseAlgorithm.predict`` (torch); the default MATD3 (assignment encoding) as ``stapp evaluate`` flies it
(``ModelPolicy``: encode every UAV's observation, then ``MATD3.predict``), and the same behind the ``SafetyFilter``;
and the classical planner. Interleaved repeats, medians.

    python benchmarks/decision_time.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from stapp_sb3 import MATD3, make_vec_env, mutapp_v0
from stapp_sb3.planners import ClassicalPlanner
from stapp_sb3.policy import ModelPolicy
from stapp_sb3.safety import SafetyFilter

REPEATS, CALLS = 7, 300


def per_call_us(decide, observations: np.ndarray) -> float:
    decide(observations)
    started = time.perf_counter()
    for _ in range(CALLS):
        decide(observations)
    return (time.perf_counter() - started) / CALLS * 1e6


def main() -> None:
    print(f"{REPEATS} interleaved repeats of {CALLS} decisions, medians (us per step, all UAVs)")
    print(
        "| N | MATD3.predict (spec) | SB3 BaseAlgorithm.predict (spec) | encoding + MATD3.predict |"
        " encoding + MATD3.predict + SafetyFilter | classical planner |"
    )
    print("|---|---|---|---|---|---|")
    for n_uavs in (3, 5, 10):
        n_threats = 2 if n_uavs == 3 else 4
        model = MATD3("MlpPolicy", make_vec_env(1, seed=0, n_uavs=n_uavs, n_threats=n_threats), device="cpu")
        encoded_env = make_vec_env(1, seed=0, observation_encoding="assignment", n_uavs=n_uavs, n_threats=n_threats)
        encoded_model = MATD3("MlpPolicy", encoded_env, device="cpu")
        encoded_model.observation_encoding = "assignment"
        env = mutapp_v0.parallel_env(n_uavs=n_uavs, n_threats=n_threats)
        observations_by_agent, _ = env.reset(seed=0)
        observations = np.stack([observations_by_agent[agent] for agent in env.agents])
        planner = ClassicalPlanner.for_env(env)
        planner.reset()
        deciders = {
            "fast": lambda obs, m=model: m.predict(obs, deterministic=True),
            "sb3": lambda obs, m=model: BaseAlgorithm.predict(m, obs, deterministic=True),
            "encoded": ModelPolicy.for_env(encoded_model, "matd3", env).act,
            "shield": SafetyFilter.for_env(ModelPolicy.for_env(encoded_model, "matd3", env), env).act,
            "classical": planner.act,
        }
        times: dict[str, list[float]] = {name: [] for name in deciders}
        for _ in range(REPEATS):
            for name, decide in deciders.items():
                times[name].append(per_call_us(decide, observations))
        cells = [f"{statistics.median(times[name]):.0f}" for name in deciders]
        print(f"| {n_uavs} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
