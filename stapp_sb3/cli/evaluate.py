"""``stapp evaluate``: a policy on a scenario file (or random layouts), the spec's metrics, ``stapp-eval/1``."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stapp_sb3.cli._flight_options import env_as_trained, set_torch_threads
from stapp_sb3.config import add_config_arguments
from stapp_sb3.eval_config import ENV_DEFAULTS, EvalConfig, eval_config_from_args

if TYPE_CHECKING:
    from stapp_sb3.evaluation import EvaluationResult


COMMAND = "evaluate"
HELP = (
    "evaluate a policy on a scenario set: TCR, CPBAA, CPBAT, distance ratio, steps, decision time; or --list the"
    " shipped policies and scenario sets"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--list",
        action="store_true",
        help="print the shipped policies, what they fly, and the sets (no --policy needed)",
    )
    add_config_arguments(parser, EvalConfig, "flight options (EvalConfig, shared with stapp record)")
    parser.add_argument(
        "--arrival-radius",
        type=float,
        metavar="R",
        help="a model's arrival hold: stop R from its target's centre (0: off; default: what the model records)",
    )
    parser.add_argument("--out", metavar="RESULT.json", help="write the stapp-eval/1 result here")
    parser.add_argument("--mcap", metavar="OUT.mcap", help="record the episodes to an MCAP file")


def _check_output(flag: str, path: str | None) -> None:
    """Refuse an output path that cannot be written, before any work is done."""
    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{flag} {path}: is a directory")
    existing = next(parent for parent in target.parents if parent.exists())
    if not existing.is_dir():
        raise ValueError(f"{flag} {path}: {existing} is not a directory")


def _same_file(first: str, second: str) -> bool:
    """Whether two paths name one file: the same resolved path, or (links) the same inode."""
    if Path(first).resolve() == Path(second).resolve():
        return True
    return os.path.exists(first) and os.path.exists(second) and os.path.samefile(first, second)


def _check_outputs(args: argparse.Namespace, config: EvalConfig) -> None:
    """Refuse ``--out`` and ``--mcap`` paths that cannot be written or would overwrite an input
    (``EvalConfig.validate`` checks the shared flags)."""
    from stapp_sb3.envs.scenario import resolve_scenarios

    if args.out is not None and args.out == args.mcap:
        raise ValueError(f"--out and --mcap: both name {args.out}")
    for flag, path in (("--out", args.out), ("--mcap", args.mcap)):
        if (
            path is not None
            and config.scenarios is not None
            and _same_file(path, str(resolve_scenarios(config.scenarios)))
        ):
            raise ValueError(f"{flag} {path}: is the --scenarios file; the result would overwrite it")
    _check_output("--out", args.out)
    _check_output("--mcap", args.mcap)


def format_shipped_policies(shipped: dict[str, dict[str, Any]], aliases: dict[str, str]) -> str:
    """A table of the shipped policies (manifest entries): what each network is and reads, what it flies with, the
    world it was trained on and its old name."""
    old_names = {new: old for old, new in aliases.items()}
    lines = [
        f"{'name':<25} {'algorithm':<9} {'reads':<10} {'hold':>4} {'UAVs':>4} {'targets':>7} {'threats':>7} "
        f"{'target speed':>12}  {'old name':<19} safety filter"
    ]
    for name, entry in shipped.items():
        env = entry["env"]
        lines.append(
            f"{name:<25} {entry['algo'].upper():<9} {entry['observation_encoding']:<10} {entry['arrival_radius']:>4g} "
            f"{env['n_uavs']:>4} {env['n_targets'] or env['n_uavs']:>7} {env['n_threats']:>7} "
            f"{env['target_speed']:>12g}  {old_names.get(name, '-'):<19} {entry['safety_filter']}"
        )
    lines += [
        "",
        "reads: the observation encoding its network reads (assignment: a Hungarian solver gives each UAV its target,",
        "stapp_sb3/envs/encoding.py); hold: the radius of its arrival hold (stapp_sb3/arrival.py; 0: none); safety",
        "filter: stapp_sb3/safety.py; UAVs to target speed: the world it was trained on (each training command is in",
        "stapp_sb3/pretrained/manifest.json). An old name still loads, with a warning, until a later release.",
        "Give a name to --policy (e.g. --policy matd3-assign-n5d4 --scenarios public-n5d4).",
    ]
    return "\n".join(lines)


def list_shipped(args: argparse.Namespace) -> int:
    """``--list``: the shipped policies, then the shipped scenario sets (the table of ``stapp scenarios --list``)."""
    from stapp_sb3.cli.scenarios import format_shipped_sets
    from stapp_sb3.envs.scenario import shipped_scenario_sets
    from stapp_sb3.pretrained import ALIASES, manifest

    given = [
        f"--{name}"
        for name in ("policy", "scenarios", "episodes", "out", "mcap")
        if getattr(args, name, None) is not None  # a flag of EvalConfig's not given is absent from args
    ]
    if given:
        raise ValueError(f"--list and {given[0]}: give one of them")
    print("Shipped policies:")
    print(format_shipped_policies(manifest(), ALIASES))
    print("\nShipped scenario sets:")
    print(format_shipped_sets(shipped_scenario_sets()))
    return 0


def run(args: argparse.Namespace) -> int:
    if args.list:
        return list_shipped(args)
    if getattr(args, "policy", None) is None:
        raise ValueError("--policy SPEC: required (or --list)")
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.envs.scenario import load_scenarios
    from stapp_sb3.evaluation import evaluate, evaluate_random, format_summary, scenario_env_config, write_evaluation
    from stapp_sb3.policy import load_policy

    config = eval_config_from_args(args)
    set_torch_threads(config.torch_threads)
    _check_outputs(args, config)
    if args.mcap is not None:
        import stapp_sb3.recording  # noqa: F401  (an MCAP writer that cannot load fails before any work)
    scenario_set = load_scenarios(config.scenarios) if config.scenarios is not None else None
    if scenario_set is not None:
        as_trained = env_as_trained(config, ("sigma", "max_steps"))
        env_config = scenario_env_config(scenario_set, as_trained["sigma"], as_trained["max_steps"])
    else:
        env_config = env_as_trained(config, tuple(ENV_DEFAULTS))
    policy = load_policy(config.policy_spec, raw_env(**env_config), config.seed, config.device, args.arrival_radius)
    result: EvaluationResult
    if scenario_set is not None:
        result = evaluate(policy, scenario_set, env_config, config.policy_spec, config.scenarios)
    elif config.episodes is not None:  # EvalConfig.validate: one of the two
        result = evaluate_random(policy, config.episodes, config.seed, env_config, config.policy_spec)
    print(format_summary(result))
    if args.out is not None:
        write_evaluation(args.out, result)
        print(f"result: {args.out}")
    if args.mcap is not None:
        from stapp_sb3.recording import write_mcap

        metadata = {
            "env_config": result.env_config,
            "policy": config.policy,
            "seed": config.seed,
            "scenarios": config.scenarios,
        }
        write_mcap(args.mcap, result.records, metadata)
        print(f"episodes: {args.mcap}")
    return 0
