"""The defaults of the Python entry points (``make_vec_env`` + the algorithm classes) against ``stapp train``'s
(``TrainConfig``, ``algorithm_keywords``), read from the code, and the table of docs/maddpg.md that lists where they
differ."""

from __future__ import annotations

import inspect
import re
from pathlib import Path
from typing import Any

import pytest
from gymnasium import spaces
from stable_baselines3 import DDPG, TD3

from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.maddpg import MADDPG, MATD3
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.training import algorithm_keywords
from stapp_sb3.training.config import ENV_FIELDS, TrainConfig
from stapp_sb3.vec import make_vec_env

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Defaults: Python classes and `stapp train`"
CLASSES = {"matd3": MATD3, "maddpg": MADDPG, "td3": TD3, "ddpg": DDPG}
# algorithm_keywords' names of the TrainConfig keys whose names differ
KEYWORDS = {"exploration_noise": "action_noise", "uav_penalty_head": "reward_term_head", "net_arch": "policy_kwargs"}
# TrainConfig keys that are not the algorithm constructor's: the env's, the VecEnv's, torch's and learn()'s
RUN_SETTINGS = (
    "n_envs",
    "num_cpus",
    "observation_encoding",
    "shield",
    "arrival_radius",
    "torch_threads",
    "progress_bar",
    *ENV_FIELDS,
)
TD3_DDPG = ("td3", "ddpg")
LEFT_TO_THE_CLASS = ("policy_gradient",)  # TrainConfig's None: stapp train passes nothing


def every(python: Any, stapp: Any) -> dict[str, tuple[Any, Any]]:
    return dict.fromkeys(CLASSES, (python, stapp))


# The rows of docs/maddpg.md's table: setting (a TrainConfig key) -> {algorithm: (Python default, stapp train's)}
# for the algorithms whose two defaults differ in it; every other setting, and every other algorithm, agrees.
DIFFERENCES: dict[str, dict[str, tuple[Any, Any]]] = {
    "observation_encoding": every("spec", "assignment"),
    "seed": every((None, None), (0, 0)),  # (make_vec_env's, the algorithm's)
    "exploration_noise": every(None, ("NormalActionNoise", [0.0, 0.0], [0.2, 0.2])),
    "uav_penalty_head": {"matd3": (None, ("r2", 30.0))},
    "arrival_radius": every(0.0, 0.07),
    "torch_threads": every(0, 1),
    "verbose": every(0, 1),
    "progress_bar": every(False, True),
    "learning_starts": dict.fromkeys(TD3_DDPG, (100, 5_000)),
    "tau": dict.fromkeys(TD3_DDPG, (0.005, 0.01)),
    "gamma": dict.fromkeys(TD3_DDPG, (0.99, 0.95)),
    "net_arch": dict.fromkeys(TD3_DDPG, ([400, 300], [128, 128])),
}


def settings_of(algo: str) -> list[str]:
    """The TrainConfig keys that ``stapp train --algo algo`` passes on: to the env, the VecEnv, torch, the model and
    ``learn``."""
    setting_of = {keyword: setting for setting, keyword in KEYWORDS.items()}
    return [
        *RUN_SETTINGS,
        *(setting_of.get(keyword, keyword) for keyword in algorithm_keywords(TrainConfig(algo=algo))),
    ]


def comparable(keyword: str, value: Any) -> Any:
    if keyword == "train_freq" and isinstance(value, int):
        return (value, "step")  # SB3 reads an int n as (n, "step")
    if keyword == "action_noise" and value is not None:
        return type(value).__name__, value._mu.tolist(), value._sigma.tolist()
    if keyword == "policy_kwargs":
        return value["net_arch"]
    return value


def python_default(algo: str, setting: str) -> Any:
    """What ``make_vec_env(...)`` + ``CLASSES[algo]("MlpPolicy", venv)`` use for ``setting``."""
    vec = inspect.signature(make_vec_env).parameters
    algorithm = inspect.signature(CLASSES[algo].__init__).parameters
    if setting in ENV_FIELDS:  # make_vec_env passes them to raw_env
        return inspect.signature(raw_env).parameters[setting].default
    if setting == "seed":
        return vec["seed"].default, algorithm["seed"].default
    if setting == "arrival_radius":  # the hold a model flies with: what its ModelRecord holds, 0 if none
        return ModelRecord.of(CLASSES[algo]).arrival_radius
    if setting == "torch_threads":  # 0 (TrainConfig's "torch's default"): neither takes or sets it
        return 0 if "torch_threads" not in {*vec, *algorithm} else None
    if setting == "progress_bar":
        return inspect.signature(CLASSES[algo].learn).parameters["progress_bar"].default
    if setting == "net_arch":
        policy = CLASSES[algo].policy_aliases["MlpPolicy"]
        return policy(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (2,)), lambda _: 1e-3).net_arch
    if setting in vec:
        return vec[setting].default
    keyword = KEYWORDS.get(setting, setting)
    return comparable(keyword, algorithm[keyword].default)


def stapp_default(algo: str, setting: str) -> Any:
    """What ``stapp train --algo algo`` uses for ``setting``."""
    config = TrainConfig(algo=algo)
    keywords = algorithm_keywords(config)
    if setting in RUN_SETTINGS:
        return getattr(config, setting)
    if setting == "seed":  # train() seeds make_vec_env with config.seed
        return config.seed, keywords["seed"]
    keyword = KEYWORDS.get(setting, setting)
    return comparable(keyword, keywords[keyword])


@pytest.mark.parametrize("setting", DIFFERENCES)
def test_each_row_of_the_table_holds(setting):
    for algo, expected in DIFFERENCES[setting].items():
        assert setting in settings_of(algo), algo
        assert (python_default(algo, setting), stapp_default(algo, setting)) == expected, algo


@pytest.mark.parametrize("algo", CLASSES)
def test_the_settings_not_in_the_table_agree(algo):
    config = TrainConfig(algo=algo)
    keywords = algorithm_keywords(config)
    for setting in LEFT_TO_THE_CLASS:
        assert getattr(config, setting) is None and setting not in keywords
    for setting in settings_of(algo):
        if algo not in DIFFERENCES.get(setting, {}):
            assert python_default(algo, setting) == stapp_default(algo, setting), setting


def table_settings() -> list[str]:
    """The first code word of each row's setting cell in docs/maddpg.md's defaults table."""
    text = (ROOT / "docs" / "maddpg.md").read_text(encoding="utf-8")
    section = text.split(f"\n{SECTION}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")][2:]  # past the header and its rule
    return [re.match(r"\| `(\w+)`", row).group(1) for row in rows]  # type: ignore[union-attr]


def test_the_table_lists_exactly_the_settings_that_differ():
    assert sorted(table_settings()) == sorted(DIFFERENCES)
