"""stapp train: config schema, tiny runs of every algorithm, determinism, resume, timeouts in the replay buffer."""

from __future__ import annotations

import base64
import importlib.util
import json
import re
import signal
import subprocess
import sys
import warnings
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from stable_baselines3 import TD3

from stapp_sb3 import mutapp_v0, training
from stapp_sb3.cli import main
from stapp_sb3.config import config_from_dict, save_yaml
from stapp_sb3.envs.encoding import AssignmentEncoding
from stapp_sb3.evaluation import evaluate_random
from stapp_sb3.policy import RandomPolicy, load_policy
from stapp_sb3.safety import SafetyFilter
from stapp_sb3.training import TrainConfig, latest_checkpoint, load_train_config, resume_config, train
from stapp_sb3.training.checkpoints import checkpoint_step
from stapp_sb3.vec import make_vec_env


def tiny_config(tmp_path, **overrides) -> TrainConfig:
    values = dict(
        algo="td3",
        n_envs=2,
        total_timesteps=600,
        learning_starts=120,
        batch_size=32,
        net_arch=[16, 16],
        eval_freq=300,
        eval_episodes=3,
        checkpoint_freq=0,
        max_steps=10,
        buffer_size=5_000,
        log_dir=str(tmp_path),
        progress_bar=False,
        verbose=0,
        device="cpu",
    )
    values.update(overrides)
    return config_from_dict(TrainConfig, values)


@pytest.mark.parametrize("algo", ["td3", "ddpg", "maddpg", "matd3"])
def test_tiny_run_writes_the_run_folder(tmp_path, algo):
    result = train(tiny_config(tmp_path, algo=algo))
    run_dir = result.run_dir
    assert run_dir.name.startswith(f"mutapp_n3d2__{algo}__0__")
    for name in ("config.yaml", "hyperparameters.md", "progress.csv", "final_model.zip", "best_model.zip"):
        assert (run_dir / name).is_file(), name
    assert list((run_dir / "checkpoints").glob("model_*_steps.zip"))
    assert [entry["timesteps"] for entry in result.eval_history] == [300, 600]
    assert set(result.eval_history[0]) >= {"tcr", "cpbaa", "cpbat", "mean_reward"}
    assert "eval/tcr" in (run_dir / "progress.csv").read_text().splitlines()[0]
    assert load_train_config(run_dir / "config.yaml") == tiny_config(tmp_path, algo=algo)


@pytest.mark.parametrize(("algo", "actor_agent_index"), [("td3", False), ("matd3", False), ("maddpg", True)])
def test_a_model_trained_on_the_assignment_encoding_keeps_it(tmp_path, algo, actor_agent_index):
    result = train(tiny_config(tmp_path, algo=algo, observation_encoding="assignment", n_uavs=4, n_threats=1))
    env = mutapp_v0.raw_env(n_uavs=4, n_threats=1)
    policy = load_policy(f"{algo}:{result.run_dir / 'final_model.zip'}", env)
    assert isinstance(policy.encoding, AssignmentEncoding)
    observations, _ = env.reset(seed=2)
    rows = np.stack(list(observations.values()))
    expected, _ = result.model.predict(AssignmentEncoding.for_env(env).encode(rows), deterministic=True)
    np.testing.assert_allclose(policy.act(rows), expected, atol=1e-6)
    other_world = mutapp_v0.raw_env(n_uavs=3, n_threats=2)
    if actor_agent_index:  # one one-hot UAV index per UAV: bound to its number of UAVs
        with pytest.raises(ValueError, match="4 UAVs, assignment-encoded observations of size 25, but this env has 3"):
            load_policy(f"{algo}:{result.run_dir / 'final_model.zip'}", other_world)
    else:  # the encoding's size does not depend on N: an actor without the index flies any number of UAVs
        observations, _ = other_world.reset(seed=2)
        actions = load_policy(f"{algo}:{result.run_dir / 'final_model.zip'}", other_world).act(
            np.stack(list(observations.values()))
        )
        assert actions.shape == (3, 2)


def test_a_model_trained_behind_the_shield_flies_behind_it(tmp_path):
    result = train(tiny_config(tmp_path, algo="matd3", shield=True))
    policy = load_policy(f"matd3:{result.run_dir / 'best_model.zip'}", mutapp_v0.raw_env())
    assert isinstance(policy, SafetyFilter) and policy.policy.name.endswith("best_model.zip")
    assert result.eval_history and all(entry["cpbat"] == 0 for entry in result.eval_history)


