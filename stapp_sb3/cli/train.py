"""``stapp train``: train an algorithm on the MUTAPP VecEnv (config: flags, ``--config FILE``, or ``--resume``)."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from stapp_sb3.config import add_config_arguments, config_from_args
from stapp_sb3.training.config import TrainConfig

COMMAND = "train"
HELP = "train MATD3/MADDPG (centralized critics) or SB3's TD3/DDPG (parameter sharing) on the MUTAPP env"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="YAML file of TrainConfig keys, the flags below as n_uavs for --n-uavs (flags override it)",
    )
    parser.add_argument(
        "--preset",
        choices=("paper",),
        help="start from a preset's values (config and flags override them): paper, the STAPP paper's MADDPG as it"
        " ran it (docs/maddpg.md, 'The paper preset')",
    )
    parser.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue a run folder from its newest complete checkpoint (model and replay buffer of one step); "
        "resuming unpickles the folder's model and buffer, which can run code: your own run folders only",
    )
    add_config_arguments(parser, TrainConfig)


def run(args: argparse.Namespace) -> int:
    from stapp_sb3.training.config import resume_config
    from stapp_sb3.training.run import train

    if args.resume:
        if args.config or args.preset:
            raise ValueError("--resume takes the run folder's own config.yaml; drop --config and --preset")
        run_dir = Path(args.resume)
        given = {name: value for name, value in vars(args).items() if name in TrainConfig.__dataclass_fields__}
        config = resume_config(run_dir, given)
        result = train(config, run_dir, resume=True)
    else:
        from stapp_sb3.reproduce import PRESETS

        config = config_from_args(TrainConfig, args, args.config, PRESETS[args.preset] if args.preset else None)
        result = train(config)
    if result.interrupted:
        print(
            f"stopped by {result.interrupted_by} at {result.model.num_timesteps} timesteps; "
            f"checkpoint saved in {result.run_dir}"
        )
        print(f"continue with: stapp train --resume {result.run_dir}")
        return 128 + signal.Signals[result.interrupted_by]  # the shell's code for a process ended by that signal
    if result.eval_history:
        last = result.eval_history[-1]
        print(f"final evaluation: TCR {last['tcr']:.3f}, CPBAA {last['cpbaa']:.4%}, CPBAT {last['cpbat']:.4%}")
    print(f"run folder: {result.run_dir}")
    return 0
