"""Decision time per step of the classical planner at N_U = 3, 5, 10, next to the random policy (same process).

    python benchmarks/planner_decision.py [--episodes 20] [--seed 0]

Both policies fly the same generated layouts; the time is the policy's wall time to decide for all UAVs at one
step, as ``stapp evaluate`` reports it (median), with the 90th percentile beside it.
"""

from __future__ import annotations

import argparse
import platform

import numpy as np

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import generate_scenarios
from stapp_sb3.evaluation import evaluate
from stapp_sb3.planners import ClassicalPlanner
from stapp_sb3.policy import RandomPolicy

# (N_U, N_D) per row; N_T = N_U, static targets.
SETTINGS = ((3, 2), (5, 4), (10, 4))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="generated layouts per setting")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated layouts")
    args = parser.parse_args()
    print(
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {args.episodes} layouts per row, seed {args.seed}"
    )
    print("| N_U | N_D | policy | steps timed | median µs/step | p90 µs/step | TCR |")
    print("|---|---|---|---|---|---|---|")
    for n_uavs, n_threats in SETTINGS:
        layouts = generate_scenarios(args.episodes, args.seed, n_uavs=n_uavs, n_threats=n_threats).layouts
        config = {"n_uavs": n_uavs, "n_threats": n_threats}
        for policy in (ClassicalPlanner.for_env(raw_env(**config)), RandomPolicy(args.seed)):
            result = evaluate(policy, layouts, config)
            decisions = np.concatenate([record.decision_seconds for record in result.records]) * 1e6
            print(
                f"| {n_uavs} | {n_threats} | {policy.name} | {len(decisions)} | {np.median(decisions):.0f} "
                f"| {np.percentile(decisions, 90):.0f} | {result.summary['tcr']:.0%} |"
            )


if __name__ == "__main__":
    main()
