"""Shipped policies: each named in the manifest loads by name (its old name too) and keeps the quality measured when
it was shipped; ``stapp evaluate --list`` lists them."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

from stapp_sb3.envs import load_scenarios
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import shipped_scenario_sets
from stapp_sb3.evaluation import evaluate, scenario_env_config
from stapp_sb3.policy import load_policy, recorded_env_config, shipped_policies
from stapp_sb3.pretrained import ALIASES, PRETRAINED_DIR, manifest, verified_model_file
from stapp_sb3.safe_load import file_sha256

# Shipped name -> (public scenario set, least TCR, most CPBAA, most CPBAT, largest distance ratio): the targets of
# issue 4, which every shipped hybrid policy meets on its public set (TCR: the target, or the measured TCR at shipping
# minus one episode where that is higher; the moving set has no distance ratio).
EXPECTED = {
    "matd3-assign-n3d2": ("public-n3d2.json", 0.99, 0.0010, 0.0020, 1.15),
    "matd3-assign-n3d2-moving": ("public-n3d2-moving.json", 0.99, 0.0020, 0.0090, None),
    "matd3-assign-n5d4": ("public-n5d4.json", 0.96, 0.0020, 0.0030, 1.25),
    "td3-assign-n5d4": ("public-n5d4.json", 0.95, 0.0020, 0.0030, 1.25),
    # The learned joint policies (joint-n5d4 and joint-n10d4 one model): what they measured at shipping, not yet issue
    # #30's targets (docs/results/joint.md); evaluation is deterministic, so these guard against a change in flight.
    "joint-n3d2": ("public-n3d2.json", 0.99, 0.0018, 0.0024, 1.19),
    "joint-n5d4": ("public-n5d4.json", 0.98, 0.0046, 0.0098, 1.23),
    "joint-n10d4": ("public-n10d4.json", 0.89, 0.0079, 0.0016, 1.44),
}


def test_manifest_lists_every_shipped_zip():
    entries = manifest()
    assert set(entries) == set(shipped_policies()) >= set(EXPECTED)
    for name, entry in entries.items():
        assert entry["file"] == f"{name}.zip" and entry["train_command"].startswith("stapp train")
        assert entry["seed"] is not None and entry["wall_seconds"] > 0 and entry["git_revision"]
        assert entry["sha256"] == file_sha256(PRETRAINED_DIR / entry["file"]), name


@pytest.mark.parametrize("name", sorted(manifest()))
def test_every_shipped_name_loads_its_verified_file(name):
    assert verified_model_file(name) == PRETRAINED_DIR / f"{name}.zip"
    behind_filter = manifest()[name]["safety_filter"] != "none"  # the hybrids; the joint policy flies alone
    expected = f"{name}+shield" if behind_filter else name
    assert load_policy(name, raw_env(**recorded_env_config(name))).name == expected


def test_old_names_are_aliases_of_current_ones():
    assert set(ALIASES.values()) <= set(manifest()) and not set(ALIASES) & set(manifest())
    assert ALIASES == {
        "maddpg-n3d2": "matd3-assign-n3d2",
        "maddpg-n3d2-moving": "matd3-assign-n3d2-moving",
        "maddpg-n5d4": "matd3-assign-n5d4",
        "td3-n5d4": "td3-assign-n5d4",
    }


@pytest.mark.parametrize("old", sorted(ALIASES))
def test_an_old_name_loads_the_same_model_with_a_one_line_notice(old):
    new = ALIASES[old]
    env = raw_env(**recorded_env_config(new))
    with pytest.warns(FutureWarning) as notices:
        old_policy = load_policy(old, env)
    (notice,) = notices
    message = str(notice.message)
    assert message.startswith(f"{old} is now {new} (") and "\n" not in message
    assert message.endswith("); the old name will go in a later release")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the current name loads without a notice
        new_policy = load_policy(new, env)
    assert verified_model_file(new) == PRETRAINED_DIR / f"{new}.zip"
    observations, _ = env.reset(seed=3)
    stacked = np.stack([observations[agent] for agent in env.agents])
    np.testing.assert_array_equal(old_policy.act(stacked), new_policy.act(stacked))


def test_the_notice_says_what_the_policy_flies():
    with pytest.warns(FutureWarning) as notices:
        load_policy("maddpg-n3d2", raw_env(n_uavs=3, n_threats=2))
    assert str(notices[0].message) == (
        "maddpg-n3d2 is now matd3-assign-n3d2 (MATD3 on the assignment encoding, arrival hold, safety filter); the old"
        " name will go in a later release"
    )


def test_stapp_prints_the_notice_as_one_line():
    argv = ["evaluate", "--policy", "td3-n5d4", "--episodes", "1"]
    code = f"from stapp_sb3.cli import main; raise SystemExit(main({argv!r}))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    notices = [line for line in done.stderr.splitlines() if "is now" in line]
    assert notices == [
        "stapp evaluate: warning: td3-n5d4 is now td3-assign-n5d4 (TD3 on the assignment encoding, arrival hold, safety"
        " filter); the old name will go in a later release"
    ]


def test_an_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match="no such model file or policy name") as error:
        load_policy("maddpg-n9d9", raw_env())
    known = str(error.value).partition("known names: ")[2]
    assert set(known.rstrip(")").split(", ")) == {"random", "classical", *manifest()}


def test_evaluate_list_prints_every_policy_its_old_name_and_every_set(capsys):
    from stapp_sb3.cli import main

    assert main(["evaluate", "--list"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.strip()}
    for old, new in ALIASES.items():
        assert rows[new][1:4] == [manifest()[new]["algo"].upper(), "assignment", "0.07"] and old in rows[new]
    assert set(manifest()) <= set(rows) and set(shipped_scenario_sets()) <= set(rows)
    assert main(["evaluate", "--list", "--policy", "classical"]) == 2
    assert main(["evaluate", "--episodes", "1"]) == 2
    assert "--policy SPEC: required (or --list)" in capsys.readouterr().err


def test_evaluate_list_loads_no_torch():
    code = "import sys; from stapp_sb3.cli import main; main(['evaluate', '--list']); print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.splitlines()[-1] == "False"


@pytest.fixture
def pretrained_copy(tmp_path, monkeypatch):
    """The shipped matd3-assign-n3d2 and its manifest, copied to a folder that stands in for stapp_sb3/pretrained."""
    import stapp_sb3.policy
    import stapp_sb3.pretrained

    shutil.copyfile(PRETRAINED_DIR / "matd3-assign-n3d2.zip", tmp_path / "matd3-assign-n3d2.zip")
    (tmp_path / "manifest.json").write_text(json.dumps({"matd3-assign-n3d2": manifest()["matd3-assign-n3d2"]}))
    for module in (stapp_sb3.policy, stapp_sb3.pretrained):
        monkeypatch.setattr(module, "PRETRAINED_DIR", tmp_path)
    monkeypatch.setattr(stapp_sb3.pretrained, "MANIFEST", tmp_path / "manifest.json")
    return tmp_path


def test_a_tampered_shipped_zip_is_refused(pretrained_copy):
    env = raw_env(n_uavs=3, n_threats=2)
    load_policy("matd3-assign-n3d2", env)  # the untouched copy passes its sha256
    zip_file = pretrained_copy / "matd3-assign-n3d2.zip"
    data = bytearray(zip_file.read_bytes())
    data[len(data) // 2] ^= 0x01
    zip_file.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"matd3-assign-n3d2\.zip: sha256 [0-9a-f]{64} differs from the [0-9a-f]{64}"):
        load_policy("matd3-assign-n3d2", env)


def test_a_shipped_zip_without_a_recorded_sha256_is_refused(pretrained_copy):
    entry = {key: value for key, value in manifest()["matd3-assign-n3d2"].items() if key != "sha256"}
    (pretrained_copy / "manifest.json").write_text(json.dumps({"matd3-assign-n3d2": entry}))
    with pytest.raises(ValueError, match="records no sha256 for 'matd3-assign-n3d2'"):
        load_policy("matd3-assign-n3d2", raw_env(n_uavs=3, n_threats=2))


@pytest.fixture
def one_torch_thread():
    """As ``stapp evaluate`` flies (``--torch-threads 1``): on other thread counts a matmul sums in another order, and
    the joint policy's trajectories part after a few rounding steps."""
    import torch as th

    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_shipped_policy_quality(scenario_dir, name, one_torch_thread):
    scenario_file, minimum_tcr, most_cpbaa, most_cpbat, largest_ratio = EXPECTED[name]
    scenarios = load_scenarios(scenario_dir / scenario_file)
    env_config = scenario_env_config(scenarios)
    policy = load_policy(name, raw_env(**env_config))
    result = evaluate(policy, scenarios, env_config)
    assert result.summary["tcr"] >= minimum_tcr
    assert result.summary["cpbaa"] <= most_cpbaa and result.summary["cpbat"] <= most_cpbat
    if largest_ratio is not None:
        assert result.summary["distance_ratio"] <= largest_ratio


