"""What the subcommands that fly a policy (evaluate, record) do with their shared options, ``EvalConfig``: torch's
threads, and the env a model flies on (modules named ``_*`` are not subcommands)."""

from __future__ import annotations

import sys
from typing import Any

from stapp_sb3.eval_config import ENV_DEFAULTS, EvalConfig


def set_torch_threads(threads: int) -> None:
    """Torch's CPU threads for this process (0: leave torch's default; ``EvalConfig.validate`` refuses fewer); torch
    is loaded only here."""
    if threads:
        import torch

        torch.set_num_threads(threads)


def env_as_trained(config: EvalConfig, keys: tuple[str, ...]) -> dict[str, Any]:
    """``keys`` of the env: a flag given, else what the policy's model was trained on (its zip or manifest records it),
    else ``ENV_DEFAULTS``; the values taken from the model are named on the terminal."""
    from stapp_sb3.policy import recorded_env_config

    recorded = recorded_env_config(config.policy_spec)
    values, taken = {}, []
    for key in keys:
        if getattr(config, key) is not None:
            values[key] = getattr(config, key)
        elif key in recorded:
            values[key] = recorded[key]
            taken.append(f"{key} {recorded[key]}")
        else:
            values[key] = ENV_DEFAULTS[key]
    if taken:
        print(f"{config.policy_spec}: {', '.join(taken)}, as it was trained (flags override)", file=sys.stderr)
    return values
