"""The learned joint policies against their targets (issue #30) and the classical planner, on the shipped public sets
and on held-out layouts of the same distributions, flown exactly as shipped.

    python benchmarks/joint_policy.py --out docs/results/joint.md

Held-out layouts: ``--held-out`` random layouts per world from ``--seed`` (the env's own spawning, as the public sets
were drawn; not the seeds of the public sets, nor of the imitation's episodes, which draw theirs from the training
seed). Prints the table and writes it to ``--out``.

``--policy ZIP`` flies a candidate (a run's ``final_model.zip``) in every world instead of the shipped models, and
``--no-classical`` leaves the planner's rows out: to choose between candidates, on another ``--seed`` than the one
the shipped table reports (30).

    python benchmarks/joint_policy.py --policy RUN_DIR/final_model.zip --no-classical --held-out 500 --seed 31
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch as th

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import generate_scenarios, load_scenarios
from stapp_sb3.evaluation import evaluate, scenario_env_config
from stapp_sb3.policy import load_policy
from stapp_sb3.pretrained import manifest

# world -> (public set, joint policy, TCR >=, CPBAA <=, CPBAT <=, distance ratio <=), the targets of issue #30
TARGETS = {
    "n3d2": ("public-n3d2", "joint-n3d2", 0.99, 0.001, 0.002, 1.15),
    "n5d4": ("public-n5d4", "joint-n5d4", 0.97, 0.002, 0.003, 1.20),
    "n10d4": ("public-n10d4", "joint-n10d4", 0.90, 0.003, 0.005, 1.25),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--held-out", type=int, default=1000, help="held-out layouts per world")
    parser.add_argument("--seed", type=int, default=30, help="seed of the held-out layouts")
    parser.add_argument("--worlds", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--out", type=Path, help="markdown file to write the table to")
    parser.add_argument("--torch-threads", type=int, default=1, help="as stapp evaluate's default")
    parser.add_argument("--policy", help="a model zip flown in every world instead of the shipped joint models")
    parser.add_argument("--no-classical", action="store_true", help="leave the classical planner's rows out")
    args = parser.parse_args()
    # The same threads as stapp evaluate: the sums of a matmul run in another order on other thread counts, and a
    # policy's trajectory can part from the same policy's a few rounding steps later.
    th.set_num_threads(args.torch_threads)

    lines = [
        "| world | layouts | policy | TCR | CPBAA | CPBAT | distance ratio | targets met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for world in args.worlds:
        public_set, joint, *limits = TARGETS[world]
        joint = args.policy or joint
        public = load_scenarios(public_set)
        env_config = scenario_env_config(public)
        held_out = generate_scenarios(args.held_out, seed=args.seed, n_uavs=public.n_uavs, n_threats=public.n_threats)
        for layouts, label in ((public, f"{public_set} ({len(public)})"), (held_out, f"held out ({args.held_out})")):
            for spec in (joint,) if args.no_classical else (joint, "classical"):
                summary = evaluate(load_policy(spec, raw_env(**env_config)), layouts, env_config).summary
                met = _targets_met(summary, limits) if spec == joint else "-"
                ratio = "-" if summary["distance_ratio"] is None else f"{summary['distance_ratio']:.3f}"
                lines.append(
                    f"| {world} | {label} | {spec} | {summary['tcr']:.1%} | {summary['cpbaa']:.3%} | "
                    f"{summary['cpbat']:.3%} | {ratio} | {met} |"
                )
                print(lines[-1], flush=True)
    revisions = sorted({manifest().get(TARGETS[world][1], {}).get("git_revision", "?") for world in args.worlds})
    text = "\n".join(lines) + "\n"
    if args.out and args.policy:
        args.out.write_text(text)
    elif args.out:
        args.out.write_text(
            f"Command: `python benchmarks/joint_policy.py --held-out {args.held_out} --seed {args.seed}` (torch on "
            f"{args.torch_threads} thread); models "
            f"trained at revision {', '.join(revisions)}.\n\n{text}"
        )
    print(text)


def _targets_met(summary: dict, limits: list[float]) -> str:
    tcr, cpbaa, cpbat, ratio = limits
    failed = [
        name
        for name, ok in (
            (f"TCR >= {tcr:.0%}", summary["tcr"] >= tcr),
            (f"CPBAA <= {cpbaa:.1%}", summary["cpbaa"] <= cpbaa),
            (f"CPBAT <= {cpbat:.1%}", summary["cpbat"] <= cpbat),
            (f"ratio <= {ratio}", (summary["distance_ratio"] or float("inf")) <= ratio),
        )
        if not ok
    ]
    return "all" if not failed else "not " + ", ".join(failed)


if __name__ == "__main__":
    main()
