"""ModelRecord: what a model's zip records of the env it was trained on and how it flies, written and read in one
place, through SB3's save and the project's loader that unpickles nothing."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from stable_baselines3 import TD3

from stapp_sb3 import MATD3, make_vec_env
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.policy import ModelPolicy, load_policy, recorded_env_config
from stapp_sb3.safe_load import load_model
from stapp_sb3.safety import SafetyFilter

SMALL = {"learning_starts": 10, "batch_size": 8, "buffer_size": 100, "policy_kwargs": {"net_arch": [8]}}


@pytest.mark.parametrize("algorithm", [MATD3, TD3])
def test_a_record_survives_save_and_the_safe_load_and_decides_the_flight(tmp_path, algorithm):
    model = algorithm("MlpPolicy", make_vec_env(1, seed=0, observation_encoding="assignment"), **SMALL)
    record = ModelRecord({"n_uavs": 3, "sigma": 0.2, "max_steps": 40}, "assignment", 0.05, True)
    record.attach(model)
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        data = json.loads(archive.read("data"))
    assert ModelRecord.from_data(data) == record  # plain JSON in the zip's data, one key per field
    assert ModelRecord.of(load_model(tmp_path / "model.zip")) == record
    policy = load_policy(str(tmp_path / "model.zip"), raw_env())
    assert isinstance(policy, SafetyFilter)
    assert policy.policy.encoding.name == "assignment" and policy.policy.arrival.radius == pytest.approx(0.05)
    assert recorded_env_config(str(tmp_path / "model.zip")) == {"n_uavs": 3, "sigma": 0.2, "max_steps": 40}


def test_a_zip_without_a_record_flies_the_spec_observations_alone(tmp_path):
    TD3("MlpPolicy", make_vec_env(1, seed=0), **SMALL).save(tmp_path / "plain.zip")  # SB3's own, nothing added
    assert ModelRecord.of(load_model(tmp_path / "plain.zip")) == ModelRecord()
    policy = load_policy(str(tmp_path / "plain.zip"), raw_env())
    assert policy.encoding is None and policy.arrival is None and not isinstance(policy, SafetyFilter)
    assert recorded_env_config(str(tmp_path / "plain.zip")) == {}


def test_replace_and_attach_leave_the_original_and_copy_the_env(tmp_path):
    record = ModelRecord({"n_uavs": 3})
    changed = record.replace(safety_filter=True)
    assert (record.safety_filter, changed.safety_filter) == (False, True)
    model = MATD3("MlpPolicy", make_vec_env(1, seed=0), **SMALL)
    changed.attach(model)
    model.env_config["n_uavs"] = 5  # the model's copy, not the record's
    assert record.env_config == {"n_uavs": 3} and ModelRecord.of(model).env_config == {"n_uavs": 5}


def test_a_matd3_flies_through_the_numpy_actor_with_the_actions_of_predict():
    """ModelPolicy decides with stapp_sb3.maddpg.fast.NumpyActor where it applies (an MlpPolicy on the CPU); the
    actions are predict's."""
    env = raw_env()
    model = MATD3("MlpPolicy", make_vec_env(1, seed=0), **SMALL)
    observations, _ = env.reset(seed=4)
    rows = np.stack(list(observations.values()))
    flown = ModelPolicy(model, "matd3")
    assert flown.predict.__qualname__ == "NumpyActor.predict"
    np.testing.assert_allclose(flown.act(rows), model.predict(rows, deterministic=True)[0], atol=1e-6)
    td3 = TD3("MlpPolicy", make_vec_env(1, seed=0), **SMALL)
    assert ModelPolicy(td3, "td3").predict == td3.predict  # SB3's own policies: their predict