def test_a_resumed_run_s_time_limit_counts_its_earlier_segments(tmp_path):
    first = train(tiny_config(tmp_path, total_timesteps=300, eval_freq=0))
    info_path = first.run_dir / "run_info.json"
    info = json.loads(info_path.read_text())
    info_path.write_text(json.dumps({**info, "wall_seconds": 100.0}))  # as if its first segment had trained 100 s
    spent = train(resume_config(first.run_dir, {"total_timesteps": 600, "time_limit": 60.0}), first.run_dir, True)
    assert spent.model.num_timesteps <= 300 + 2 * 3  # out of time at its first step: one vector step, 2 x 3 rows
    more = train(resume_config(first.run_dir, {"total_timesteps": 600, "time_limit": 1000.0}), first.run_dir, True)
    assert more.model.num_timesteps >= 600


def test_a_config_of_an_earlier_version_loads_with_its_retired_keys_at_their_inert_values(tmp_path):
    """A paper run's config.yaml written before the options were retired resumes as the same run; at another value
    a retired key is refused, since the run would not be the one recorded."""
    first = train(tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0))
    path = first.run_dir / "config.yaml"
    old, trained_with = yaml.safe_load(path.read_text()), load_train_config(path)
    retired = {"reward_mode": "mixed", "uav_penalty_weight": 1.0, "hold_in_training": False, "actor_agent_index": None}
    path.write_text(yaml.safe_dump({**old, **retired}))
    assert load_train_config(path) == trained_with
    resumed = train(resume_config(first.run_dir, {"total_timesteps": 600}), first.run_dir, resume=True)
    assert resumed.model.num_timesteps >= 600
    assert "hold_in_training" not in yaml.safe_load(path.read_text())  # rewritten at resume, without them
    path.write_text(yaml.safe_dump({**old, "hold_in_training": True}))
    with pytest.raises(ValueError, match=r"config.yaml: 'hold_in_training' was retired \(.*\); only False"):
        resume_config(first.run_dir)


def test_default_logging_writes_tensorboard_events(tmp_path, capsys):
    result = train(tiny_config(tmp_path, verbose=1, eval_freq=0))  # stdout, csv and tensorboard, as by default
    assert list(result.run_dir.glob("events.out.tfevents.*"))
    assert "|param|value|" in capsys.readouterr().out  # the hyperparameter table, logged at start


def test_evaluation_episodes_recorded_to_mcap(tmp_path):
    from stapp_sb3.recording import read_mcap

    result = train(tiny_config(tmp_path, mcap_every=2, mcap_episodes=2))
    (recording,) = (result.run_dir / "episodes").glob("*.mcap")
    assert recording.name == "eval_600.mcap" and len(read_mcap(recording)) == 2


def test_same_seed_same_run(tmp_path):
    first = train(tiny_config(tmp_path / "a", algo="matd3"))
    second = train(tiny_config(tmp_path / "b", algo="matd3"))
    third = train(tiny_config(tmp_path / "c", algo="matd3", seed=1))
    clocks = ("time", "wall_seconds")
    strip = [{k: v for k, v in entry.items() if k not in clocks} for entry in first.eval_history]
    assert strip == [{k: v for k, v in entry.items() if k not in clocks} for entry in second.eval_history]
    observations = make_vec_env(2, seed=3, observation_encoding="assignment").reset()
    first_actions = first.model.predict(observations, deterministic=True)[0]
    np.testing.assert_array_equal(first_actions, second.model.predict(observations, deterministic=True)[0])
    assert not np.allclose(first_actions, third.model.predict(observations, deterministic=True)[0])


def test_resume_continues_the_step_counter(tmp_path):
    config = tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0)
    first = train(config)
    assert (
        first.model.num_timesteps == 300 and (first.run_dir / "checkpoints" / "replay_buffer_300_steps.pkl").is_file()
    )
    code = main(["train", "--resume", str(first.run_dir), "--total-timesteps", "600"])
    assert code == 0
    assert latest_checkpoint(first.run_dir).model.name == "model_600_steps.zip"
    assert (first.run_dir / "progress_until_300.csv").is_file()
    assert load_train_config(first.run_dir / "config.yaml").total_timesteps == 600
    info = json.loads((first.run_dir / "run_info.json").read_text())
    assert info["timesteps"] == 600 and len(info["resumed_at_revisions"]) == 1 and "git_revision" in info


def test_resume_applies_overridden_hyperparameters(tmp_path):
    first = train(tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0))
    assert first.model.policy_gradient == "joint"  # the config's None: MATD3's own default
    overrides = ["--learning-rate", "0.0002", "--critic-learning-rate", "0.0005", "--exploration-noise", "0.05"]
    changed = {"learning_rate": 2e-4, "critic_learning_rate": 5e-4, "exploration_noise": 0.05}
    resumed = train(
        load_train_config(
            first.run_dir / "config.yaml", {"total_timesteps": 600, **changed, "policy_gradient": "replayed"}
        ),
        first.run_dir,
        resume=True,
    ).model
    assert resumed.policy_gradient == "replayed"
    assert resumed.actor.optimizer.param_groups[0]["lr"] == pytest.approx(2e-4)
    assert resumed.critic.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert resumed.action_noise._noises[0]._sigma == pytest.approx([0.05, 0.05])  # SB3 vectorizes it over rows
    assert main(["train", "--resume", str(first.run_dir), "--total-timesteps", "900", *overrides]) == 0


