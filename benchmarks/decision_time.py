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

``--entity`` prints the learned joint policies' instead (``joint-n3d2``, ``joint-n5d4``, ``joint-n10d4``):
its actor in torch (``EntityActor.rows``) against the numpy actor (``stapp_sb3.maddpg.fast.NumpyEntityActor``), and
the whole decision as ``stapp evaluate`` flies it (``EntityModelPolicy``, through the numpy actor), on the states of
its own episodes.

    python benchmarks/decision_time.py --entity
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch as th

from stapp_sb3 import MATD3, make_vec_env, mutapp_v0
from stapp_sb3.envs.scenario import generate_scenarios
from stapp_sb3.maddpg.entity import mutapp_layout
from stapp_sb3.maddpg.fast import NumpyActor, NumpyEntityActor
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


class EntityRows:
    """An entity actor's ``rows`` (torch, or numpy) for the env's layout, as a policy."""

    def __init__(self, rows, layout, torch_rows: bool) -> None:
        self.rows, self.layout, self.torch_rows = rows, layout, torch_rows

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        if not self.torch_rows:
            return self.rows(observations, self.layout)
        with th.no_grad():
            return self.rows(th.as_tensor(observations), self.layout).numpy()


def entity_main() -> None:
    print(f"{REPEATS} interleaved repeats over the states of 10 episodes, medians (us per step, all UAVs)")
    print("| N | EntityActor.rows (torch) | NumpyEntityActor.rows | ratio | stapp evaluate's decision |")
    print("|---|---|---|---|---|")
    for n_uavs in (3, 5, 10):
        n_threats = 2 if n_uavs == 3 else 4
        name = f"joint-n{n_uavs}d{n_threats}"
        env = mutapp_v0.raw_env(n_uavs=n_uavs, n_threats=n_threats)
        shipped = Recorder(load_policy(name, env))
        for layout in generate_scenarios(10, 1, n_uavs, n_uavs, n_threats, 0.0).layouts:
            run_episode(env, shipped, layout)
        actor = shipped.policy.model.policy.actor
        layout = mutapp_layout(shipped.states[0].shape[1], n_uavs)
        policies = {
            "torch": EntityRows(actor.rows, layout, torch_rows=True),
            "numpy": EntityRows(NumpyEntityActor(actor).rows, layout, torch_rows=False),
            "evaluate": shipped.policy,
        }
        times: dict[str, list[float]] = {key: [] for key in policies}
        for _ in range(REPEATS):
            for key, policy in policies.items():
                times[key].append(per_call_us(policy, shipped.states))
        torch_us, numpy_us, evaluate_us = (statistics.median(times[key]) for key in policies)
        print(
            f"| {n_uavs} ({name}, {len(shipped.states)} states) | {torch_us:.0f} | {numpy_us:.0f} |"
            f" {torch_us / numpy_us:.2f}x | {evaluate_us:.0f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--entity", action="store_true", help="the learned joint policy's table instead")
    if parser.parse_args().entity:
        entity_main()
        return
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
