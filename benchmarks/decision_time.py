"""Decision time for all UAVs at one step through the public ``predict`` path, against peers in the same process.

For N = 3, 5, 10: an untrained MATD3 of the default architecture (the time does not depend on the weights) on the
env's own observations through ``MATD3.predict`` (SB3's predict, the actor in torch) and through the opt-in numpy
actor (``stapp_sb3.maddpg.fast.NumpyActor``); the default MATD3 (assignment encoding) as ``stapp evaluate`` flies it
(``ModelPolicy``: encode every UAV's observation, then the actor, through ``NumpyActor`` where it applies), with the
arrival hold after it, and the same behind the ``SafetyFilter``; a shipped policy's whole decision as ``stapp
evaluate`` flies it; and the classical planner. The states are those of the shipped policy's own episodes on 10
generated layouts (the filter's cost depends on how often a command meets a constraint, so a single start state
would flatter it). Interleaved repeats, medians.

    python benchmarks/decision_time.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from stapp_sb3 import MATD3, make_vec_env, mutapp_v0
from stapp_sb3.envs.scenario import generate_scenarios
from stapp_sb3.maddpg.fast import NumpyActor
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.planners import ClassicalPlanner
from stapp_sb3.policy import ModelPolicy, load_policy
from stapp_sb3.rollout import run_episode
from stapp_sb3.safety import SafetyFilter

REPEATS = 7
SHIPPED = {3: "matd3-assign-n3d2", 5: "matd3-assign-n5d4", 10: "td3-assign-n5d4"}


class Recorder:
    """Flies ``policy`` and keeps every state it decided on."""

    def __init__(self, policy) -> None:
        self.policy, self.name, self.states = policy, policy.name, []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observations: np.ndarray) -> np.ndarray:
        self.states.append(observations.copy())
        return self.policy.act(observations)


def per_call_us(policy, states: list[np.ndarray]) -> float:
    policy.reset()
    started = time.perf_counter()
    for observations in states:
        policy.act(observations)
    return (time.perf_counter() - started) / len(states) * 1e6


class Predict:
    """``predict`` as a policy."""

    def __init__(self, predict) -> None:
        self.predict = predict

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self.predict(observations, deterministic=True)[0]


def main() -> None:
    print(f"{REPEATS} interleaved repeats over the states of 10 episodes, medians (us per step, all UAVs)")
    print(
        "| N | MATD3.predict (spec) | NumpyActor.predict (spec) | encoding + actor (ModelPolicy) |"
        " ... + arrival hold | ... + arrival hold + SafetyFilter | shipped policy, whole decision | classical planner |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n_uavs in (3, 5, 10):
        n_threats = 2 if n_uavs == 3 else 4
        model = MATD3("MlpPolicy", make_vec_env(1, seed=0, n_uavs=n_uavs, n_threats=n_threats), device="cpu")
        encoded_env = make_vec_env(1, seed=0, observation_encoding="assignment", n_uavs=n_uavs, n_threats=n_threats)
        encoded_model = MATD3("MlpPolicy", encoded_env, device="cpu")
        ModelRecord(observation_encoding="assignment").attach(encoded_model)
        env = mutapp_v0.raw_env(n_uavs=n_uavs, n_threats=n_threats)
        shipped = Recorder(load_policy(SHIPPED[n_uavs], env))
        for layout in generate_scenarios(10, 1, n_uavs, n_uavs, n_threats, 0.0).layouts:
            run_episode(env, shipped, layout)
        policies = {
            "predict": Predict(model.predict),
            "numpy": Predict(NumpyActor(model).predict),
            "encoded": ModelPolicy.for_env(encoded_model, "matd3", env, arrival_radius=0),
            "held": ModelPolicy.for_env(encoded_model, "matd3", env, arrival_radius=0.07),
            "shield": SafetyFilter.for_env(ModelPolicy.for_env(encoded_model, "matd3", env, arrival_radius=0.07), env),
            "shipped": shipped.policy,
            "classical": ClassicalPlanner.for_env(env),
        }
        times: dict[str, list[float]] = {name: [] for name in policies}
        for _ in range(REPEATS):
            for name, policy in policies.items():
                times[name].append(per_call_us(policy, shipped.states))
        cells = [f"{statistics.median(times[name]):.0f}" for name in policies]
        print(f"| {n_uavs} ({SHIPPED[n_uavs]}, {len(shipped.states)} states) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
