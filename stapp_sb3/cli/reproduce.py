"""``stapp reproduce``: the paper's Table 1 (sigma sweep) and scaling study (N = 3, 4, 5), with a budget."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from stapp_sb3.config import config_from_dict, load_yaml
from stapp_sb3.reproduce import reproduce_scaling, reproduce_table1
from stapp_sb3.training import TrainConfig

COMMAND = "reproduce"
HELP = "reproduce the paper's Table 1 (sigma sweep) or its scaling study (N = 3, 4, 5)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("experiment", choices=("table1", "scaling"))
    parser.add_argument(
        "--budget",
        type=int,
        default=60_000,
        help="training timesteps per run (default 60000: minutes; the full study uses 3000000)",
    )
    parser.add_argument("--seeds", type=int, default=3, help="seeds per setting (default 3)")
    parser.add_argument("--config", metavar="FILE", help="TrainConfig YAML the runs start from (default: defaults)")
    parser.add_argument("--out", default="docs/results", help="folder of tables and PNGs (default docs/results)")


def run(args: argparse.Namespace) -> int:
    if args.budget < 1 or args.seeds < 1:
        raise ValueError("--budget and --seeds: expected positive integers")
    base = config_from_dict(TrainConfig, load_yaml(args.config), args.config) if args.config else TrainConfig()
    command = "stapp " + shlex.join(sys.argv[1:]) if sys.argv[0].endswith("stapp") else shlex.join(sys.argv)
    experiment = reproduce_table1 if args.experiment == "table1" else reproduce_scaling
    print(experiment(Path(args.out), args.budget, args.seeds, base, command=command))
    return 0
