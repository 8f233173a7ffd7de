"""Tuning: search spaces, the study schema, the objective (pruning, divergence), storage, workers, dead-worker
recovery, resuming and the report. Studies train tiny budgets (a few seconds per trial)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import optuna
import pytest
import torch
import yaml
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from stapp_sb3.cli import main
from stapp_sb3.training import TrainConfig, TrainResult, load_train_config
from stapp_sb3.tuning import (
    PARAM_SAMPLERS,
    StudyConfig,
    TrialObjective,
    create_or_load_study,
    fail_dead_worker_trials,
    load_study_config,
    open_storage,
    run_study,
    study_config_from_dict,
    write_report,
)
from stapp_sb3.tuning import objective as objective_module
from stapp_sb3.tuning.storage import STORAGE_ENV, redacted, scrubbed, storage_url, worker_identity
from stapp_sb3.tuning.study import SurplusTrial, make_pruner, within_size

REPO_DIR = Path(__file__).resolve().parents[1]
TINY_TRAIN = {
    "n_envs": 2,
    "learning_starts": 120,
    "eval_episodes": 5,
    "net_arch": [32, 32],
    "batch_size": 32,
    "buffer_size": 5000,
    "checkpoint_freq": 0,
    "save_replay_buffer": False,
    "progress_bar": False,
    "verbose": 0,
}

optuna.logging.set_verbosity(optuna.logging.WARNING)


def tiny_study_values(**changes) -> dict:
    return {"budget": 1200, "n_evaluations": 2, "n_startup_trials": 2, "train": dict(TINY_TRAIN), **changes}


def tiny_study_config(**changes) -> StudyConfig:
    return study_config_from_dict(tiny_study_values(**changes))


def journal_study(tmp_path: Path, name: str, study_config: StudyConfig) -> optuna.Study:
    storage = open_storage(None, name, tmp_path, 60, 180, study_config.max_retry)
    return create_or_load_study(storage, name, study_config)


# Search spaces


@pytest.mark.parametrize("algo", ["td3", "ddpg", "maddpg", "matd3"])
def test_sampled_params_are_train_config_values(algo):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(20):
        trial = study.ask()
        params = PARAM_SAMPLERS[algo](trial)
        config = study_config_from_dict({"algo": algo}).trial_config(params, "logs")
        assert 0.0 <= config.sigma <= 0.3
        assert trial.distributions["learning_rate"].log
        assert ("critic_learning_rate" in params) == (algo in ("maddpg", "matd3"))
        assert config.critic_learning_rate == params.get("critic_learning_rate")
        study.tell(trial, 0.0)


def test_search_restricts_the_sampled_dimensions():
    trial = optuna.create_study().ask()
    params = PARAM_SAMPLERS["matd3"](trial, ["sigma", "critic_learning_rate"])
    assert sorted(params) == ["critic_learning_rate", "sigma"]
    assert sorted(trial.params) == ["critic_learning_rate", "sigma"]


# Study config


def test_default_study_config_equals_tuning_default_yaml():
    assert load_study_config(REPO_DIR / "tuning" / "default.yaml") == StudyConfig()


@pytest.mark.parametrize("path", sorted((REPO_DIR / "tuning").glob("*.yaml")), ids=lambda path: path.name)
def test_shipped_study_configs_load(path):
    assert load_study_config(path).trial_config({}, "logs").total_timesteps > 0


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"budgett": 10}, "unknown key 'budgett'"),
        ({"budget": "many"}, "budget: expected an integer"),
        ({"algo": "ppo"}, "algo: expected one of"),
        ({"search": ["sigma", "learning_rat"]}, "no dimension 'learning_rat'"),
        ({"algo": "td3", "search": ["critic_learning_rate"]}, "no dimension 'critic_learning_rate'"),
        ({"train": {"total_timesteps": 5}}, "train.total_timesteps: set by the study"),
        ({"train": {"gamma": 2.0}}, "gamma: expected a number in (0, 1]"),
        ({"train": {"n_envz": 2}}, "unknown key 'n_envz'"),
        ({"train": [1, 2]}, "train: expected a mapping"),
        ({"budget": 3, "n_evaluations": 4}, "do not fit a budget"),
        ({"heartbeat_interval": 60, "grace_period": 30}, "grace_period"),
    ],
)
def test_bad_study_config_values_name_the_key(tmp_path, values, message):
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(values))
    with pytest.raises(ValueError) as error:
        load_study_config(path)
    assert message in str(error.value)
    assert str(path) in str(error.value)


@pytest.mark.parametrize("text", ["budget: [1, 2\n", "- just\n- a list\n", "!!python/object:os.system ls\n"])
def test_invalid_yaml_is_a_clear_error(tmp_path, text):
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="broken.yaml"):
        load_study_config(path)


def test_missing_study_config_file_is_a_clear_error(tmp_path, capsys):
    missing = tmp_path / "none.yaml"
    assert main(["tune", "--study-name", "x", "--study-config", str(missing), "--log-dir", str(tmp_path)]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err


def test_unknown_algorithm_is_a_clear_error(capsys):
    with pytest.raises(ValueError, match="algo: expected one of .* got 'sac'"):
        study_config_from_dict({"algo": "sac"})
    with pytest.raises(SystemExit):
        main(["tune", "--study-name", "x", "--algo", "sac"])
    assert "invalid choice: 'sac'" in capsys.readouterr().err


# Storage


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("redis://localhost/0", "expected a path ending in .journal"),
        ("logs/study.db", "expected a path ending in .journal"),
        ("postgresql://stapp:secret@127.0.0.1:1/none", "cannot open"),
    ],
)
def test_bad_storage_url_is_a_clear_error(url, message):
    with pytest.raises(ValueError) as error:
        open_storage(url, "x", "logs", 60, 180, 2)
    assert message in str(error.value)
    assert "--storage" in str(error.value)
    assert "secret" not in str(error.value)


@pytest.mark.parametrize(
    ("url", "shown"),
    [
        ("postgresql://stapp:pw@host:5432/db", "postgresql://stapp:***@host:5432/db"),
        ("postgresql+psycopg2://u:p%40ss@[::1]:5432/db", "postgresql+psycopg2://u:***@[::1]:5432/db"),
        ("postgresql://stapp@host/db", "postgresql://stapp@host/db"),
        ("postgresql://u@h/db?sslmode=require&password=pw", "postgresql://u@h/db?sslmode=require&password=***"),
        ("mysql://u:pw@h/db?PASSWORD=pw2", "mysql://u:***@h/db?PASSWORD=***"),
        ("stapp:pw@host/db", "stapp:***@host/db"),
        ("sqlite:///home/a:b@c/study.db", "sqlite:///home/a:b@c/study.db"),
        ("sqlite:///study.db", "sqlite:///study.db"),
        ("logs/a:b@c.journal", "logs/a:b@c.journal"),
        ("logs/optuna/study.journal", "logs/optuna/study.journal"),
    ],
)
def test_redacted_hides_only_the_password(url, shown):
    assert redacted(url) == shown


def test_scrubbed_hides_the_password_wherever_a_message_shows_it():
    url = "postgresql://u:p%40ss@h/db?password=other"
    message = f"cannot parse {url}: password 'p@ss' or 'other' refused"
    assert (
        scrubbed(message, url) == "cannot parse postgresql://u:***@h/db?password=***: password '***' or '***' refused"
    )


@pytest.mark.parametrize(
    "url",
    ["postgresql://u:secret@127.0.0.1:1/db", "postgresql://u@127.0.0.1:1/db?password=secret", "u:secret@127.0.0.1/db"],
)
def test_a_tune_run_that_cannot_open_its_storage_shows_no_password(url, tmp_path, capsys, monkeypatch):
    file = tmp_path / "storage-url"
    file.write_text(url + "\n")
    for flags in (["--storage", url], ["--storage-file", str(file)], []):
        monkeypatch.setenv(STORAGE_ENV, url)
        assert main(["tune", "--study-name", "x", "--log-dir", str(tmp_path), *flags]) == 2
        captured = capsys.readouterr()
        assert "secret" not in captured.out + captured.err
        assert len([line for line in captured.err.splitlines() if "error" in line]) == 1


def test_a_tune_run_shows_and_records_no_password(tmp_path, capsys, monkeypatch):
    # SQLite ignores URI parameters it does not know: a real RDB storage whose URL holds a password
    url = f"sqlite:///file:{tmp_path / 'study.db'}?mode=rwc&password=secret&uri=true"
    study_config = tmp_path / "study.yaml"
    study_config.write_text(yaml.safe_dump(tiny_study_values()))
    logs = tmp_path / "logs"
    command = ["tune", "--study-name", "pw", "--study-config", str(study_config), "--n-trials", "1"]
    assert main([*command, "--log-dir", str(logs), "--storage", url]) == 0
    captured = capsys.readouterr()
    assert "secret" not in captured.out + captured.err and "password=***" in captured.out
    assert "warning: --storage holds a password" in captured.err
    monkeypatch.setenv(STORAGE_ENV, url)
    assert main(["tune", "--report", "--study-name", "pw", "--log-dir", str(logs)]) == 0
    assert "|COMPLETE|" in capsys.readouterr().out
    written = [path for path in logs.rglob("*") if path.is_file()]
    assert written and not [path for path in written if b"secret" in path.read_bytes()]


def test_a_storage_file_must_hold_one_line(tmp_path):
    file = tmp_path / "url"
    file.write_text("postgresql://u:secret@h/db\nsecond line\n")
    with pytest.raises(ValueError, match=r"--storage-file .*url: expected one line") as error:
        storage_url(url_file=file)
    assert "secret" not in str(error.value)
    with pytest.raises(ValueError, match=r"--storage-file .*missing: cannot read"):
        storage_url(url_file=tmp_path / "missing")


def test_study_with_other_settings_is_refused(tmp_path):
    journal_study(tmp_path, "fixed", tiny_study_config())
    with pytest.raises(ValueError, match="budget"):
        journal_study(tmp_path, "fixed", tiny_study_config(budget=2400))


# Objective: pruning and divergence, with train() replaced by a script of evaluations


def scripted_train(tcr_values: list[float], nan_at: int | None = None):
    def fake_train(config, run_dir=None, resume=False, extra_callbacks=None, on_evaluation=None):
        history = []
        for index, tcr in enumerate(tcr_values):
            metrics = {
                "tcr": math.nan if index == nan_at else tcr,
                "cpbaa": 0.01,
                "cpbat": 0.02,
                "mean_reward": -5.0,
                "mean_steps": 50.0,
            }
            history.append(metrics)
            if not on_evaluation(metrics):
                break
        return TrainResult(Path(run_dir), None, history, False)

    return fake_train


def test_nan_metrics_make_a_pruned_trial(tmp_path, monkeypatch):
    monkeypatch.setattr(objective_module, "train", scripted_train([0.1, 0.2], nan_at=1))
    study = optuna.create_study(direction="maximize")
    study.optimize(TrialObjective(tiny_study_config(), "s", tmp_path), n_trials=1)
    assert study.trials[0].state == TrialState.PRUNED
    assert study.trials[0].user_attrs["stop_reason"].startswith("diverged: tcr is nan")


def test_exception_with_nan_weights_makes_a_pruned_trial(tmp_path, monkeypatch):
    def exploding_train(config, run_dir=None, resume=False, extra_callbacks=None, on_evaluation=None):
        (divergence,) = extra_callbacks
        divergence.model = type("Model", (), {"policy": torch.nn.Linear(2, 2)})()
        torch.nn.init.constant_(divergence.model.policy.weight, math.nan)
        raise ValueError("actions are not finite")

    monkeypatch.setattr(objective_module, "train", exploding_train)
    study = optuna.create_study(direction="maximize")
    study.optimize(TrialObjective(tiny_study_config(), "s", tmp_path), n_trials=1)
    assert study.trials[0].state == TrialState.PRUNED
    assert study.trials[0].user_attrs["stop_reason"] == "diverged: ValueError with non-finite weights"


def test_exception_with_finite_weights_is_not_hidden(tmp_path, monkeypatch):
    def broken_train(config, run_dir=None, resume=False, extra_callbacks=None, on_evaluation=None):
        raise RuntimeError("a bug")

    monkeypatch.setattr(objective_module, "train", broken_train)
    study = optuna.create_study(direction="maximize")
    with pytest.raises(RuntimeError, match="a bug"):
        study.optimize(TrialObjective(tiny_study_config(), "s", tmp_path), n_trials=1)
    assert study.trials[0].state == TrialState.FAIL


def test_interrupted_training_is_a_failed_trial_not_a_short_complete_one(tmp_path, monkeypatch):
    def interrupted_train(config, run_dir=None, resume=False, extra_callbacks=None, on_evaluation=None):
        return TrainResult(Path(run_dir), None, [{"tcr": 1.0, "cpbaa": 0.0, "cpbat": 0.0}], True)

    monkeypatch.setattr(objective_module, "train", interrupted_train)
    study = optuna.create_study(direction="maximize")
    with pytest.raises(KeyboardInterrupt):
        study.optimize(TrialObjective(tiny_study_config(), "s", tmp_path), n_trials=1)
    assert study.trials[0].state == TrialState.FAIL


def test_median_pruner_stops_a_worse_trial_at_its_second_evaluation(tmp_path, monkeypatch):
    study_config = tiny_study_config(n_evaluations=3, n_startup_trials=2, n_warmup_evaluations=1)
    study = optuna.create_study(direction="maximize", pruner=make_pruner(study_config))
    objective = TrialObjective(study_config, "s", tmp_path)
    for script in ([0.5, 0.6, 0.7], [0.5, 0.6, 0.8], [0.0, 0.0, 0.9]):
        monkeypatch.setattr(objective_module, "train", scripted_train(script))
        study.optimize(objective, n_trials=1)
    assert [trial.state for trial in study.trials] == [TrialState.COMPLETE, TrialState.COMPLETE, TrialState.PRUNED]
    assert study.trials[2].last_step == 2
    assert study.best_value == 0.8


# Studies end to end


def test_tiny_study_end_to_end_resumes_and_reports(tmp_path, capsys):
    study_config = tiny_study_config()
    study = run_study("tiny", study_config, n_trials=2, log_dir=str(tmp_path))
    assert [trial.state for trial in study.trials] == [TrialState.COMPLETE] * 2
    assert (tmp_path / "optuna" / "tiny.journal").exists()
    assert (tmp_path / "optuna" / "tiny" / "trial_0001" / "final_model.zip").exists()
    assert run_study("tiny", study_config, n_trials=2, log_dir=str(tmp_path)).trials == study.trials
    assert len(run_study("tiny", study_config, n_trials=3, log_dir=str(tmp_path)).trials) == 3

    out = tmp_path / "report"
    assert main(["tune", "--report", "--study-name", "tiny", "--log-dir", str(tmp_path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("|COMPLETE|") == 3 and "sigma" in printed
    for name in (
        "trials.md",
        "best_config.yaml",
        "optimization_history.png",
        "param_importances.png",
        "slice_sigma.png",
    ):
        assert (out / name).stat().st_size > 0, name
    best = load_train_config(out / "best_config.yaml")
    trial = optuna.load_study(study_name="tiny", storage=open_storage(None, "tiny", tmp_path, 60, 180, 2)).best_trial
    assert best.sigma == trial.params["sigma"] and best.learning_rate == trial.params["learning_rate"]
    assert best.total_timesteps == 1200 and best.log_dir == TrainConfig().log_dir


def test_report_with_one_trial_skips_importances(tmp_path):
    study = run_study("one", tiny_study_config(), n_trials=1, log_dir=str(tmp_path))
    written = {path.name for path in write_report(study, tmp_path / "report")}
    assert written == {"trials.md", "best_config.yaml", "optimization_history.png", "slice_sigma.png"}


def test_report_of_a_missing_study_is_a_clear_error(tmp_path, capsys):
    assert main(["tune", "--report", "--study-name", "nothing", "--log-dir", str(tmp_path)]) == 2
    assert "no journal" in capsys.readouterr().err
    journal_study(tmp_path, "other", tiny_study_config())
    assert (
        main(
            [
                "tune",
                "--report",
                "--study-name",
                "nothing",
                "--log-dir",
                str(tmp_path),
                "--storage",
                str(tmp_path / "optuna" / "other.journal"),
            ]
        )
        == 2
    )
    assert "no study 'nothing'" in capsys.readouterr().err


@pytest.mark.slow
def test_multi_objective_study_gives_two_values_and_a_pareto_front(tmp_path):
    study = run_study(
        "multi", tiny_study_config(objective="multi", population_size=2), n_trials=2, log_dir=str(tmp_path)
    )
    assert [len(trial.values) for trial in study.trials] == [2, 2]
    assert all(trial.values[1] >= 0 for trial in study.trials)
    written = {path.name for path in write_report(study, tmp_path / "report")}
    assert "pareto_front.png" in written


@pytest.mark.slow
def test_two_workers_on_one_journal(tmp_path):
    study = run_study("pair", tiny_study_config(), n_trials=4, workers=2, log_dir=str(tmp_path))
    trials = exactly_four_complete(study)
    pids = {trial.user_attrs["worker"]["pid"] for trial in trials}
    assert len(pids) == 2 and os.getpid() not in pids


def exactly_four_complete(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """The study's 4 COMPLETE trials; anything else is a surplus trial of a lost race, ended before training."""
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(complete) == 4
    others = [trial for trial in study.get_trials() if trial.state != TrialState.COMPLETE]
    assert all(trial.state == TrialState.FAIL and trial.user_attrs.get("surplus") for trial in others)
    return complete