def test_resume_applies_an_override_the_checkpoint_has_no_key_for(tmp_path):
    """A checkpoint of an older version lacks the newer keys (policy_gradient before 0.2.2); overrides still apply."""
    first = train(tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0))
    data = _checkpoint_data(first.run_dir)
    del data["policy_gradient"]
    _rewrite_checkpoint_data(first.run_dir, data)
    config = load_train_config(first.run_dir / "config.yaml", {"total_timesteps": 600, "policy_gradient": "replayed"})
    assert train(config, first.run_dir, resume=True).model.policy_gradient == "replayed"


def test_resume_does_not_unpickle_what_the_config_overrides(tmp_path, monkeypatch):
    """A checkpoint of an older version pickled its action noise as a class that is gone (0.2.1's
    RowsNormalActionNoise): the resumed run takes the config's noise, and SB3 does not try the pickle."""
    import pickle

    from stapp_sb3.maddpg import maddpg as maddpg_module

    first = train(tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0))

    class RowsNormalActionNoise:  # pickled by reference to a module attribute that is then removed
        pass

    RowsNormalActionNoise.__module__ = maddpg_module.__name__
    RowsNormalActionNoise.__qualname__ = "RowsNormalActionNoise"
    monkeypatch.setattr(maddpg_module, "RowsNormalActionNoise", RowsNormalActionNoise, raising=False)
    gone = base64.b64encode(pickle.dumps(RowsNormalActionNoise())).decode()
    monkeypatch.delattr(maddpg_module, "RowsNormalActionNoise")
    data = _checkpoint_data(first.run_dir)
    data["action_noise"] = {":type:": "<class 'RowsNormalActionNoise'>", ":serialized:": gone}
    _rewrite_checkpoint_data(first.run_dir, data)
    config = load_train_config(first.run_dir / "config.yaml", {"total_timesteps": 600, "exploration_noise": 0.07})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3 warns "Could not deserialize object" when it tries and fails
        model = train(config, first.run_dir, resume=True).model
    assert model.action_noise._noises[0]._sigma == pytest.approx([0.07, 0.07])


def _checkpoint_data(run_dir: Path) -> dict:
    with zipfile.ZipFile(latest_checkpoint(run_dir).model) as archive:
        return json.loads(archive.read("data"))


