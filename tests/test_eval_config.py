"""``EvalConfig``: the flags ``stapp evaluate`` and ``stapp record`` share, and their checks."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from stapp_sb3.cli import evaluate, main, record
from stapp_sb3.config import flag
from stapp_sb3.eval_config import EvalConfig

FLAGS = {
    evaluate: {"--list", "--arrival-radius", "--out", "--mcap"},
    record: {"--out", "--first"},
}
SHARED = {
    "--policy",
    "--scenarios",
    "--episodes",
    "--seed",
    "--n-uavs",
    "--n-targets",
    "--n-threats",
    "--target-speed",
    "--sigma",
    "--max-steps",
    "--device",
    "--torch-threads",
}


def _actions(command) -> dict[str, argparse.Action]:
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return {action.dest: action for action in parser._actions if action.dest != "help"}


@pytest.mark.parametrize("command", [evaluate, record])
def test_each_field_is_a_flag_of_both_commands_with_its_help(command):
    actions = _actions(command)
    for field in dataclasses.fields(EvalConfig):
        action = actions[field.name]
        assert action.option_strings == [flag(field.name)]
        assert action.help is not None and action.help.startswith(field.metadata["help"])
        assert action.default is argparse.SUPPRESS  # a flag not given is the field's default
    flags = {option for action in actions.values() for option in action.option_strings}
    assert flags == SHARED | FLAGS[command]  # the commands' flags as before EvalConfig


def test_record_requires_policy_and_evaluate_does_not():
    assert _actions(record)["policy"].required and not _actions(evaluate)["policy"].required


@pytest.mark.parametrize(
    "values, message",
    [
        ({"episodes": 2, "torch_threads": -1}, "--torch-threads: expected an integer >= 0, got -1"),
        ({}, "give exactly one of --scenarios FILE|NAME and --episodes N"),
        ({"scenarios": "a.json", "episodes": 2}, "give exactly one of --scenarios FILE|NAME and --episodes N"),
        ({"episodes": 0}, "--episodes: expected a positive integer, got 0"),
        ({"scenarios": "a.json", "target_speed": 0.1}, "--target-speed: only with --episodes"),
    ],
)
def test_validate_names_the_flag(values, message):
    with pytest.raises(ValueError, match=message):
        EvalConfig(policy="random", **values).validate()
    EvalConfig(policy="random", episodes=2).validate()


def test_policy_spec_needs_a_policy():
    assert EvalConfig(policy="classical").policy_spec == "classical"
    with pytest.raises(ValueError, match="--policy SPEC: required"):
        _ = EvalConfig().policy_spec


@pytest.mark.parametrize("command", ["evaluate", "record"])
def test_both_commands_refuse_layout_counts_with_a_set(command, tmp_path, capsys):
    argv = [command, "--policy", "random", "--scenarios", "a.json", "--n-uavs", "4", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    assert "--n-uavs: only with --episodes" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