def test_a_trial_after_the_study_is_full_is_surplus(tmp_path):
    study = journal_study(tmp_path, "full", tiny_study_config())
    for value in (0.5, 0.6):
        study.add_trial(optuna.trial.create_trial(value=value))
    trained = []

    def train(trial: optuna.Trial) -> float:
        trained.append(trial.number)
        return 1.0

    study.optimize(within_size(train, study, n_trials=2), n_trials=1, catch=(SurplusTrial,))
    late = study.get_trials()[-1]
    assert trained == [] and late.state == TrialState.FAIL and late.user_attrs["surplus"] is True
    study.optimize(within_size(train, study, n_trials=3), n_trials=1)
    assert trained == [3]  # the FAIL trial does not count: room for a third


@pytest.mark.postgres
def test_two_workers_on_postgres():
    url = os.environ.get("STAPP_TEST_POSTGRES_URL")
    if not url:
        pytest.skip("STAPP_TEST_POSTGRES_URL is not set (postgresql://USER@HOST:PORT/DB of a test server)")
    name = f"pair-{uuid.uuid4().hex[:8]}"
    study_config = tiny_study_config()
    try:
        study = run_study(name, study_config, n_trials=4, workers=2, storage_url=url, log_dir="logs/test_tuning")
        trials = exactly_four_complete(study)
        assert len({trial.user_attrs["worker"]["pid"] for trial in trials}) == 2
    finally:
        optuna.delete_study(study_name=name, storage=open_storage(url, name, "logs", 60, 180, 2))