def test_a_parameter_shared_policy_flies_twice_as_many_uavs():
    scenarios = load_scenarios("public-n10d4")
    env_config = scenario_env_config(scenarios)
    result = evaluate(load_policy("td3-assign-n5d4", raw_env(**env_config)), scenarios, env_config)
    assert result.summary["tcr"] >= 0.95 and result.summary["cpbaa"] <= 0.0020


def test_a_model_for_another_world_is_refused():
    with pytest.raises(
        ValueError, match="trained for 3 UAVs, assignment-encoded observations of size 25, but this env has 5 UAVs"
    ):
        load_policy("matd3-assign-n3d2", raw_env(n_uavs=5, n_threats=4))


def test_ship_writes_the_model_and_its_manifest_entry(tmp_path, monkeypatch):
    from stapp_sb3.config import config_from_dict
    from stapp_sb3.safety import SafetyFilter
    from stapp_sb3.training import TrainConfig, train
    from stapp_sb3.training import ship as ship_module

    config = config_from_dict(
        TrainConfig,
        dict(
            algo="matd3",
            n_envs=2,
            total_timesteps=300,
            learning_starts=60,
            batch_size=16,
            net_arch=[8],
            eval_freq=0,
            checkpoint_freq=0,
            max_steps=5,
            buffer_size=1000,
            log_dir=str(tmp_path / "runs"),
            progress_bar=False,
            verbose=0,
            device="cpu",
        ),
    )
    run_dir = train(config).run_dir
    monkeypatch.setattr(ship_module, "PRETRAINED_DIR", tmp_path)
    monkeypatch.setattr(ship_module, "MANIFEST", tmp_path / "manifest.json")
    monkeypatch.setattr(ship_module, "manifest", lambda: {})
    entry = ship_module.ship(run_dir, "tiny", "final_model.zip", safety_filter=True, notes="a test")
    assert entry["safety_filter"] == "added at shipping" and entry["observation_encoding"] == "assignment"
    assert "--total-timesteps 300" in entry["train_command"] and entry["notes"] == "a test"
    assert json.loads((tmp_path / "manifest.json").read_text())["tiny"] == entry
    assert entry["sha256"] == file_sha256(tmp_path / "tiny.zip")
    assert isinstance(load_policy(f"matd3:{tmp_path / 'tiny.zip'}", raw_env()), SafetyFilter)
    assert not isinstance(load_policy(f"matd3:{run_dir / 'final_model.zip'}", raw_env()), SafetyFilter)
