"""``EvalConfig``: what ``stapp evaluate`` and ``stapp record`` share to fly a policy (the policy, the layouts, the env
overrides, torch's device and threads), one dataclass for both commands' flags and their checks. It imports nothing
heavy (the CLI builds its flags from it without loading torch)."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

from stapp_sb3.config import flag, option
from stapp_sb3.training.config import EnvOptions

# The env a policy flies when neither a flag nor the policy's model says otherwise: the env's defaults, as
# TrainConfig's env options state them (tests/test_defaults.py holds those to the env's constructor).
ENV_DEFAULTS = {
    name: getattr(EnvOptions, name)
    for name in ("n_uavs", "n_targets", "n_threats", "target_speed", "sigma", "max_steps")
}
# The fields that describe random layouts: a scenario set fixes these itself.
LAYOUT_FIELDS = ("n_uavs", "n_targets", "n_threats", "target_speed")

POLICY_HELP = (
    "random, classical, a shipped name, ALGO:PATH or a model PATH; a model zip is read without unpickling (a file from "
    "anyone can give wrong actions, not run code), a shipped name's zip must match its manifest sha256"
)


@dataclass
class EvalConfig:
    """How ``stapp evaluate`` and ``stapp record`` fly a policy. A None env field is the model's own, as its zip or
    manifest records it, else ``ENV_DEFAULTS``'s. ``policy`` None is not given: ``stapp record`` requires the flag,
    ``stapp evaluate`` unless ``--list``."""

    policy: str | None = option(None, POLICY_HELP, metavar="SPEC", default_help="")
    scenarios: str | None = option(
        None,
        "a stapp-scenarios/1 file, or a shipped set (stapp scenarios --list)",
        metavar="FILE|NAME",
        default_help="",
    )
    episodes: int | None = option(None, "fly N random layouts instead of a scenario set", metavar="N", default_help="")
    seed: int = option(0, "seed of the policy, the env and the random layouts")
    # The env (mutapp_v0 keywords)
    n_uavs: int | None = option(
        None, "UAVs of the random layouts", default_help=f"the model's N, else {ENV_DEFAULTS['n_uavs']}"
    )
    n_targets: int | None = option(
        None, "targets of the random layouts", default_help="the model's, else as many as UAVs"
    )
    n_threats: int | None = option(
        None, "threats of the random layouts", default_help=f"the model's, else {ENV_DEFAULTS['n_threats']}"
    )
    target_speed: float | None = option(
        None, "target speed of the random layouts", default_help=f"the model's, else {ENV_DEFAULTS['target_speed']:g}"
    )
    sigma: float | None = option(
        None,
        "critical-area width of the reward",
        default_help=f"the model's own, as trained; else {ENV_DEFAULTS['sigma']}",
    )
    max_steps: int | None = option(
        None, "steps before truncation", default_help=f"the model's own, as trained; else {ENV_DEFAULTS['max_steps']}"
    )
    # Torch
    device: str = option("cpu", "torch device of a model policy")
    torch_threads: int = option(
        1,
        "torch CPU threads while flying: a decision is a few tiny matmuls, and threads contend on a busy machine"
        " (0: torch's default)",
        metavar="K",
    )

    def validate(self) -> None:
        """The errors both commands give before they fly, each naming its flag (the policy spec and the scenario
        set are checked where they are loaded)."""
        if self.torch_threads < 0:
            raise ValueError(f"--torch-threads: expected an integer >= 0, got {self.torch_threads}")
        if (self.scenarios is None) == (self.episodes is None):
            raise ValueError("give exactly one of --scenarios FILE|NAME and --episodes N")
        if self.episodes is not None and self.episodes < 1:
            raise ValueError(f"--episodes: expected a positive integer, got {self.episodes}")
        if self.scenarios is not None:
            given = [flag(name) for name in LAYOUT_FIELDS if getattr(self, name) is not None]
            if given:
                raise ValueError(f"{given[0]}: only with --episodes (a scenario file sets the counts itself)")

    @property
    def policy_spec(self) -> str:
        """``policy``, which every flight needs."""
        if self.policy is None:
            raise ValueError("--policy SPEC: required")
        return self.policy


def eval_config_from_args(args: argparse.Namespace) -> EvalConfig:
    """The flags given (``add_config_arguments`` leaves the others out of ``args``, argparse has typed them) over the
    defaults, validated."""
    names = {field.name for field in dataclasses.fields(EvalConfig)}
    config = EvalConfig(**{name: value for name, value in vars(args).items() if name in names})
    config.validate()
    return config
