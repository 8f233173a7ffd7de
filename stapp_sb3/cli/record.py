"""``stapp record``: fly a policy on a scenario file and write the episodes to an MCAP file for Foxglove."""

from __future__ import annotations

import argparse

from stapp_sb3.cli._flight_options import env_as_trained, set_torch_threads
from stapp_sb3.config import add_config_arguments
from stapp_sb3.eval_config import LAYOUT_FIELDS, EvalConfig, eval_config_from_args

COMMAND = "record"
HELP = "fly a policy on scenarios and write the episodes to an MCAP file (open it in Foxglove, or stapp replay)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser, EvalConfig, "flight options (EvalConfig, shared with stapp evaluate)", ("policy",))
    parser.add_argument("--out", required=True, metavar="OUT.mcap", help="the MCAP file to write")
    parser.add_argument("--first", type=int, metavar="N", help="record the first N scenarios of the set (default: all)")


def run(args: argparse.Namespace) -> int:
    from stapp_sb3.recording.writer import record_scenarios

    config = eval_config_from_args(args)
    set_torch_threads(config.torch_threads)
    env = env_as_trained(config, ("sigma", "max_steps", *(LAYOUT_FIELDS if config.scenarios is None else ())))
    records = record_scenarios(
        args.out,
        config.policy_spec,
        config.scenarios,
        args.first,
        config.seed,
        config.device,
        env["sigma"],
        env["max_steps"],
        random_layouts=config.episodes,
        counts={key: env[key] for key in LAYOUT_FIELDS if key in env},
    )
    completed = sum(record.completed for record in records)
    steps = sum(record.steps for record in records)
    print(f"wrote {args.out}: {len(records)} episodes ({completed} completed), {steps} steps")
    return 0