# Dead workers


def dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_trials_of_dead_workers_fail_and_are_enqueued_again(tmp_path):
    study_config = tiny_study_config(max_retry=1)
    study = journal_study(tmp_path, "stale", study_config)
    storage = open_storage(None, "stale", tmp_path, 60, 180, 1)
    trials = [study.ask({"sigma": optuna.distributions.FloatDistribution(0, 0.3)}) for _ in range(3)]
    trials[0].set_user_attr("worker", {**worker_identity(), "pid": dead_pid()})
    trials[1].set_user_attr("worker", worker_identity())
    trials[2].set_user_attr("worker", {**worker_identity(), "pid": dead_pid(), "host": "elsewhere"})
    failed = fail_dead_worker_trials(study, storage, max_retry=1)
    assert [trial.number for trial in failed] == [0]
    states = [trial.state for trial in study.get_trials()]
    assert states == [TrialState.FAIL, TrialState.RUNNING, TrialState.RUNNING, TrialState.WAITING]
    retry = study.get_trials()[3]
    assert retry.system_attrs["fixed_params"] == trials[0].params
    assert retry.user_attrs == {"retry_of": 0, "retries": 1}

    rerun = study.ask()
    assert rerun.number == 3 and rerun.suggest_float("sigma", 0, 0.3) == trials[0].params["sigma"]
    rerun.set_user_attr("worker", {**worker_identity(), "pid": dead_pid()})
    assert [trial.number for trial in fail_dead_worker_trials(study, storage, max_retry=1)] == [3]
    assert TrialState.WAITING not in [trial.state for trial in study.get_trials()]  # retried max_retry times


