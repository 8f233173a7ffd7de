"""stapp reproduce: the experiments' files at a tiny budget (tables beside the paper and the planner, PNGs)."""

from __future__ import annotations

import json

from stapp_sb3.config import config_from_dict
from stapp_sb3.reproduce import PAPER_TABLE1, reproduce_scaling, reproduce_table1
from stapp_sb3.training import TrainConfig

TINY = dict(n_envs=1, learning_starts=60, batch_size=16, net_arch=[8, 8], eval_episodes=2, max_steps=10)


def test_table1_files(tmp_path):
    base = config_from_dict(TrainConfig, {**TINY, "log_dir": str(tmp_path / "logs")})
    markdown = reproduce_table1(tmp_path / "docs", budget=200, seeds=2, base=base, sigmas=(0.0, 0.1), command="test")
    rows = [line for line in markdown.splitlines() if line.startswith("| 0.")]
    assert [row.split("|")[1].strip() for row in rows] == ["0.0", "0.1"]
    assert f"{100 * PAPER_TABLE1[0.1][2]:.2f}%" in rows[1] and "classical planner" in markdown
    document = json.loads((tmp_path / "docs" / "table1.json").read_text())
    assert set(document["results"]) == {"0.0", "0.1"} and len(document["results"]["0.1"]) == 2
    assert document["results"]["0.0"][0]["history"][-1]["timesteps"] >= 200  # the budget was trained
    assert (tmp_path / "docs" / "table1.png").stat().st_size > 0
    # The run folders go under the config's log_dir, not into the docs folder.
    assert len(list((tmp_path / "logs" / "reproduce" / "table1").iterdir())) == 4
    assert sorted(path.name for path in (tmp_path / "docs").iterdir()) == ["table1.json", "table1.md", "table1.png"]


def test_scaling_files(tmp_path):
    base = config_from_dict(TrainConfig, {**TINY, "log_dir": str(tmp_path / "logs")})
    markdown = reproduce_scaling(tmp_path, budget=100, seeds=1, base=base, sizes=(2, 3), command="test")
    assert "| 2 | 1 |" in markdown and "| 3 | 2 |" in markdown  # N_U and its N_D = N_U - 1
    assert (tmp_path / "scaling.png").stat().st_size > 0
    assert set(json.loads((tmp_path / "scaling.json").read_text())["results"]) == {"2", "3"}


def test_a_run_that_never_learns_has_no_convergence_time():
    from stapp_sb3.reproduce import _time_to_convergence

    history = [{"time": 10.0 + k, "tcr": tcr} for k, tcr in enumerate([0.0, 0.02, 0.03, 0.01])]
    assert _time_to_convergence({"started": 10.0, "history": history}) is None
    history[3]["tcr"] = 0.9
    assert _time_to_convergence({"started": 10.0, "history": history}) == 3.0
