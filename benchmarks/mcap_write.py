"""MCAP recording cost: write speed, and how much recording slows an evaluation (same process, interleaved repeats).

    python benchmarks/mcap_write.py [--scenarios FILE] [--episodes N] [--repeats R]

For each policy (random, and a cheap deterministic one) it times, alternately, ``evaluate`` alone and ``evaluate``
followed by ``write_mcap`` of its episodes, and prints medians. Recording must not slow an evaluation by more than 2x.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.envs.scenario import load_scenarios
from stapp_sb3.evaluation import evaluate, scenario_env_config
from stapp_sb3.policy import Policy, RandomPolicy
from stapp_sb3.recording import write_mcap

MAX_SLOWDOWN = 2.0


class TowardsOwnTarget:
    """Deterministic and cheap: UAV i flies straight at target i (i modulo the targets), from its observation."""

    name = "towards-own-target"

    def __init__(self, layout: ObservationLayout) -> None:
        self.layout = layout

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        rows = np.arange(observations.shape[0])
        relative = self.layout.targets_of(observations)[rows, rows % self.layout.n_targets]
        return relative / np.maximum(np.linalg.norm(relative, axis=1, keepdims=True), 1e-9)


def time_policy(policy: Policy, layouts: list, env_config: dict, repeats: int, folder: Path) -> dict[str, float]:
    plain, recorded, writes, steps = [], [], [], 0
    for repeat in range(repeats):
        started = time.perf_counter()
        evaluate(policy, layouts, env_config)
        plain.append(time.perf_counter() - started)

        started = time.perf_counter()
        result = evaluate(policy, layouts, env_config)
        evaluated = time.perf_counter()
        write_mcap(
            folder / f"{policy.name}-{repeat}.mcap",
            result.records,
            {"env_config": result.env_config, "policy": policy.name, "seed": 0, "scenarios": None},
        )
        finished = time.perf_counter()
        recorded.append(finished - started)
        writes.append(finished - evaluated)
        steps = sum(record.steps + 1 for record in result.records)
    write_median = statistics.median(writes)
    return {
        "frames": steps,
        "eval_s": statistics.median(plain),
        "eval_mcap_s": statistics.median(recorded),
        "write_s": write_median,
        "frames_per_s": steps / write_median,
        "slowdown": statistics.median(recorded) / statistics.median(plain),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="public-n3d2", help="a scenario file or shipped set")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    scenarios = load_scenarios(args.scenarios)
    layouts = scenarios.layouts[: args.episodes]
    env_config = scenario_env_config(scenarios)
    policies = [
        RandomPolicy(0),
        TowardsOwnTarget(ObservationLayout(scenarios.n_uavs, scenarios.n_targets, scenarios.n_threats)),
    ]
    print(f"{len(layouts)} episodes of {Path(args.scenarios).name}, {args.repeats} interleaved repeats, medians")
    print("| policy | frames | evaluate (s) | evaluate + write_mcap (s) | write (s) | frames/s written | slowdown |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for policy in policies:
            row = time_policy(policy, layouts, env_config, args.repeats, Path(folder))
            worst = max(worst, row["slowdown"])
            print(
                f"| {policy.name} | {row['frames']} | {row['eval_s']:.3f} | {row['eval_mcap_s']:.3f} | "
                f"{row['write_s']:.3f} | {row['frames_per_s']:.0f} | {row['slowdown']:.2f}x |"
            )
    verdict = "ok" if worst <= MAX_SLOWDOWN else "FAIL"
    print(f"worst slowdown {worst:.2f}x (limit {MAX_SLOWDOWN:.0f}x): {verdict}")
    return 0 if worst <= MAX_SLOWDOWN else 1


if __name__ == "__main__":
    sys.exit(main())
