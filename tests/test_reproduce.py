"""stapp reproduce and the paper preset: the preset's values, a study's runs claimed once, resumed after a kill,
its result files and tables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from stapp_sb3.cli import build_parser
from stapp_sb3.config import config_from_args
from stapp_sb3.reproduce import PAPER_SETTINGS, PAPER_TABLE1, PRESETS, paper_preset, run_study
from stapp_sb3.training import TrainConfig

TINY = dict(
    n_envs=2,
    learning_starts=60,
    batch_size=16,
    net_arch=[8, 8],
    max_steps=10,
    buffer_size=5000,
    train_freq=1,
    eval_episodes=5,
)


def test_the_paper_preset_is_the_papers_maddpg():
    values = paper_preset({"n_uavs": 5})
    assert (values["algo"], values["share_actor"], values["share_critic"], values["policy_gradient"]) == (
        "maddpg",
        False,
        False,
        "replayed",
    )
    assert (values["observation_encoding"], values["arrival_radius"], values["shield"]) == ("spec", 0.0, False)
    assert (values["learning_rate"], values["batch_size"], values["gamma"], values["tau"]) == (1e-2, 1024, 0.95, 0.01)
    # 1e6 joint transitions and Lowe et al.'s warm-up of 1024 episodes of 25 steps, in VecEnv rows of 5 UAVs
    assert (values["buffer_size"], values["learning_starts"], values["n_threats"]) == (5_000_000, 128_000, 4)
    assert values["episodes"] == 150_000 and values["net_arch"] == [128, 128] and values["max_steps"] == 50
    assert all(source for _, source in PAPER_SETTINGS.values())  # every value says where it comes from


def test_stapp_train_takes_the_preset_under_the_flags():
    args = build_parser().parse_args(
        ["train", "--preset", "paper", "--n-uavs", "4", "--sigma", "0.2", "--batch-size", "64"]
    )
    config = config_from_args(TrainConfig, args, None, PRESETS[args.preset])
    assert (config.algo, config.n_uavs, config.n_threats, config.sigma, config.batch_size) == ("maddpg", 4, 3, 0.2, 64)
    assert config.buffer_size == 4_000_000 and config.max_grad_norm == 0.5


def test_a_study_runs_each_run_once_and_writes_its_tables(tmp_path):
    out, work = tmp_path / "out", tmp_path / "work"
    first = run_study("table1", out, seeds=1, episodes=12, work_dir=work, max_runs=1, overrides=TINY, progress=str)
    assert len(first) == 1 and first[0]["episodes"] == 12 and first[0]["stopped"] == "budget"
    assert set(first[0]["eval"]) == {"tcr", "cpbaa", "cpbat", "distance_ratio"} and first[0]["curve"] == []
    with pytest.raises(ValueError, match="already has runs in this storage: add --resume"):
        run_study("table1", out, seeds=1, episodes=12, work_dir=work, overrides=TINY, progress=str)
    with pytest.raises(ValueError, match="--episodes 13: study paper-table1 in this storage runs 12 episodes a run"):
        run_study("table1", out, seeds=1, episodes=13, work_dir=work, overrides=TINY, resume=True, progress=str)
    done = out / "runs" / f"{first[0]['key']}.json"
    written = done.stat().st_mtime_ns
    results = run_study("table1", out, seeds=1, episodes=12, work_dir=work, overrides=TINY, resume=True, progress=str)
    assert sorted(r["sigma"] for r in results) == sorted(PAPER_TABLE1) and done.stat().st_mtime_ns == written
    document = json.loads((out / "table1.json").read_text())
    assert document["preset"] == "paper" and len(document["runs"]) == 4
    entry = document["runs"][0]
    for key in (
        "sigma",
        "n_uavs",
        "n_threats",
        "seed",
        "algo",
        "observation_encoding",
        "share_actor",
        "share_critic",
        "policy_gradient",
        "episodes",
        "env_steps",
        "wall_seconds",
        "stopped",
        "train_tcr",
    ):
        assert key in entry
    markdown = (out / "table1.md").read_text()
    assert "4 of 4 runs finished" in markdown and "| 3 | classical:" in markdown
    assert "runs of fewer episodes have none, so they are not judged here" in markdown  # 12 episodes a run
    assert f"{100 * PAPER_TABLE1[0.1][2]:.2f}%" in markdown and (out / "table1.png").stat().st_size > 0


def test_an_interrupted_run_is_trained_before_the_runs_never_started(tmp_path):
    from stapp_sb3.reproduce import PaperRun
    from stapp_sb3.training import train

    out, work = tmp_path / "out", tmp_path / "work"
    last = PaperRun(3, 0.1, 0)  # the scaling study's last run, with a checkpoint
    train(last.config(12, work, {**TINY, "checkpoint_freq": 40}), work / "runs" / last.key)
    messages: list[str] = []
    results = run_study(
        "scaling", out, seeds=1, episodes=12, work_dir=work, max_runs=1, overrides=TINY, progress=messages.append
    )
    assert [r["key"] for r in results] == [last.key]
    assert (
        messages[0] == f"{last.key}: training ended before, evaluating {work / 'runs' / last.key / 'final_model.zip'}"
    )
    results = run_study("scaling", out, seeds=1, episodes=12, work_dir=work, overrides=TINY, resume=True, progress=str)
    assert sorted(r["key"] for r in results) == ["n3d2_sigma0.1_seed0", "n4d3_sigma0.1_seed0", "n5d4_sigma0.1_seed0"]


WORKER = """
import sys
from pathlib import Path
from stapp_sb3.reproduce import run_study
tiny = dict(n_envs=2, learning_starts=60, batch_size=16, net_arch=[8, 8], max_steps=10, buffer_size=5000,
            train_freq=1, checkpoint_freq=200, eval_episodes=5)