def _rewrite_checkpoint_data(run_dir: Path, data: dict) -> None:
    """The newest checkpoint with its ``data`` entry (SB3's JSON of the model's attributes) replaced."""
    checkpoint = latest_checkpoint(run_dir).model
    with zipfile.ZipFile(checkpoint) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(checkpoint, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def test_resume_refuses_another_observation_encoding(tmp_path):
    first = train(tiny_config(tmp_path, algo="matd3", total_timesteps=300, eval_freq=0))
    before = sorted(path.name for path in first.run_dir.iterdir())
    with pytest.raises(ValueError, match="observation_encoding: .* was trained on 'assignment', not 'spec'"):
        spec_config = load_train_config(
            first.run_dir / "config.yaml", {"observation_encoding": "spec", "arrival_radius": 0}
        )
        train(spec_config, first.run_dir, True)
    assert sorted(path.name for path in first.run_dir.iterdir()) == before


def test_interrupt_saves_a_checkpoint(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    class Interrupt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 240:
                raise KeyboardInterrupt
            return True

    result = train(tiny_config(tmp_path, eval_freq=0), extra_callbacks=[Interrupt()])
    assert result.interrupted and latest_checkpoint(result.run_dir).model.name == "model_240_steps.zip"
    assert not (result.run_dir / "final_model.zip").exists()


# Kills and interrupted writes (docs/reliability.md). A child process trains a tiny config, patched to signal
# itself at a chosen step or in the middle of a write; the test then resumes the run in this process.

CHILD = """
import os, signal, sys
from stapp_sb3.training import callbacks, run
from stapp_sb3.cli import main
{patch}
sys.exit(main({argv!r}))
"""
# A write cut in half, then SIGKILL: what a kill in the middle of it leaves.
TORN_WRITE = """
from {module} import {cls} as Owner
original = Owner.{method}
def torn(self, path, *args, **kwargs):
    original(self, path, *args, **kwargs)
    if self.num_timesteps >= {step}:
        os.truncate(path, os.path.getsize(path) // 2)
        os.kill(os.getpid(), signal.SIGKILL)
Owner.{method} = torn
"""


def run_child(argv: list[str], patch: str) -> subprocess.CompletedProcess:
    code = CHILD.format(patch=patch, argv=argv)
    # A session of its own: a signal the child sends its process group reaches no one else
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, start_new_session=True
    )


def train_in_child(tmp_path, patch: str, **overrides) -> tuple[subprocess.CompletedProcess, Path]:
    """``stapp train --config`` of ``tiny_config`` in a child; returns it and its run folder."""
    config_file = tmp_path / "tiny.yaml"
    save_yaml(config_file, tiny_config(tmp_path / "logs", eval_freq=0, **overrides))
    child = run_child(["train", "--config", str(config_file)], patch)
    (run_dir,) = (tmp_path / "logs").iterdir()
    return child, run_dir


def resume(run_dir: Path, total_timesteps: int) -> training.TrainResult:
    return train(resume_config(run_dir, {"total_timesteps": total_timesteps}), run_dir, resume=True)


def checkpoint_files(run_dir: Path) -> list[str]:
    return sorted(path.name for path in (run_dir / "checkpoints").iterdir())


def buffered_rows(model) -> int:
    return model.replay_buffer.size() * model.replay_buffer.n_envs


@pytest.mark.parametrize("num_cpus", [0, 2])
def test_sigterm_saves_a_checkpoint_and_exits_with_a_message(tmp_path, num_cpus):
    """SIGTERM to the whole process group, as systemd and Slurm send it: with num_cpus 2 it reaches the env
    workers too, which ignore it (they inherit that) and are closed after the checkpoint."""
    patch = """
original = callbacks.CheckpointEveryCallback._on_step
def on_step(self):
    if self.num_timesteps == 240:
        os.killpg(0, signal.SIGTERM)
    return original(self)
callbacks.CheckpointEveryCallback._on_step = on_step
"""
    child, run_dir = train_in_child(tmp_path, patch, num_cpus=num_cpus)
    assert child.returncode == 128 + signal.SIGTERM, child.stderr
    assert "Traceback" not in child.stderr
    assert re.search(r"stopped by SIGTERM at 240 timesteps; checkpoint saved in ", child.stdout)
    assert checkpoint_files(run_dir) == ["model_240_steps.zip", "replay_buffer_240_steps.pkl"]
    info = json.loads((run_dir / "run_info.json").read_text())
    assert info["segments"][-1]["end"] == "SIGTERM" and info["timesteps"] == 240
    assert buffered_rows(resume(run_dir, 600).model) == 600


@pytest.mark.parametrize(
    "module, cls, method",
    [
        ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "save_replay_buffer"),
        ("stable_baselines3.common.base_class", "BaseAlgorithm", "save"),
    ],
    ids=["replay_buffer", "model"],
)
def test_sigkill_in_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path, capsys, module, cls, method):
    patch = TORN_WRITE.format(module=module, cls=cls, method=method, step=240)
    child, run_dir = train_in_child(tmp_path, patch, checkpoint_freq=120)
    assert child.returncode == -signal.SIGKILL
    left = checkpoint_files(run_dir)
    assert {"model_120_steps.zip", "replay_buffer_120_steps.pkl"} <= set(left)
    assert "model_240_steps.zip" not in left and any(name.endswith(".tmp") for name in left)
    result = resume(run_dir, 600)
    assert f"resuming from {run_dir / 'checkpoints' / 'model_120_steps.zip'} and replay_buffer_120_steps.pkl" in (
        capsys.readouterr().out
    )
    assert buffered_rows(result.model) == 600  # the 120 rows of the first checkpoint's buffer, then 480 more
    assert checkpoint_files(run_dir) == [
        *(f"model_{step}_steps.zip" for step in (120, 240, 360, 480, 600)),
        "replay_buffer_600_steps.pkl",
    ]  # the killed writer's temporary file went at the next write, the other buffers once 600's pair was whole


