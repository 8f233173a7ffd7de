"""The entity policy: invariance to the order of entities, one actor for every N, SB3 save/load, bad layouts, and
imitation of the classical planner (DAgger) through ``stapp train``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch as th

from stapp_sb3 import MATD3, make_vec_env
from stapp_sb3.imitation import ImitationConfig, imitate
from stapp_sb3.maddpg.entity import EntityActor, EntityLayout, log_sinkhorn, mutapp_layout
from stapp_sb3.safe_load import load_model

LAYOUT = EntityLayout(n_goals=5, n_teammates=4, n_obstacles=4)


def entity_rows(layout: EntityLayout, rows: int, seed: int = 0) -> th.Tensor:
    return th.as_tensor(np.random.default_rng(seed).uniform(-1, 1, (rows, layout.obs_dim)), dtype=th.float32)


def permuted(observations: th.Tensor, layout: EntityLayout, seed: int = 1) -> th.Tensor:
    """The same observations with the goals, teammates and obstacles each in a random order."""
    generator = np.random.default_rng(seed)
    columns = list(range(4))
    start = 4
    for count in (layout.n_goals, layout.n_teammates, layout.n_obstacles):
        for entity in generator.permutation(count):
            columns += [start + 2 * entity, start + 2 * entity + 1]
        start += 2 * count
    return observations[:, columns]


@pytest.mark.parametrize("nearest_teammates", [0, 2])
def test_actions_do_not_depend_on_the_order_of_entities(nearest_teammates):
    actor = EntityActor(LAYOUT, 2, nearest_teammates=nearest_teammates)
    observations = entity_rows(LAYOUT, 64)
    with th.no_grad():
        actions, log_alpha = actor.decide(observations)
        shuffled, _ = actor.decide(permuted(observations, LAYOUT))
    np.testing.assert_allclose(actions, shuffled, atol=1e-5)
    assert not th.allclose(actions[0], actions[1])  # the observations matter
    np.testing.assert_allclose(log_alpha.exp().sum(-1), 1.0, atol=1e-5)


def test_turning_the_scene_turns_the_action():
    actor = EntityActor(LAYOUT, 2)
    observations = entity_rows(LAYOUT, 16)
    angle = 0.7
    rotation = th.tensor([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]], dtype=th.float32)
    turned = (observations.reshape(16, -1, 2) @ rotation.T).reshape(16, -1)  # every 2-column pair, position too
    with th.no_grad():
        np.testing.assert_allclose(actor.rows(turned), actor.rows(observations) @ rotation.T, atol=1e-5)
    assert (actor.rows(observations).norm(dim=-1) <= 1 + 1e-6).all()


def test_one_actor_flies_any_counts():
    actor = EntityActor(LAYOUT, 2, nearest_teammates=3)  # more slots than some layouts have teammates
    for layout in (EntityLayout(3, 2, 2), EntityLayout(10, 9, 4), EntityLayout(1, 0, 0), EntityLayout(2, 4, 0)):
        actions = actor.rows(entity_rows(layout, 7), layout)
        assert actions.shape == (7, 2) and actions.abs().max() <= 1


def test_sinkhorn_tends_to_the_least_cost_assignment():
    cost = th.tensor([[[1.0, 0.1, 0.5], [0.2, 0.3, 0.9], [0.4, 0.35, 0.3]]])
    plan = log_sinkhorn(-cost / 0.01, 50).exp()[0]
    # least total cost: 0 -> 1, 1 -> 0, 2 -> 2 (0.1 + 0.2 + 0.3), though row 2 alone is cheapest at column 2 too
    np.testing.assert_allclose(plan, th.eye(3)[[1, 0, 2]], atol=1e-3)


def test_bad_layouts_are_refused_with_the_argument_named():
    with pytest.raises(ValueError, match="n_goals"):
        EntityLayout(0, 2, 2)
    with pytest.raises(ValueError, match="entity_layout"):
        EntityLayout.of([3, 2])
    with pytest.raises(ValueError, match="size 11"):
        EntityActor(LAYOUT, 2).rows(th.zeros(3, 11))
    with pytest.raises(ValueError, match="more goals than agents"):
        EntityActor(LAYOUT, 2).rows(th.zeros(1, EntityLayout(3, 1, 0).obs_dim), EntityLayout(3, 1, 0))
    env = make_vec_env(1, 0, 0, n_uavs=3, observation_encoding="spec")
    with pytest.raises(ValueError, match="entity_layout"):
        MATD3("EntityPolicy", env, policy_kwargs={"entity_layout": [3, 2, 3]})
    assert mutapp_layout(4 + 2 * (5 + 4 + 4), 5) == LAYOUT


def test_entity_policy_trains_saves_and_loads_without_unpickling(tmp_path):
    env = make_vec_env(2, 0, 0, n_uavs=3, max_steps=10, observation_encoding="spec")
    model = MATD3("EntityPolicy", env, learning_starts=40, batch_size=16, buffer_size=500, seed=0)
    assert model.policy.actor.layout == EntityLayout(3, 2, 2)
    before = [parameter.clone() for parameter in model.actor.parameters()]
    model.learn(200)
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters()))
    model.save(tmp_path / "entity.zip")
    loaded = load_model(tmp_path / "entity.zip")
    observations = env.reset()
    np.testing.assert_array_equal(
        model.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0]
    )


def test_entity_policy_acts_in_a_foreign_env_s_bounds():
    from unit_box_env import UnitBoxEnv

    env = make_vec_env(2, 0, 0, env_fn=lambda: UnitBoxEnv(n_agents=3))
    # UnitBoxEnv's 6 columns read as own (4) and one goal (2); what matters here is the action bounds
    model = MATD3("EntityPolicy", env, learning_starts=10, batch_size=8, policy_kwargs={"entity_layout": [1, 0, 0]})
    model.learn(60)
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.min() >= 0 and actions.max() <= 1


@pytest.mark.slow
def test_imitation_brings_the_student_to_the_teacher():
    th.manual_seed(0)
    actor = EntityActor(EntityLayout(3, 2, 2), 2)
    config = ImitationConfig(rounds=2, episodes_per_round=20, gradient_steps_per_round=150, n_uavs=(3,), n_threats=(2,))
    history = imitate(actor, config, {}, seed=0, log=lambda message: None)
    assert [record["round"] for record in history] == [0, 1]
    assert history[0]["student_tcr"] == {}  # round 0: the teacher flies alone
    assert history[1]["labels"] > history[0]["labels"] > 0
    assert history[1]["assignment_nll"] < 0.5 < np.log(3)  # far better than a uniform guess over 3 targets
    with pytest.raises(ValueError, match="teacher_decay"):
        ImitationConfig(teacher_decay=2.0)


def test_imitation_weighs_the_labels_of_a_uav_near_a_teammate():
    from stapp_sb3.imitation import _label_weights

    layout = EntityLayout(3, 2, 0)
    observations = th.zeros(3, layout.obs_dim)
    observations[:, 10:14] = th.tensor([[0.2, 0.0, 0.9, 0.0], [0.3, 0.0, 0.0, -0.4], [0.0, 0.1, 0.5, 0.5]])
    weights = _label_weights(observations, layout, ImitationConfig(near_teammate_weight=10.0))
    np.testing.assert_allclose(weights, [10.0, 1.0, 10.0])  # nearest teammate at 0.2, 0.3 and 0.1
    alone = EntityLayout(1, 0, 0)
    np.testing.assert_allclose(_label_weights(th.zeros(2, alone.obs_dim), alone, ImitationConfig()), [1.0, 1.0])
    with pytest.raises(ValueError, match="near_teammate_weight"):
        ImitationConfig(near_teammate_weight=0.0)


def imitating_config(**overrides):
    """A tiny ``stapp train`` run of the entity policy that imitates and learns no further."""
    from stapp_sb3.training import TrainConfig

    defaults = dict(
        algo="matd3",
        policy="entity",
        observation_encoding="spec",
        arrival_radius=0.0,
        imitation_rounds=1,
        imitation_episodes=3,
        imitation_gradient_steps=4,
        imitation_n_uavs=[3],
        imitation_n_threats=[2],
        total_timesteps=0,
        n_envs=1,
        progress_bar=False,
        verbose=0,
    )
    return TrainConfig(**{**defaults, **overrides})


def test_stapp_train_imitates_then_saves_evaluates_and_ships_for_any_n(tmp_path, monkeypatch):
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.policy import EntityModelPolicy, load_policy
    from stapp_sb3.training import TrainConfig, train
    from stapp_sb3.training import ship as ship_module

    config = imitating_config(
        imitation_episodes=4,
        imitation_gradient_steps=5,
        imitation_n_uavs=[3, 4],
        imitation_near_weight=5.0,
        sinkhorn_iterations=3,
        nearest_teammates=2,
        eval_episodes=3,
        eval_freq=1000,
    )
    result = train(config, tmp_path / "run")
    imitation = json.loads((tmp_path / "run" / "imitation.json").read_text())
    assert imitation["config"]["n_uavs"] == [3, 4] and len(imitation["rounds"]) == 1
    assert (tmp_path / "run" / "final_model.zip").is_file()
    assert imitation["config"]["near_teammate_weight"] == 5.0
    actor = load_model(tmp_path / "run" / "final_model.zip").policy.actor
    assert (actor.sinkhorn_iterations, actor.nearest_teammates) == (3, 2)
    assert len(result.eval_history) == 1 and 0 <= result.eval_history[0]["tcr"] <= 1
    assert list((tmp_path / "run" / "checkpoints").glob("model_0_steps.zip"))
    info = json.loads((tmp_path / "run" / "run_info.json").read_text())
    assert info["wall_seconds"] >= info["imitation_seconds"] == imitation["rounds"][-1]["seconds"] > 0
    monkeypatch.setattr(ship_module, "PRETRAINED_DIR", tmp_path)
    monkeypatch.setattr(ship_module, "MANIFEST", tmp_path / "manifest.json")
    monkeypatch.setattr(ship_module, "manifest", lambda: {})
    entry = ship_module.ship(tmp_path / "run", "joint-n6d4", "final_model.zip", world={"n_uavs": 6, "n_threats": 4})
    assert entry["env"]["n_uavs"] == 6 and entry["env"]["n_threats"] == 4 and entry["observation_encoding"] == "spec"
    assert entry["notes"].startswith("Flies n_uavs 6, n_threats 4; its run trained it with n_uavs 3, n_threats 2")
    assert "--policy entity" in entry["train_command"] and "--imitation-rounds 1" in entry["train_command"]
    assert isinstance(load_policy(str(tmp_path / "joint-n6d4.zip"), raw_env(n_uavs=6, n_threats=4)), EntityModelPolicy)
    with pytest.raises(ValueError, match="imitation_rounds"):
        TrainConfig(imitation_rounds=1).validate()
    with pytest.raises(ValueError, match="observation_encoding spec"):
        TrainConfig(policy="entity").validate()
    with pytest.raises(ValueError, match="nearest_teammates: an option of the entity policy"):
        TrainConfig(nearest_teammates=2).validate()


def test_a_saved_entity_model_flies_other_counts_than_it_was_saved_for(tmp_path):
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.envs.scenario import generate_scenarios
    from stapp_sb3.evaluation import evaluate
    from stapp_sb3.policy import load_policy

    model = MATD3("EntityPolicy", make_vec_env(1, 0, 0, n_uavs=3, observation_encoding="spec"), buffer_size=10)
    model.save(tmp_path / "entity.zip")
    env = raw_env(n_uavs=6, n_threats=4)
    policy = load_policy(str(tmp_path / "entity.zip"), env)
    observations, _ = env.reset(seed=0)
    rows = np.stack([observations[agent] for agent in env.possible_agents])
    expected = model.policy.actor.rows(th.as_tensor(rows), EntityLayout(6, 5, 4)).detach().numpy()
    np.testing.assert_allclose(policy.act(rows), expected, atol=1e-6)
    layouts = generate_scenarios(2, seed=0, n_uavs=6, n_threats=4)
    assert evaluate(policy, layouts, {"n_uavs": 6, "n_threats": 4}).summary["episodes"] == 2


def test_a_saved_entity_model_at_its_own_counts_flies_as_its_predict(tmp_path):
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.policy import EntityModelPolicy, load_policy

    model = MATD3("EntityPolicy", make_vec_env(1, 0, 0, n_uavs=3, observation_encoding="spec"), buffer_size=10)
    model.save(tmp_path / "entity.zip")
    env = raw_env(n_uavs=3)
    policy = load_policy(str(tmp_path / "entity.zip"), env)
    assert isinstance(policy, EntityModelPolicy)  # the numpy actor on the CPU, whatever the counts
    observations, _ = env.reset(seed=1)
    rows = np.stack([observations[agent] for agent in env.possible_agents])
    np.testing.assert_allclose(policy.act(rows), model.predict(rows, deterministic=True)[0], atol=1e-6)


def test_imitation_killed_after_a_round_goes_on_as_if_it_had_not_stopped(tmp_path):
    def actor_and_config(rounds: int) -> tuple[EntityActor, ImitationConfig]:
        th.manual_seed(0)
        config = ImitationConfig(rounds=rounds, episodes_per_round=3, gradient_steps_per_round=4, n_uavs=(3,))
        return EntityActor(EntityLayout(3, 2, 2), 2), config

    actor, config = actor_and_config(2)
    whole = imitate(actor, config, {}, seed=0, log=lambda message: None, state_dir=tmp_path / "whole")
    stopped, first_config = actor_and_config(1)
    imitate(stopped, first_config, {}, seed=0, log=lambda message: None, state_dir=tmp_path / "stopped")
    assert sorted(path.name for path in (tmp_path / "stopped").iterdir()) == ["actor_round_0.pt", "imitation_state.pt"]
    resumed, _ = actor_and_config(2)  # a new process: fresh weights, the state on disk
    said: list[str] = []
    history = imitate(resumed, config, {}, seed=0, log=said.append, state_dir=tmp_path / "stopped")
    assert said[0].startswith("imitation: going on after round 0")
    assert [record["labels"] for record in history] == [record["labels"] for record in whole]
    for expected, got in zip(actor.state_dict().values(), resumed.state_dict().values()):
        np.testing.assert_allclose(got, expected, atol=1e-6)
    with pytest.raises(ValueError, match="imitation_state.pt: written with other imitation settings \\(batch_size\\)"):
        imitate(resumed, dataclasses.replace(config, batch_size=8), {}, state_dir=tmp_path / "stopped")
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / "imitation_state.pt").write_bytes(b"PK\x03\x04 torn")
    with pytest.raises(ValueError, match="torn/imitation_state.pt: not an imitation state"):
        imitate(resumed, config, {}, state_dir=tmp_path / "torn")


def test_stapp_train_resumes_a_run_killed_while_it_imitated(tmp_path):
    from stapp_sb3.training import load_train_config, train

    config = imitating_config(eval_freq=0)
    run_dir = tmp_path / "run"
    train(config, run_dir)
    for path in [*(run_dir / "checkpoints").iterdir(), run_dir / "final_model.zip"]:
        path.unlink()  # as if killed after the imitation's first round, before its checkpoint
    resumed = train(load_train_config(run_dir / "config.yaml", {"imitation_rounds": 2}), run_dir, resume=True)
    imitation = json.loads((run_dir / "imitation.json").read_text())
    assert [record["round"] for record in imitation["rounds"]] == [0, 1]
    assert (run_dir / "imitation" / "actor_round_1.pt").is_file() and (run_dir / "final_model.zip").is_file()
    assert not resumed.interrupted
    info = json.loads((run_dir / "run_info.json").read_text())
    assert "git_revision" in info and len(info["resumed_at_revisions"]) == 1  # the start's revision kept


@pytest.mark.parametrize("nearest_teammates, sinkhorn_iterations", [(0, 10), (2, 30)])
def test_the_numpy_entity_actor_decides_as_the_torch_actor(nearest_teammates, sinkhorn_iterations):
    from stapp_sb3.maddpg.fast import NumpyEntityActor

    th.manual_seed(0)
    actor = EntityActor(LAYOUT, 2, nearest_teammates=nearest_teammates, sinkhorn_iterations=sinkhorn_iterations)
    fast = NumpyEntityActor(actor)
    for layout in (LAYOUT, EntityLayout(3, 2, 2), EntityLayout(2, 4, 0), EntityLayout(1, 0, 0), EntityLayout(10, 9, 4)):
        observations = entity_rows(layout, 32, seed=layout.obs_dim)
        with th.no_grad():
            expected = actor.rows(observations, layout).numpy()
        np.testing.assert_allclose(fast.rows(observations.numpy(), layout), expected, atol=1e-5)
    with th.no_grad():
        next(actor.head.parameters()).mul_(2.0)  # the numpy layers are views: training shows through
        np.testing.assert_allclose(fast.rows(observations.numpy(), layout), actor.rows(observations, layout), atol=1e-5)
    with pytest.raises(ValueError, match="reads 42 columns"):
        fast.rows(np.zeros((2, 7), np.float32), EntityLayout(10, 9, 0))
    with pytest.raises(ValueError, match="needs an EntityActor"):
        NumpyEntityActor(th.nn.Linear(2, 2))
