"""Shipped policies: each named in the manifest loads by name and keeps the quality measured when it was shipped."""

from __future__ import annotations

import pytest

from stapp_sb3.envs import load_scenarios
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.evaluation import evaluate, scenario_env_config
from stapp_sb3.policy import load_policy, shipped_policies
from stapp_sb3.pretrained import manifest

# Shipped name -> (public scenario set, least TCR, most CPBAA, most CPBAT): the measured TCR at shipping minus a
# margin for float differences, and the collision targets of issue 4 where the policy meets them at shipping.
EXPECTED = {
    "maddpg-n3d2": ("public-n3d2.json", 0.98, 0.0010, 0.0020),
    "maddpg-n3d2-moving": ("public-n3d2-moving.json", 0.95, 1.0, 1.0),
}


def test_manifest_lists_every_shipped_zip():
    entries = manifest()
    assert set(entries) == set(shipped_policies()) >= set(EXPECTED)
    for name, entry in entries.items():
        assert entry["file"] == f"{name}.zip" and entry["train_command"].startswith("stapp train")
        assert entry["seed"] is not None and entry["wall_seconds"] > 0 and entry["git_revision"]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_shipped_policy_quality(shared_dir, name):
    scenario_file, minimum_tcr, most_cpbaa, most_cpbat = EXPECTED[name]
    scenarios = load_scenarios(shared_dir / "scenarios" / scenario_file)
    env_config = scenario_env_config(scenarios)
    policy = load_policy(name, raw_env(**env_config))
    result = evaluate(policy, scenarios, env_config)
    assert result.summary["tcr"] >= minimum_tcr
    assert result.summary["cpbaa"] <= most_cpbaa and result.summary["cpbat"] <= most_cpbat


def test_a_model_for_another_world_is_refused():
    with pytest.raises(
        ValueError, match="trained for 3 UAVs, assignment-encoded observations of size 25, but this env has 5 UAVs"
    ):
        load_policy("maddpg-n3d2", raw_env(n_uavs=5, n_threats=4))