run_study("scaling", Path(sys.argv[1]), seeds=1, episodes=200, work_dir=Path(sys.argv[2]), max_runs=1,
          overrides=tiny, resume=True)
"""


@pytest.mark.slow
@pytest.mark.parametrize("kill", [signal.SIGKILL, pytest.param(signal.SIGTERM, marks=pytest.mark.expensive)])
def test_a_killed_run_is_claimed_again_and_resumed_from_its_checkpoint(tmp_path, kill):
    out, work = tmp_path / "out", tmp_path / "work"
    worker = subprocess.Popen([sys.executable, "-c", WORKER, str(out), str(work)], env={**os.environ})
    checkpoints = work / "runs" / "n5d4_sigma0.1_seed0" / "checkpoints"
    deadline = time.monotonic() + 120
    while not list(checkpoints.glob("model_*_steps.zip")) and time.monotonic() < deadline:
        assert worker.poll() is None, "the worker ended before its first checkpoint"
        time.sleep(0.2)
    worker.send_signal(kill)
    worker.wait(timeout=60)
    assert not (out / "runs" / "n5d4_sigma0.1_seed0.json").exists()
    messages: list[str] = []
    results = run_study(
        "scaling", out, seeds=1, episodes=200, work_dir=work, overrides=TINY, resume=True, progress=messages.append
    )
    # the killed run's trial failed and went back in the queue, behind the runs never started; it resumes first
    assert messages[0].startswith("n5d4_sigma0.1_seed0: resuming"), messages
    assert sorted(r["key"] for r in results) == ["n3d2_sigma0.1_seed0", "n4d3_sigma0.1_seed0", "n5d4_sigma0.1_seed0"]
    assert all(r["episodes"] == 200 for r in results)


def test_table1_claims_are_judged_on_training_episodes_with_the_seeds_spread():
    from stapp_sb3.reproduce import claims

    def results(tcr: dict[float, list[float]], cpbaa: dict[float, list[float]]) -> list[dict]:
        return [
            {"sigma": sigma, "curve": [{"tcr": value, "cpbaa": cpbaa[sigma][seed], "cpbat": 0.02}]}
            for sigma, values in tcr.items()
            for seed, value in enumerate(values)
        ]

    clear = results(
        {0.0: [0.80, 0.81, 0.79], 0.1: [0.95, 0.96, 0.94], 0.2: [0.85, 0.86, 0.84], 0.3: [0.70, 0.71, 0.69]},
        {0.0: [0.008, 0.0081, 0.0079], 0.1: [0.006] * 3, 0.2: [0.004, 0.0041, 0.0039], 0.3: [0.002, 0.0021, 0.0019]},
    )
    said = "\n".join(claims("table1", clear, 12))
    assert "- sigma = 0.1 has the best TCR: held (sigma = 0.1: 95.0%; best of the others, sigma = 0.2: 85.0%)" in said
    assert "- sigma = 0.3 has a lower TCR than 0.1: held (70.0% against 95.0%)" in said
    assert "- CPBAA falls as sigma grows (Fig. 7): held (0: 0.800%" in said
    assert "- CPBAT falls as sigma grows (Fig. 7): did not hold, within the seeds' spread" in said  # all equal
    noisy = results(
        {0.0: [0.95, 0.70, 0.80], 0.1: [0.90, 0.60, 0.75], 0.2: [0.8, 0.8, 0.8], 0.3: [0.8, 0.8, 0.8]},
        {sigma: [0.005] * 3 for sigma in PAPER_TABLE1},
    )
    assert "best TCR: did not hold, within the seeds' spread (sigma = 0.1: 75.0%" in "\n".join(
        claims("table1", noisy, 12)
    )
    assert claims("table1", clear[:5], 12) == ["The paper's claims are judged once all 12 runs have finished."]