def test_resume_skips_a_torn_newer_model_and_says_which_it_took(tmp_path, capsys):
    first = train(tiny_config(tmp_path, total_timesteps=300, eval_freq=0))
    checkpoints = first.run_dir / "checkpoints"
    (checkpoints / "model_600_steps.zip").write_bytes(b"")  # what a kill in an older version's save left
    whole = (checkpoints / "model_300_steps.zip").read_bytes()
    (checkpoints / "model_480_steps.zip").write_bytes(whole[: len(whole) // 2])
    assert main(["train", "--resume", str(first.run_dir), "--total-timesteps", "900"]) == 0
    out = capsys.readouterr().out
    assert f"skipping {checkpoints / 'model_600_steps.zip'}: not a readable zip" in out
    assert f"skipping {checkpoints / 'model_480_steps.zip'}: " in out  # its first half holds a torch zip's end
    assert f"resuming from {checkpoints / 'model_300_steps.zip'} and replay_buffer_300_steps.pkl" in out


def test_a_truncated_buffer_of_an_older_version_is_a_one_line_error(tmp_path, capsys):
    first = train(tiny_config(tmp_path, total_timesteps=300, eval_freq=0))
    checkpoints = first.run_dir / "checkpoints"
    data = (checkpoints / "replay_buffer_300_steps.pkl").read_bytes()
    (checkpoints / "replay_buffer_300_steps.pkl").unlink()
    (checkpoints / "replay_buffer.pkl").write_bytes(data[: len(data) // 2])  # the old name, overwritten in place
    assert main(["train", "--resume", str(first.run_dir), "--total-timesteps", "600"]) == 2
    error = capsys.readouterr().err
    assert "replay_buffer.pkl: not a whole replay buffer" in error and len(error.splitlines()) == 1


def test_resuming_twice_from_one_checkpoint_keeps_both_logs_and_the_killed_segments_time(tmp_path):
    first = train(tiny_config(tmp_path, total_timesteps=300, eval_freq=0))
    patch = """
run.RUN_INFO_EVERY = 0.0
original = callbacks.CheckpointEveryCallback._on_step
def on_step(self):
    if self.num_timesteps == 480:
        os.kill(os.getpid(), signal.SIGKILL)
    return original(self)
callbacks.CheckpointEveryCallback._on_step = on_step
"""
    killed = run_child(["train", "--resume", str(first.run_dir), "--total-timesteps", "900"], patch)
    assert killed.returncode == -signal.SIGKILL
    resume(first.run_dir, 600)
    assert (first.run_dir / "progress_until_300.csv").is_file() and (
        first.run_dir / "progress_until_300-2.csv"
    ).is_file()
    info = json.loads((first.run_dir / "run_info.json").read_text())
    segments = info["segments"]
    assert [(s["from_timesteps"], s["end"]) for s in segments] == [
        (0, "completed"),
        (300, "killed"),
        (300, "completed"),
    ]
    assert segments[1]["timesteps"] >= 474 and segments[1]["wall_seconds"] > 0
    assert info["wall_seconds"] == pytest.approx(sum(s["wall_seconds"] for s in segments), abs=0.01)


def test_the_first_step_after_a_resume_writes_no_checkpoint(tmp_path):
    first = train(tiny_config(tmp_path, total_timesteps=300, eval_freq=0, checkpoint_freq=120))
    resume(first.run_dir, 540)
    steps = sorted(checkpoint_step(path) for path in (first.run_dir / "checkpoints").glob("model_*_steps.zip"))
    assert steps == [120, 240, 300, 420, 540]


def test_cli_flags_override_the_yaml(tmp_path, capsys):
    config_file = tmp_path / "run.yaml"
    config_file.write_text(yaml.safe_dump({"algo": "ddpg", "sigma": 0.2, "total_timesteps": 240}))
    code = main(
        [
            "train",
            "--config",
            str(config_file),
            "--sigma",
            "0.3",
            "--max-steps",
            "40",
            "--n-envs",
            "1",
            "--learning-starts",
            "60",
            "--batch-size",
            "16",
            "--net-arch",
            "8",
            "8",
            "--eval-freq",
            "0",
            "--log-dir",
            str(tmp_path),
            "--no-progress-bar",
            "--verbose",
            "0",
        ]
    )
    assert code == 0
    (run_dir,) = tmp_path.glob("mutapp_n3d2__ddpg__*")
    used = load_train_config(run_dir / "config.yaml")
    assert (used.algo, used.sigma, used.total_timesteps, used.net_arch) == ("ddpg", 0.3, 240, [8, 8])
    assert mutapp_v0.raw_env(**used.env_kwargs).max_steps == 40


@pytest.mark.parametrize("algo", ["td3", "matd3"])
def test_critic_net_arch_widens_only_the_critics(algo):
    config = training.TrainConfig(algo=algo, net_arch=[8, 8], critic_net_arch=[12])
    assert training.algorithm_keywords(config)["policy_kwargs"] == {"net_arch": {"pi": [8, 8], "qf": [12]}}
    plain = replace(config, critic_net_arch=None)
    assert training.algorithm_keywords(plain)["policy_kwargs"] == {"net_arch": [8, 8]}


def test_uav_penalty_head_reaches_the_multi_agent_algorithms():
    config = training.TrainConfig(algo="maddpg", uav_penalty_head=30.0)
    assert training.algorithm_keywords(config)["reward_term_head"] == ("r2", 30.0)
    # None: the algorithm's own, a head of 30 for matd3 and none for maddpg; 0: none
    assert training.algorithm_keywords(replace(config, uav_penalty_head=None))["reward_term_head"] is None
    matd3_default = training.algorithm_keywords(replace(config, algo="matd3", uav_penalty_head=None))
    assert matd3_default["reward_term_head"] == ("r2", 30.0)
    assert training.algorithm_keywords(replace(config, algo="matd3", uav_penalty_head=0))["reward_term_head"] is None
    for algo in ("td3", "ddpg"):
        for off in (None, 0):
            assert "reward_term_head" not in training.algorithm_keywords(
                replace(config, algo=algo, uav_penalty_head=off)
            )
        training.TrainConfig(algo=algo, uav_penalty_head=0).validate()  # 0 is what td3's critic has


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ({"learnning_rate": 0.001}, "unknown key 'learnning_rate'"),
        ({"sigma": "wide"}, "sigma: expected a finite number"),
        ({"n_envs": 2.5}, "n_envs: expected an integer"),
        ({"algo": "ppo"}, "algo: expected one of"),
        ({"net_arch": 64}, "net_arch: expected a list"),
        ({"critic_net_arch": [256, 0]}, r"critic_net_arch: expected positive layer sizes, got \[256, 0\]"),
        ({"gamma": 1.5}, r"gamma: expected a number in \(0, 1\]"),
        ({"critic_learning_rate": 0.001, "algo": "td3"}, "critic_learning_rate: td3 uses one learning rate"),
        ({"policy_gradient": "joint", "algo": "ddpg"}, "policy_gradient: ddpg has no centralized critics"),
        ({"policy_gradient": "team"}, "policy_gradient: expected one of"),
        ({"actor_agent_index": True}, r"'actor_agent_index' was retired \(the algorithm's own.*got True"),
        ({"reward_mode": "global"}, r"'reward_mode' was retired \(every UAV paid all UAVs' penalties"),
        ({"n_uavs": 0}, "n_uavs"),
        ({"uav_penalty_weight": 10}, r"'uav_penalty_weight' was retired .*; only 1.0, what runs now always do"),
        ({"uav_penalty_head": 10, "algo": "td3"}, "uav_penalty_head: td3's critic is SB3's, with one head"),
        ({"uav_penalty_head": -1}, r"uav_penalty_head: expected None or a finite number >= 0, got -1"),
        ({"arrival_radius": 0.1}, r"arrival_radius: expected 0 < radius < the target radius 0.1"),
        ({"arrival_radius": -0.02}, r"arrival_radius: expected 0 < radius < the target radius 0.1"),
        ({"observation_encoding": "spec"}, "arrival_radius: .*with observation_encoding 'spec' set arrival_radius 0"),
    ],
)
def test_config_errors_name_the_key(tmp_path, document, message):
    config_file = tmp_path / "bad.yaml"
    config_file.write_text(yaml.safe_dump(document))
    with pytest.raises(ValueError, match=message):
        config = load_train_config(config_file)
        train(config)


def test_unreadable_yaml(tmp_path, capsys):
    config_file = tmp_path / "broken.yaml"
    config_file.write_text("algo: [td3\n")
    assert main(["train", "--config", str(config_file)]) == 2
    assert "broken.yaml: not valid YAML" in capsys.readouterr().err


def test_replay_buffer_stores_time_limits_as_timeouts():
    vec_env = make_vec_env(n_envs=2, seed=0, max_steps=5)
    model = TD3("MlpPolicy", vec_env, learning_starts=1_000, buffer_size=1_000, seed=0)
    model.learn(vec_env.num_envs * 5)  # exactly one episode per sub-env, ended by the time limit
    buffer = model.replay_buffer
    assert buffer.dones[4].all() and buffer.timeouts[4].all()
    assert not buffer.dones[:4].any() and not buffer.timeouts[:4].any()
    samples = buffer._get_samples(np.array([4]))
    assert samples.dones.sum() == 0  # what TD3 bootstraps from: not a terminal


@pytest.mark.expensive
def test_matd3_trains_to_quality_in_20_minutes(tmp_path):
    """The default MATD3 at n3d2 reaches TCR >= 0.95 on the public set within 20 minutes of wall time and stays
    there: every evaluation of the last 5 minutes >= 0.9 (docs/results/learning_n3d2.md)."""
    config = config_from_dict(
        TrainConfig,
        {
            "time_limit": 1200.0,
            "total_timesteps": 50_000_000,
            "eval_freq": 96_000,
            "eval_scenarios": "public-n3d2",
            "log_dir": str(tmp_path),
            "progress_bar": False,
            "verbose": 0,
        },
    )
    history = train(config).eval_history
    assert max(entry["tcr"] for entry in history) >= 0.95
    assert all(entry["tcr"] >= 0.9 for entry in history if entry["wall_seconds"] >= 900)


def learning_curves_module():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "learning_curves.py"
    spec = importlib.util.spec_from_file_location("learning_curves", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_collision_kinds_split_the_envs_collision_count():
    """Every UAV-UAV collision pair-step the env counts falls in exactly one kind, by how many of the pair are at
    their assigned targets; checked on random flights (which collide) and on hand-made steps of each kind."""
    learning_curves = learning_curves_module()
    env = mutapp_v0.raw_env(n_uavs=5, n_threats=1, max_steps=30)
    result = evaluate_random(RandomPolicy(0), 40, 5, env.config)
    kinds = learning_curves.collision_kinds(result.records, env.sizes["agent"], env.sizes["target"])
    counted = sum(int(record.agent_agent_collisions.sum()) for record in result.records)
    assert counted > 0
    assert sum(kinds.values()) * len(result.records) == pytest.approx(counted)

    def kinds_of_one_step(uavs: list[list[float]], targets: list[list[float]]) -> dict[str, float]:
        positions = np.array([uavs, uavs])  # the layout, then the one step
        step = {"agents": positions, "targets": np.array([targets, targets])}
        return learning_curves.collision_kinds([replace(result.records[0], **step)], 0.05, 0.10)

    def only(kind: str) -> dict[str, float]:
        return {name: float(name == kind) for name in learning_curves.COLLISION_KINDS}

    targets = [[0.0, 0.0], [0.6, 0.0], [-0.8, 0.8]]
    # UAV 0 holds at target 0 and UAV 1, on its way to target 1, passes 0.09 from it; UAV 2 at target 2
    assert kinds_of_one_step([[0.05, 0.0], [0.05, 0.09], [-0.8, 0.8]], targets) == only("past a UAV at its target")
    # UAV 1 flies through target 0's disc, 0.05 from UAV 0: the assignment gives target 0 to one of them only
    assert kinds_of_one_step([[0.07, 0.0], [0.02, 0.0], [-0.8, 0.8]], targets) == only("past a UAV at its target")
    # Neighbours at targets 0.2 apart, 0.08 from each other
    neighbours = [[0.0, 0.0], [0.2, 0.0], [-0.8, 0.8]]
    assert kinds_of_one_step([[0.06, 0.0], [0.14, 0.0], [-0.8, 0.8]], neighbours) == only("both at their targets")
    # Two UAVs meet far from every target; and the same 0.11 apart, no collision
    assert kinds_of_one_step([[0.3, -0.5], [0.35, -0.5], [-0.8, 0.8]], targets) == only("both in flight")
    assert sum(kinds_of_one_step([[0.3, -0.5], [0.3, -0.39], [-0.8, 0.8]], targets).values()) == 0


def test_discounted_returns_are_the_rewards_discounted_from_the_layout():
    """benchmarks/learning_curves.py's returns: sum_t gamma^t r_{i,t} averaged over UAVs and episodes, and the
    reward terms' sums, which add up to it with the per-UAV reward."""
    learning_curves = learning_curves_module()
    env = mutapp_v0.raw_env(n_uavs=4, n_threats=2, max_steps=20)
    records = evaluate_random(RandomPolicy(1), 6, 2, env.config).records
    returns = learning_curves.discounted_returns(records, 0.9)
    by_hand = np.mean(
        [sum(0.9**t * np.mean(rewards) for t, rewards in enumerate(record.rewards)) for record in records]
    )
    assert returns["return"] == pytest.approx(by_hand)
    terms = returns["coverage r1"] + returns["UAV-UAV r2"] + returns["UAV-threat r3"]
    assert terms == pytest.approx(returns["return"])
    assert returns["UAV-UAV r2"] < 0 and returns["UAV-threat r3"] < 0  # random flights enter critical areas
    undiscounted = learning_curves.discounted_returns(records[:1], 1.0)
    assert undiscounted["coverage r1"] == pytest.approx(records[0].r1.sum())


@pytest.mark.slow
def test_learning_curves_flies_each_final_model_and_late_checkpoints(tmp_path):
    """benchmarks/learning_curves.py: --early averages the first seconds of each run's evaluations,
    --final-episodes flies each run's final model on fresh layouts of its own env, --late-checkpoints K averages its K
    latest checkpoints flown the same way, each with a table of its collisions by kind, and --arrival-radius flies
    them with another arrival hold."""
    results = {algo: train(tiny_config(tmp_path / algo, algo=algo, checkpoint_freq=300)) for algo in ("td3", "matd3")}
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "learning_curves.py"
    groups = [argument for algo in results for argument in ("--group", f"{algo.upper()}={tmp_path / algo}/*")]
    command = [sys.executable, str(script), *groups, "--out", str(tmp_path / "curves.png")]
    options = ["--early", "3600", "--final-episodes", "5", "--final-seed", "3", "--late-checkpoints", "2"]
    printed = subprocess.run([*command, *options], capture_output=True, text=True)
    assert printed.returncode == 0, printed.stderr
    assert (tmp_path / "curves.png").is_file()
    early_table, final_table, late_table = (
        part.splitlines()
        for part in re.split(
            "Final models on 5 random layouts|2 latest checkpoints",
            printed.stdout.split("first 3600 s")[1].split("Final models: UAV-UAV collisions")[0],
        )
    )
    env = mutapp_v0.raw_env(max_steps=10)

    def fly(algo: str, model: Path) -> dict:
        return evaluate_random(load_policy(f"{algo}:{model}", env), 5, 3, env.config).summary

    for algo, result in results.items():
        early_tcr = np.mean([entry["tcr"] for entry in result.eval_history])  # all within the first hour
        assert any(line.startswith(f"| {algo.upper()} | 1 | {early_tcr:.3f} ± 0.000 |") for line in early_table)
        final = fly(algo, result.run_dir / "final_model.zip")
        row = f"| {algo.upper()} | 1 | {final['tcr']:.3f} | {final['tcr']:.3f} ± 0.000 | {100 * final['cpbaa']:.3f}%"
        assert any(line.startswith(row) for line in final_table), (row, final_table)
        checkpoints = list((result.run_dir / "checkpoints").glob("model_*_steps.zip"))
        assert len(checkpoints) == 2  # one at 300 timesteps, one at the end
        late = [fly(algo, path) for path in checkpoints]
        tcr, cpbaa = np.mean([s["tcr"] for s in late]), 100 * np.mean([s["cpbaa"] for s in late])
        row = f"| {algo.upper()} | 1 | {tcr:.3f} | {tcr:.3f} ± 0.000 | {cpbaa:.3f}%"
        assert any(line.startswith(row) for line in late_table), (row, late_table)
    for table in printed.stdout.split("by where they happen")[1:]:  # final models, then the late checkpoints
        assert [line.split(" | ")[0] for line in table.splitlines()[3:5]] == ["| TD3", "| MATD3"], table
    returns_table = printed.stdout.split("Final models: discounted return")[1].splitlines()
    for algo, result in results.items():
        model = load_policy(f"{algo}:{result.run_dir / 'final_model.zip'}", env)
        returns = learning_curves_module().discounted_returns(evaluate_random(model, 5, 3, env.config).records, 0.95)
        row = f"| {algo.upper()} | 1 | {returns['return']:.3f} ± 0.000 | {returns['coverage r1']:.3f} ± 0.000 |"
        assert any(line.startswith(row) for line in returns_table), (row, returns_table)
    unheld = subprocess.run(
        [*command, "--final-episodes", "5", "--arrival-radius", "0"], capture_output=True, text=True
    )
    assert unheld.returncode == 0, unheld.stderr
    assert "Final models on 5 random layouts (seed 11), without the arrival hold" in unheld.stdout
    for algo, result in results.items():
        policy = load_policy(f"{algo}:{result.run_dir / 'final_model.zip'}", env, arrival_radius=0)
        final = evaluate_random(policy, 5, 11, env.config).summary
        row = f"| {algo.upper()} | 1 | {final['tcr']:.3f} | {final['tcr']:.3f} ± 0.000 | {100 * final['cpbaa']:.3f}%"
        assert row in unheld.stdout, (row, unheld.stdout)
    too_wide = subprocess.run(
        [*command, "--final-episodes", "2", "--arrival-radius", "0.5"], capture_output=True, text=True
    )
    assert too_wide.returncode != 0 and "--arrival-radius 0.5: arrival_radius: expected 0 <" in too_wide.stderr
    refused = subprocess.run([*command, "--final-episodes", "-1"], capture_output=True, text=True)
    assert refused.returncode == 2 and "--final-episodes" in refused.stderr
    refused = subprocess.run([*command, "--late-checkpoints", "2"], capture_output=True, text=True)
    assert refused.returncode == 2 and "--late-checkpoints: needs --final-episodes" in refused.stderr
    too_many = subprocess.run(
        [*command, "--final-episodes", "2", "--late-checkpoints", "3"], capture_output=True, text=True
    )
    assert too_many.returncode != 0 and "--late-checkpoints 3, but it has 2 checkpoints" in too_many.stderr


def test_a_budget_below_learning_starts_warns_and_the_buffer_fits_the_budget(tmp_path):
    config = training.TrainConfig(
        algo="td3",
        total_timesteps=96,
        learning_starts=500,
        buffer_size=1_000_000,
        n_envs=2,
        net_arch=[8],
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
        verbose=0,
        log_dir=str(tmp_path),
    )
    env = make_vec_env(n_envs=2, seed=0)
    with pytest.warns(UserWarning, match="total_timesteps 96 <= learning_starts 500: the run takes random actions"):
        model = training.build_model(config, env)
    assert model.replay_buffer.buffer_size == 96 // env.num_envs
