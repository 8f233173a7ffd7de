"""Evaluation metrics, the ``stapp-eval/1`` document, and ``stapp evaluate`` end to end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import make_scenario

from stapp_sb3.cli import main
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import load_scenarios, save_scenarios
from stapp_sb3.evaluation import evaluate, evaluation_document, summarize
from stapp_sb3.planners import ClassicalPlanner
from stapp_sb3.rollout import EpisodeRecord


def _record(completed, uu, ud, path_lengths, decisions, n_uavs=2):
    steps = len(uu)
    return EpisodeRecord(
        id=f"e{steps}",
        completed=completed,
        agents=np.zeros((steps + 1, n_uavs, 2)),
        targets=np.zeros((steps + 1, 1, 2)),
        threats=np.zeros((0, 2)),
        rewards=np.zeros((steps, n_uavs)),
        r1=np.zeros(steps),
        r2=np.zeros((steps, n_uavs)),
        r3=np.zeros((steps, n_uavs)),
        agent_agent_collisions=np.array(uu),
        agent_threat_collisions=np.array(ud),
        covered_by=np.zeros((steps, 1), dtype=np.int64),
        path_lengths=np.array(path_lengths),
        decision_seconds=np.array(decisions),
    )


def test_metrics_on_synthetic_episodes():
    records = [
        _record(True, [0, 1, 1, 0], [0, 0, 1, 0], [1.0, 2.0], [1e-3, 2e-3, 3e-3, 4e-3]),
        _record(False, [1, 0], [0, 0], [0.5, 0.5], [5e-3, 6e-3]),
    ]
    summary = summarize(records, [2.5, 1.0])
    # 6 steps x 2 UAVs = 12 UAV-steps; the distance ratio counts the completed episode only: 3.0 / 2.5.
    assert summary == pytest.approx(
        {
            "episodes": 2,
            "tcr": 0.5,
            "cpbaa": 3 / 12,
            "cpbat": 1 / 12,
            "distance_ratio": 1.2,
            "mean_steps": 3.0,
            "decision_us_per_step": 3500.0,
        }
    )
    assert summarize(records, [None, 1.0])["distance_ratio"] is None  # moving targets: no optimum


def _scenario_file(tmp_path, velocities=None):
    entries = [
        make_scenario([[-0.6, -0.6], [0.6, -0.6]], [[-0.6, 0.6], [0.6, 0.6]], [[0.0, 0.0]], velocities, "a"),
        make_scenario([[-0.9, 0.0], [0.0, -0.9]], [[0.9, 0.0], [0.0, 0.9]], [[0.0, 0.0]], velocities, "b"),
        make_scenario([[0.5, 0.5], [-0.5, -0.5]], [[0.5, -0.5], [-0.5, 0.5]], [[0.0, 0.0]], velocities, "c"),
        # Crowded on purpose (explicit layouts skip the spawn separations, not the overlaps): random flight collides.
        make_scenario([[0.0, 0.21], [-0.105, 0.21]], [[-0.6, 0.3], [0.6, 0.3]], [[0.0, 0.0]], velocities, "d"),
    ]
    path = tmp_path / "small.json"
    path.write_text(json.dumps({"format": "stapp-scenarios/1", "scenarios": entries}))
    return path


def _check_document(document, scenarios):
    """Field names and shapes of stapp-eval/1 (docs/environment.md); collisions and path lengths recomputed from the
    positions."""
    assert set(document) == {"format", "policy", "scenarios", "config", "flight", "summary", "episodes"}
    assert document["format"] == "stapp-eval/1"
    assert document["config"] == {"max_steps": 50, "dt": 0.1, "max_speed": 1.0, "sigma": 0.1}
    assert set(document["summary"]) == {
        "episodes",
        "tcr",
        "cpbaa",
        "cpbat",
        "distance_ratio",
        "mean_steps",
        "decision_us_per_step",
    }
    assert document["summary"]["episodes"] == len(document["episodes"]) == len(scenarios)
    for episode, layout in zip(document["episodes"], scenarios.layouts):
        assert set(episode) == {
            "id",
            "completed",
            "steps",
            "agent_agent_collisions",
            "agent_threat_collisions",
            "path_length",
            "agents",
            "targets",
        }
        agents, targets = np.array(episode["agents"]), np.array(episode["targets"])
        assert episode["id"] == layout.id
        assert agents.shape == (episode["steps"] + 1, 2, 2) and targets.shape == (episode["steps"] + 1, 2, 2)
        np.testing.assert_array_equal(agents[0], layout.agents)
        np.testing.assert_array_equal(targets[0], layout.targets)
        gaps = np.linalg.norm(agents[1:, 0] - agents[1:, 1], axis=-1)
        to_threats = np.linalg.norm(agents[1:, :, None] - layout.threats[None, None], axis=-1)
        assert episode["agent_agent_collisions"] == int((gaps < 0.10).sum())
        assert episode["agent_threat_collisions"] == int((to_threats < 0.20).sum())
        flown = np.linalg.norm(np.diff(agents, axis=0), axis=-1).sum()
        assert episode["path_length"] == pytest.approx(flown, abs=1e-9)


def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("policy", ["random", "classical"])
def test_cli_writes_a_valid_document(policy, tmp_path, capsys):
    scenarios = _scenario_file(tmp_path)
    out = tmp_path / "result.json"
    code, printed, _ = _run(["evaluate", "--policy", policy, "--scenarios", str(scenarios), "--out", str(out)], capsys)
    assert code == 0
    assert "| TCR |" in printed and f"| {policy} |" in printed
    document = json.loads(out.read_text())
    _check_document(document, load_scenarios(scenarios))
    assert document["policy"] == policy and document["scenarios"] == str(scenarios)
    if policy == "classical":
        assert document["summary"]["tcr"] == 1.0 and document["summary"]["distance_ratio"] >= 1.0
    else:
        assert document["summary"]["cpbaa"] > 0 and document["summary"]["cpbat"] > 0


def test_same_policy_and_file_give_the_same_document(tmp_path, capsys):
    scenarios = _scenario_file(tmp_path, velocities=[[0.1, 0.0], [0.0, -0.1]])
    documents = []
    for name in ("first.json", "second.json"):
        out = tmp_path / name
        assert (
            _run(["evaluate", "--policy", "random", "--scenarios", str(scenarios), "--out", str(out)], capsys)[0] == 0
        )
        document = json.loads(out.read_text())
        document["summary"].pop("decision_us_per_step")
        documents.append(document)
    assert documents[0] == documents[1]
    assert documents[0]["summary"]["distance_ratio"] is None  # moving targets
    np.testing.assert_allclose(documents[0]["episodes"][0]["targets"][1][0], [-0.6 + 0.01, 0.6])


def test_random_layouts_from_a_seed(tmp_path, capsys):
    out = tmp_path / "random.json"
    argv = [
        "evaluate",
        "--policy",
        "classical",
        "--episodes",
        "3",
        "--seed",
        "7",
        "--n-uavs",
        "4",
        "--n-threats",
        "3",
        "--out",
        str(out),
    ]
    assert _run(argv, capsys)[0] == 0
    document = json.loads(out.read_text())
    assert document["scenarios"] is None and document["summary"]["episodes"] == 3
    assert [np.shape(episode["agents"])[1:] for episode in document["episodes"]] == [(4, 2)] * 3
    assert document["summary"]["tcr"] == 1.0


def test_evaluation_is_deterministic_even_if_asked_for_noise(tmp_path):
    scenarios = load_scenarios(_scenario_file(tmp_path))
    config = {"n_uavs": 2, "n_threats": 1, "action_noise": 0.3}
    planner = ClassicalPlanner.for_env(raw_env(**config))
    result = evaluate(planner, scenarios, config)
    assert result.env_config["action_noise"] == 0.0
    assert len(result.records) == 4 and result.summary["tcr"] == 1.0
    assert evaluation_document(result)["scenarios"] == "small.json"


def test_scenario_sizes_reach_the_env(tmp_path, capsys):
    layout = load_scenarios(_scenario_file(tmp_path)).layouts[0]
    path = tmp_path / "sized.json"
    save_scenarios(path, [layout], {"agent": 0.04, "target": 0.12, "threat": 0.15})
    out = tmp_path / "sized-result.json"
    assert _run(["evaluate", "--policy", "classical", "--scenarios", str(path), "--out", str(out)], capsys)[0] == 0
    assert json.loads(out.read_text())["summary"]["tcr"] == 1.0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scenarios", "missing.json"], "missing.json: no such file"),
        (["--scenarios", "{scenarios}", "--episodes", "3"], "exactly one of --scenarios"),
        ([], "exactly one of --scenarios"),
        (["--scenarios", "{scenarios}", "--n-uavs", "4"], "--n-uavs: only with --episodes"),
        (["--scenarios", "{scenarios}", "--out", "{tmp}"], "is a directory"),
        (["--episodes", "0"], "--episodes: expected a positive integer"),
        (["--scenarios", "{bad}"], "not valid JSON"),
    ],
)
def test_bad_input_is_a_clean_error_without_output(extra, message, tmp_path, capsys):
    scenarios = _scenario_file(tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "never.json"
    values = {"scenarios": str(scenarios), "tmp": str(tmp_path), "bad": str(bad)}
    argv = ["evaluate", "--policy", "classical", *[value.format(**values) for value in extra]]
    if "--out" not in argv:
        argv += ["--out", str(out)]
    code, _, error = _run(argv, capsys)
    assert code == 2 and message in error
    assert not out.exists()


def test_unknown_policy_names_the_flag(tmp_path, capsys):
    out = tmp_path / "never.json"
    argv = ["evaluate", "--policy", "no-such-policy", "--scenarios", str(_scenario_file(tmp_path)), "--out", str(out)]
    code, _, error = _run(argv, capsys)
    assert code == 2 and "--policy 'no-such-policy'" in error
    assert not out.exists()


@pytest.mark.parametrize("spelling", ["same", "dotted", "link"])
def test_out_naming_the_scenario_file_is_refused(tmp_path, capsys, spelling):
    scenarios = _scenario_file(tmp_path)
    before = scenarios.read_bytes()
    out = {"same": scenarios, "dotted": tmp_path / "." / "small.json", "link": tmp_path / "link.json"}[spelling]
    if spelling == "link":
        os.link(scenarios, out)
    code, _, err = _run(["evaluate", "--policy", "random", "--scenarios", str(scenarios), "--out", str(out)], capsys)
    assert (
        code == 2
        and err.strip() == f"stapp evaluate: error: --out {out}: is the --scenarios file; the result would overwrite it"
    )
    assert scenarios.read_bytes() == before


def test_a_killed_out_write_leaves_the_old_result_and_its_temporary_file_goes_at_the_next(tmp_path, capsys):
    scenarios = _scenario_file(tmp_path)
    out = tmp_path / "result.json"
    argv = ["evaluate", "--policy", "classical", "--scenarios", str(scenarios), "--out", str(out)]
    assert main(argv) == 0
    before = out.read_bytes()
    kill_at_the_write = """
