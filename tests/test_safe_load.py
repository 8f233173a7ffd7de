"""Loading model zips without unpickling: crafted zips are refused and run nothing, real ones fly as SB3 loads them."""

from __future__ import annotations

import base64
import json
import os
import pickle
import shlex
import zipfile
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import TD3
from torch import nn

from stapp_sb3 import MATD3, make_vec_env
from stapp_sb3.cli import main
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.policy import load_policy
from stapp_sb3.safe_load import load_model

SMALL = dict(learning_starts=10, batch_size=8, buffer_size=500, policy_kwargs={"net_arch": [8]}, seed=0)


def _env():
    return make_vec_env(n_envs=2, seed=0, n_uavs=3, max_steps=10)


@pytest.fixture(scope="module", params=[TD3, MATD3], ids=["td3", "matd3"])
def saved(request, tmp_path_factory) -> tuple[type, Path]:
    algorithm = request.param
    path = tmp_path_factory.mktemp("model") / f"{algorithm.__name__.lower()}.zip"
    algorithm("MlpPolicy", _env(), **SMALL).learn(40).save(path)
    return algorithm, path


def _command_payload(marker: Path) -> str:
    """A pickle that runs a shell command (creating ``marker``) when it is unpickled."""

    class Command:
        def __reduce__(self):
            return os.system, (f"touch {shlex.quote(str(marker))}",)

    return base64.b64encode(pickle.dumps(Command(), protocol=2)).decode()


def _rewritten(source: Path, target: Path, data_change=None, member: tuple[str, bytes] | None = None) -> Path:
    """A copy of the zip ``source`` with its ``data`` JSON changed by ``data_change`` or one member replaced."""
    with zipfile.ZipFile(source) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    if data_change is not None:
        data = json.loads(members["data"])
        data_change(data)
        members["data"] = json.dumps(data).encode()
    if member is not None:
        members[member[0]] = member[1]
    with zipfile.ZipFile(target, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return target


def test_a_model_loads_and_predicts_as_sb3_loads_it(saved):
    algorithm, path = saved
    observations = _env().reset()
    safe = load_model(path)
    expected = algorithm.load(path, device="cpu").predict(observations, deterministic=True)[0]
    np.testing.assert_array_equal(safe.predict(observations, deterministic=True)[0], expected)
    assert safe.observation_space == algorithm.load(path).observation_space
    policy = load_policy(f"{algorithm.__name__.lower()}:{path}", raw_env(n_uavs=3, max_steps=10))
    # flown as stapp evaluate flies it (MATD3 through the numpy actor: the same actions to float32 rounding)
    np.testing.assert_allclose(policy.act(observations[:3]), expected[:3], atol=1e-6)


def test_a_pickled_entry_off_the_allow_list_is_refused_and_runs_nothing(saved, tmp_path, capsys):
    algorithm, path = saved
    marker = tmp_path / "ran"
    payload = {":type:": "<class 'builtins.object'>", ":serialized:": _command_payload(marker)}
    evil = _rewritten(path, tmp_path / "evil.zip", lambda data: data.update(evil=payload))
    with pytest.raises(ValueError, match=r"evil\.zip: data key 'evil' is pickled"):
        load_model(evil)
    assert main(["evaluate", "--policy", str(evil), "--episodes", "1", "--max-steps", "10"]) == 2
    error = capsys.readouterr().err
    assert len(error.splitlines()) == 1 and "evil.zip" in error and "'evil'" in error
    assert not marker.exists()
    algorithm.load(evil)  # SB3's own load runs the payload: what the refusal prevents
    assert marker.exists()


@pytest.mark.parametrize("key", ["policy_class", "lr_schedule", "observation_space", "train_freq"])
def test_a_payload_in_a_rebuilt_entry_is_never_unpickled(saved, tmp_path, key):
    algorithm, path = saved
    marker = tmp_path / "ran"
    crafted = _rewritten(
        path, tmp_path / "crafted.zip", lambda data: data[key].update({":serialized:": _command_payload(marker)})
    )
    observations = _env().reset()
    actions = load_model(crafted).predict(observations, deterministic=True)[0]
    assert not marker.exists()
    np.testing.assert_array_equal(actions, load_model(path).predict(observations, deterministic=True)[0])


def test_a_pth_file_holding_more_than_tensors_is_refused(saved, tmp_path):
    _, path = saved
    marker = tmp_path / "ran"
    crafted = _rewritten(
        path, tmp_path / "weights.zip", member=("policy.pth", base64.b64decode(_command_payload(marker)))
    )
    with pytest.raises(
        ValueError, match=r"weights\.zip: policy\.pth is not tensors only, refused by torch\.load\(weights_only=True\)"
    ):
        load_model(crafted)
    assert not marker.exists()


def test_a_policy_kwarg_that_is_a_class_is_refused(tmp_path):
    path = tmp_path / "tanh.zip"
    TD3("MlpPolicy", _env(), **dict(SMALL, policy_kwargs={"net_arch": [8], "activation_fn": nn.Tanh})).save(path)
    with pytest.raises(ValueError, match=r"tanh\.zip: policy_kwargs\['activation_fn'\] is <class 'torch\.nn"):
        load_model(path)


def test_another_policy_class_is_refused(saved, tmp_path):
    _, path = saved

    def rename(data):
        entry = data["policy_class"]
        data["policy_class"] = {
            k: v.replace("Policy.", "Other.") if isinstance(v, str) else v for k, v in entry.items()
        }

    crafted = _rewritten(path, tmp_path / "other.zip", rename)
    with pytest.raises(ValueError, match=r"other\.zip: policy class .*Other"):
        load_model(crafted)


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"not a zip", "not a Stable-Baselines3 model zip"), (None, "not a Stable-Baselines3 model zip")],
)
def test_not_a_model_zip(tmp_path, content, message):
    path = tmp_path / "model.zip"
    if content is None:
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("data", "[1, 2]")
    else:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=rf"model\.zip: {message}"):
        load_model(path)
