"""TrainingEpisodes: the paper's episode budget, TCR over the last 1,000 training episodes, the convergence rule,
and its record carried by the model's checkpoints."""

from __future__ import annotations

from stapp_sb3 import MADDPG, make_vec_env
from stapp_sb3.training.episodes import WINDOW, TrainingEpisodes, converged, training_tcr

SMALL = dict(learning_starts=10_000, batch_size=16, buffer_size=2_000, policy_kwargs={"net_arch": [8]}, seed=0)


def test_the_budget_counts_episodes_over_all_sub_envs_and_stops_on_it(tmp_path):
    env = make_vec_env(n_envs=3, seed=0, max_steps=4)
    model = MADDPG("MlpPolicy", env, **SMALL)
    counter = TrainingEpisodes(budget=10, n_uavs=3)
    model.learn(10_000, callback=counter)
    record = model.training_episodes
    assert record["episodes"] == 10 and record["stopped"] == "budget"
    assert record["env_steps"] == 40  # every episode ran its 4 steps (random actions complete nothing)
    assert model.num_timesteps == 4 * 3 * 3 * 4  # 4 steps of 3 sub-envs x 3 rows, 4 times
    assert training_tcr(record) == 0.0 and record["last"] == [0] * 10
    # the record is saved with the model and counted on from there
    model.save(tmp_path / "model.zip")
    loaded = MADDPG.load(tmp_path / "model.zip", env=env)
    loaded.learn(10_000, callback=TrainingEpisodes(budget=13, n_uavs=3), reset_num_timesteps=False)
    assert loaded.training_episodes["episodes"] == 13


def test_the_convergence_rule():
    # 20 blocks without a point's rise over the best before them: converged; a late rise: not
    flat = [0.50] * 5 + [0.505] * 20
    assert converged(flat, 20 * WINDOW)
    assert not converged([0.5] * 5 + [0.505] * 19 + [0.52], 20 * WINDOW)
    assert not converged([0.5] * 20, 20 * WINDOW)  # not enough blocks yet
    assert not converged(flat, 0)