def wait_for_training_trial(storage, name: str, process: subprocess.Popen, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and process.poll() is None:
        try:
            study = optuna.load_study(study_name=name, storage=storage)
        except KeyError:
            study = None
        if study is not None and any(
            "train_config" in trial.user_attrs for trial in study.get_trials(states=(TrialState.RUNNING,))
        ):
            return
        time.sleep(0.1)
    raise AssertionError(f"no trial started training within {seconds} s (worker exit code {process.poll()})")


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["journal", "sqlite"])
def test_sigkill_mid_trial_leaves_a_usable_study(tmp_path, backend):
    """Journal: the dead pid is found at the next start. SQLite (RDB): the heartbeat goes stale after 2 s."""
    config_path = tmp_path / "study.yaml"
    config_path.write_text(yaml.safe_dump(tiny_study_values(budget=2400, heartbeat_interval=1, grace_period=2)))
    storage_url = None if backend == "journal" else f"sqlite:///{tmp_path / 'study.db'}"
    command = [
        sys.executable,
        "-m",
        "stapp_sb3",
        "tune",
        "--study-name",
        "killed",
        "--study-config",
        str(config_path),
        "--n-trials",
        "2",
        "--log-dir",
        str(tmp_path),
    ]
    worker = subprocess.Popen(
        command + (["--storage", storage_url] if storage_url else []),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    storage = open_storage(storage_url, "killed", tmp_path, 1, 2, 2)
    try:
        wait_for_training_trial(storage, "killed", worker, seconds=60)
    finally:
        os.kill(worker.pid, signal.SIGKILL)
        worker.wait()
    killed = optuna.load_study(study_name="killed", storage=storage).trials[0]
    assert killed.state == TrialState.RUNNING
    if backend == "sqlite":  # grace 2 s after the last heartbeat (<= 1 s before the kill); SQLite's now() has 1 s steps
        time.sleep(4.5)

    study = run_study(
        "killed", load_study_config(config_path), n_trials=2, storage_url=storage_url, log_dir=str(tmp_path)
    )
    trials = study.get_trials()
    assert trials[0].state == TrialState.FAIL
    assert [trial.state for trial in trials[1:]] == [TrialState.COMPLETE] * 2
    assert trials[1].params == killed.params
    if backend == "journal":
        assert trials[1].user_attrs["retry_of"] == 0
    else:
        assert RetryHeartbeatStaleTrialCallback.retried_trial_number(trials[1]) == 0


def training_trials(storage, name: str, process: subprocess.Popen, count: int, seconds: float) -> list:
    """The first ``count`` trials to start training, once they all train at the same time."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and process.poll() is None:
        try:
            trials = optuna.load_study(study_name=name, storage=storage).get_trials(states=(TrialState.RUNNING,))
        except KeyError:  # not created yet
            trials = []
        running = [trial for trial in trials if "train_config" in trial.user_attrs]
        if len(running) >= count:
            return running[:count]
        time.sleep(0.1)
    raise AssertionError(f"{count} trials did not train together within {seconds} s (exit code {process.poll()})")


@pytest.mark.slow
@pytest.mark.parametrize(
    "victim", [1, pytest.param(0, marks=pytest.mark.expensive)], ids=["second_trial", "first_trial"]
)  # ~20 s each on 2 free cores (spawned workers import torch; a third replaces the killed one)
def test_a_sigkilled_worker_fails_its_trial_and_the_others_finish_the_study(tmp_path, victim):
    """Either worker killed: its trial is FAIL at once (the parent reaps it: no zombie looks alive), another worker
    takes its place, the study gets its 2 COMPLETE trials and the command ends with its summary."""
    config_path = tmp_path / "study.yaml"
    config_path.write_text(yaml.safe_dump(tiny_study_values()))
    command = [sys.executable, "-m", "stapp_sb3", "tune", "--study-name", "pair", "--study-config", str(config_path)]
    command += ["--n-trials", "2", "--workers", "2", "--log-dir", str(tmp_path)]
    tune = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        storage = open_storage(None, "pair", tmp_path, 60, 180, 2)
        killed = training_trials(storage, "pair", tune, count=2, seconds=90)[victim]
        os.kill(killed.user_attrs["worker"]["pid"], signal.SIGKILL)
        out, err = tune.communicate(timeout=120)
    finally:
        tune.kill()
    assert tune.returncode == 0 and "Traceback" not in err, err
    assert f"killed by SIGKILL; trial {killed.number} marked FAIL; starting another worker" in out
    trials = optuna.load_study(study_name="pair", storage=storage).get_trials()
    assert trials[killed.number].state == TrialState.FAIL
    assert len([trial for trial in trials if trial.state == TrialState.COMPLETE]) == 2
    assert out.splitlines()[-2].startswith("study pair:")  # study_summary, then the report command
