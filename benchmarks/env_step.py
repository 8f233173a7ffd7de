"""Agent-steps per second of a random policy: MUTAPP against MPE2's ``simple_spread_v3``, measured in the same run.

For N = 3, 5, 10 UAVs (with 2, 4, 4 threats, the public scenario sets' counts) and as many MPE2 agents and landmarks,
each env is stepped alone and through SuperSuit (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` of 8
copies, ``num_cpus=0``, SB3 base class). Measurements of the two envs alternate, repeated; the table gives medians
and the ratio of medians. Episodes restart when they end (MUTAPP: 50 steps, simple_spread_v3: its default 25), so
resets are part of the cost. Actions are drawn up front from each env's action space, outside the timing.

    python benchmarks/env_step.py            # about a minute
    python benchmarks/env_step.py --quick    # a few seconds, for a smoke test
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import supersuit as ss
from mpe2 import simple_spread_v3

from stapp_sb3.envs import mutapp_v0

THREATS_FOR = {3: 2, 5: 4, 10: 4}
N_COPIES = 8
TARGET_RATIO = 10.0


def make_mutapp(n: int) -> Any:
    return mutapp_v0.parallel_env(n_uavs=n, n_threats=THREATS_FOR[n])


def make_simple_spread(n: int) -> Any:
    return simple_spread_v3.parallel_env(N=n, continuous_actions=True)


ENVS: dict[str, Callable[[int], Any]] = {"mutapp_v0": make_mutapp, "simple_spread_v3": make_simple_spread}


def random_actions(space: Any, shape: tuple[int, ...], seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(space.low, space.high, size=(*shape, *space.shape)).astype(space.dtype)


def single_env_rate(env: Any, n_steps: int, seed: int) -> float:
    """Agent-steps per second of one ParallelEnv."""
    n_agents = len(env.possible_agents)
    actions = random_actions(env.action_space(env.possible_agents[0]), (n_steps, n_agents), seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for step_actions in actions:
        if not env.agents:
            env.reset()
        env.step(dict(zip(env.agents, step_actions)))
    return n_steps * n_agents / (time.perf_counter() - start)


def make_vec(make: Callable[[int], Any], n: int) -> Any:
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(make(n)), N_COPIES, num_cpus=0, base_class="stable_baselines3"
    )
    # Unseeded: SuperSuit 3.11's SB3 wrapper calls ConcatVecEnv.seed, which no longer exists.
    vec.reset()
    return vec


def vec_env_rate(vec: Any, n_steps: int, seed: int) -> float:
    """Agent-steps per second of a SuperSuit vector env (one agent of one copy per row)."""
    actions = random_actions(vec.action_space, (n_steps, vec.num_envs), seed)
    start = time.perf_counter()
    for step_actions in actions:
        vec.step(step_actions)
    return n_steps * vec.num_envs / (time.perf_counter() - start)


def measure(n: int, mode: str, n_steps: int, repeats: int) -> dict[str, float]:
    """Median agent-steps/s of each env, alternating the envs between repeats."""
    if mode == "single":
        envs = {name: make(n) for name, make in ENVS.items()}
        rate = single_env_rate
    else:
        envs = {name: make_vec(make, n) for name, make in ENVS.items()}
        rate = vec_env_rate
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for repeat in range(repeats):
        for name, env in envs.items():
            rates[name].append(rate(env, n_steps, seed=repeat))
    for env in envs.values():
        env.close()
    return {name: statistics.median(values) for name, values in rates.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run (smoke test, noisy numbers)")
    parser.add_argument("--sizes", type=int, nargs="+", default=sorted(THREATS_FOR), choices=sorted(THREATS_FOR))
    args = parser.parse_args(argv)
    steps = {"single": 300, "supersuit": 40} if args.quick else {"single": 3000, "supersuit": 300}
    repeats = 3 if args.quick else 7

    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs, {platform.processor()}")
    print(f"steps per measurement {steps}, {repeats} alternating repeats, medians in agent-steps/s\n")
    print("| N | mode | mutapp_v0 | simple_spread_v3 | ratio |")
    print("|---|---|---|---|---|")
    misses = []
    for n in args.sizes:
        for mode, n_steps in steps.items():
            medians = measure(n, mode, n_steps, repeats)
            ratio = medians["mutapp_v0"] / medians["simple_spread_v3"]
            label = mode if mode == "single" else f"supersuit x{N_COPIES}"
            ours, theirs = medians["mutapp_v0"], medians["simple_spread_v3"]
            print(f"| {n} | {label} | {ours:,.0f} | {theirs:,.0f} | {ratio:.1f}x |")
            if mode == "single" and n in (3, 5) and ratio < TARGET_RATIO:
                misses.append(f"N={n}")
    verdict = "met" if not misses else f"missed at {', '.join(misses)}"
    print(f"\ntarget: >= {TARGET_RATIO:.0f}x simple_spread_v3 for the single env at N = 3 and 5: {verdict}")


if __name__ == "__main__":
    main()