import os, signal, sys
from stapp_sb3 import atomic_write
from stapp_sb3.cli import main
def killed(path, data):
    with atomic_write.atomic_path(path) as temporary:
        temporary.write_bytes(data[: len(data) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
atomic_write.write_bytes_atomic = killed
sys.exit(main({argv!r}))
"""
    child = subprocess.run([sys.executable, "-c", kill_at_the_write.format(argv=argv)], capture_output=True)
    assert child.returncode == -signal.SIGKILL
    (orphan,) = tmp_path.glob(".result.json.*.tmp")
    assert out.read_bytes() == before
    assert main(argv) == 0 and not orphan.exists()
    assert json.loads(out.read_text())["summary"]["tcr"] == 1.0


def test_results_record_how_the_policy_flew_and_a_model_flies_its_own_world(tmp_path, capsys):
    from stapp_sb3.cli import main

    out = tmp_path / "result.json"
    # matd3-assign-n5d4 at the defaults: the model's N = 5 and 4 threats, as its manifest records them
    assert main(["evaluate", "--policy", "matd3-assign-n5d4", "--episodes", "2", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert (
        "matd3-assign-n5d4: n_uavs 5, n_targets None, n_threats 4" in captured.err
        and "as it was trained" in captured.err
    )
    assert "| assignment + hold 0.07 + filter |" in captured.out
    document = json.loads(out.read_text())
    assert len(document["episodes"][0]["agents"][0]) == 5  # UAV positions at step 0
    assert document["flight"] == {"observation_encoding": "assignment", "arrival_radius": 0.07, "safety_filter": True}
    assert main(["evaluate", "--policy", "classical", "--episodes", "1", "--sigma", "0.2", "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    assert document["flight"] == {"observation_encoding": "spec", "arrival_radius": 0.0, "safety_filter": False}
    assert document["config"]["sigma"] == 0.2 and len(document["episodes"][0]["agents"][0]) == 3
