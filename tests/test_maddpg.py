"""MADDPG / MATD3: runs, save/load, the information each network sees, polyak targets, joint row regrouping."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from torch import nn

from stapp_sb3 import MADDPG, MATD3, make_vec_env, mutapp_v0
from stapp_sb3.maddpg.fast import NumpyActor
from stapp_sb3.maddpg.policies import FUSED_ADAM, StackedMLP

ALGORITHMS = [MADDPG, MATD3, TD3, DDPG]
SMALL = dict(learning_starts=60, batch_size=16, buffer_size=2_000, policy_kwargs={"net_arch": [16, 16]}, seed=0)


def small_env(n_envs: int = 2, num_cpus: int = 0, n_uavs: int = 3):
    return make_vec_env(n_envs=n_envs, num_cpus=num_cpus, seed=0, n_uavs=n_uavs, max_steps=10)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_run(algorithm):
    env = small_env()
    noise = NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))
    model = algorithm("MlpPolicy", env, action_noise=noise, **SMALL).learn(300)
    assert model.num_timesteps == 300
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (env.num_envs, 2) and np.abs(actions).max() <= 1.0


@pytest.mark.parametrize(("share_actor", "share_critic"), [(True, True), (False, False), (True, False), (False, True)])
def test_run_every_sharing_variant(share_actor, share_critic):
    model = MATD3(
        "MlpPolicy",
        small_env(n_uavs=2),
        share_actor=share_actor,
        share_critic=share_critic,
        **SMALL,
    )
    model.learn(200)
    assert model._n_updates > 0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_save_load(tmp_path, algorithm):
    env = small_env()
    model = algorithm("MlpPolicy", env, **SMALL).learn(150)
    observations = env.reset()
    before = model.predict(observations, deterministic=True)[0]
    model.save(tmp_path / "model.zip")
    loaded = algorithm.load(tmp_path / "model.zip", env=env)
    np.testing.assert_array_equal(before, loaded.predict(observations, deterministic=True)[0])
    alone = algorithm.load(tmp_path / "model.zip")  # no env: prediction only
    np.testing.assert_array_equal(before, alone.predict(observations, deterministic=True)[0])
    parameters = model.get_parameters()
    fresh = algorithm("MlpPolicy", env, **dict(SMALL, seed=1))
    fresh.set_parameters(parameters)
    np.testing.assert_array_equal(before, fresh.predict(observations, deterministic=True)[0])
    loaded.set_env(small_env())
    loaded.learn(60, reset_num_timesteps=False)


@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_deterministic_for_a_seed(algorithm):
    runs = [algorithm("MlpPolicy", small_env(), **SMALL).learn(200) for _ in range(2)]
    first, second = (dict(model.policy.state_dict()) for model in runs)
    for name in first:
        th.testing.assert_close(first[name], second[name], rtol=0, atol=0)


def test_matd3_is_maddpg_configured():
    maddpg, matd3 = MADDPG("MlpPolicy", small_env()), MATD3("MlpPolicy", small_env())
    assert (maddpg.n_critics, maddpg.policy_delay, maddpg.target_policy_noise) == (1, 1, 0.0)
    assert (matd3.n_critics, matd3.policy_delay, matd3.target_policy_noise) == (2, 2, 0.2)
    assert matd3.critic.net.weights[0].shape[0] == 2  # twin critics stacked
    assert (maddpg.actor.indexed, matd3.actor.indexed) == (True, False)
    with pytest.raises(ValueError, match="Policy"):
        MADDPG("CnnPolicy", small_env())


def gradient_norm(output: th.Tensor, wrt: th.Tensor) -> th.Tensor:
    (gradient,) = th.autograd.grad(output.sum(), wrt, retain_graph=True)
    return gradient.abs().sum(dim=-1)[0]  # (n_agents,) for the first sample


@pytest.mark.parametrize("share", [True, False])
def test_critic_of_uav_i_depends_on_every_uav(share):
    model = MADDPG("MlpPolicy", small_env(), share_actor=share, share_critic=share, **SMALL)
    observations = th.randn(4, 3, model.observation_space.shape[0], requires_grad=True)
    actions = th.rand(4, 3, 2, requires_grad=True)
    q_values = model.critic(observations, actions)  # (1, batch, n_agents)
    for i in range(3):
        assert (gradient_norm(q_values[0, :, i], actions) > 0).all()
        assert (gradient_norm(q_values[0, :, i], observations) > 0).all()


@pytest.mark.parametrize(("share", "agent_index"), [(True, True), (True, False), (False, True)])
def test_actor_of_uav_i_sees_only_its_own_observation(share, agent_index):
    kwargs = dict(SMALL, policy_kwargs={"net_arch": [16, 16], "actor_agent_index": agent_index})
    model = MADDPG("MlpPolicy", small_env(), share_actor=share, share_critic=share, **kwargs)
    observations = th.randn(4, 3, model.observation_space.shape[0], requires_grad=True)
    actions = model.actor(observations)
    for i in range(3):
        dependence = gradient_norm(actions[:, i], observations)
        assert dependence[i] > 0 and th.all(dependence[np.arange(3) != i] == 0)


@pytest.mark.parametrize("agent_index", [True, False])
def test_shared_actor_reads_the_agent_index_unless_told_not_to(tmp_path, agent_index):
    env = small_env()
    kwargs = dict(SMALL, policy_kwargs={"net_arch": [16, 16], "actor_agent_index": agent_index})
    model = MATD3("MlpPolicy", env, **kwargs).learn(150)
    observation = th.randn(1, 1, model.observation_space.shape[0])
    actions = model.actor(observation.expand(2, 3, -1)).detach()  # every UAV given the same observation
    assert model.actor.net.weights[0].shape[1] == observation.shape[-1] + (3 if agent_index else 0)
    alike = th.allclose(actions[:, 0], actions[:, 1]) and th.allclose(actions[:, 0], actions[:, 2])
    assert alike is not agent_index
    model.save(tmp_path / "model.zip")
    loaded = MATD3.load(tmp_path / "model.zip")
    assert loaded.policy_kwargs["actor_agent_index"] is agent_index
    observations = env.reset()
    np.testing.assert_array_equal(
        model.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0]
    )


def test_a_matd3_zip_without_actor_agent_index_loads_with_the_index(tmp_path):
    import json
    import zipfile

    env = small_env()
    model = MATD3("MlpPolicy", env, **dict(SMALL, policy_kwargs={"net_arch": [16, 16], "actor_agent_index": True}))
    model.save(tmp_path / "model.zip")
    # the zip as a version before the option wrote it: policy_kwargs without the key
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    del data["policy_kwargs"]["actor_agent_index"]
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "old.zip", "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    loaded = MATD3.load(tmp_path / "old.zip")
    assert loaded.actor.indexed
    observations = env.reset()
    np.testing.assert_array_equal(
        model.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0]
    )


@pytest.mark.parametrize("reward_term_head", [None, ("r2", 20.0)])
@pytest.mark.parametrize("share_critic", [True, False])
@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_actor_update_uses_critic_i_at_its_own_action(algorithm, share_critic, reward_term_head):
    model = algorithm(
        "MlpPolicy",
        small_env(),
        share_critic=share_critic,
        reward_term_head=reward_term_head,
        **SMALL,
    )
    observations, stored = th.randn(5, 3, model.observation_space.shape[0]), th.rand(5, 3, 2)
    own = th.rand(5, 3, 2, requires_grad=True)
    expected = th.stack(
        [
            model.critic(observations, th.where(th.arange(3)[None, :, None] == i, own, stored))[0, :, i]
            for i in range(3)
        ],
        dim=1,
    )
    q_own = model.critic.q_with_own_actions(observations, stored, own)
    th.testing.assert_close(q_own, expected)
    # The actor's gradient (eq. 4) flows through a_i = own_i only, the same as through the plain critic
    (expected_gradient,) = th.autograd.grad(expected.sum(), own)
    (gradient,) = th.autograd.grad(q_own.sum(), own)
    th.testing.assert_close(gradient, expected_gradient)


@pytest.mark.parametrize("share", [True, False])
@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_policy_gradients_differ_in_where_they_evaluate_and_what_reaches_each_actor(algorithm, share):
    env = small_env()
    observations, stored = th.randn(5, 3, env.observation_space.shape[0]), th.rand(5, 3, 2)
    reached = {}
    for policy_gradient in ("replayed", "joint"):
        model = algorithm(
            "MlpPolicy",
            env,
            share_actor=share,
            share_critic=share,
            policy_gradient=policy_gradient,
            **SMALL,
        )
        policy_actions = model.actor(observations).detach().requires_grad_()
        # The actors' output as a leaf, to see which of it Q_i reaches
        model.actor = lambda _, leaf=policy_actions: leaf
        objective = model.policy_objective(observations, stored)  # (batch, n_agents)
        # "joint" is every critic at the current joint action whatever was replayed; "replayed" is too
        # where the replayed actions are the actors' own (eq. 4 swaps in a_i only)
        replayed = policy_actions.detach() if policy_gradient == "replayed" else stored
        th.testing.assert_close(
            model.policy_objective(observations, replayed), model.critic(observations, policy_actions)[0]
        )
        if policy_gradient == "replayed":
            assert not th.allclose(objective, model.critic(observations, policy_actions)[0])
        # Which actions does Q_0 reach? Only a_0, but every UAV's with "joint"
        reached[policy_gradient] = (gradient_norm(objective[:, 0], policy_actions) > 0).tolist()
    assert reached == {"replayed": [True, False, False], "joint": [True] * 3}


def test_policy_gradient_defaults_train_and_a_saved_choice_loads(tmp_path):
    env = small_env()
    assert MADDPG("MlpPolicy", env, **SMALL).policy_gradient == "replayed"  # eq. 4, the paper's
    model = MATD3("MlpPolicy", env, **SMALL).learn(200)
    assert model.policy_gradient == "joint" and model._n_updates > 0
    # A choice other than the class's default survives save/load (load builds the model with the defaults first)
    MATD3("MlpPolicy", env, policy_gradient="replayed", **SMALL).save(tmp_path / "model.zip")
    assert MATD3.load(tmp_path / "model.zip").policy_gradient == "replayed"
    with pytest.raises(ValueError, match=r"policy_gradient: expected one of \('replayed', 'joint'\)"):
        MADDPG("MlpPolicy", env, policy_gradient="team")


def test_zero_gradient_steps_change_nothing_and_warn_nothing():
    model = MATD3("MlpPolicy", small_env(), **dict(SMALL, learning_starts=100)).learn(100)
    before, n_updates = [p.detach().clone() for p in model.policy.parameters()], model._n_updates
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.train(gradient_steps=0, batch_size=16)
    assert model._n_updates == n_updates
    for parameter, parameter_before in zip(model.policy.parameters(), before):
        th.testing.assert_close(parameter, parameter_before)


def test_target_networks_follow_by_polyak_averaging():
    model = MADDPG("MlpPolicy", small_env(), **dict(SMALL, learning_starts=200)).learn(200)
    tau = model.tau
    targets_before = [p.detach().clone() for p in model.critic_target.parameters()]
    model.train(gradient_steps=1, batch_size=16)
    for online, target, before in zip(model.critic.parameters(), model.critic_target.parameters(), targets_before):
        th.testing.assert_close(target, (1 - tau) * before + tau * online.detach())


@pytest.mark.parametrize("num_cpus", [0, 2])
def test_rows_regroup_into_joint_transitions(num_cpus):
    env = small_env(n_envs=3, num_cpus=num_cpus)
    model = MADDPG("MlpPolicy", env, **dict(SMALL, learning_starts=10_000))
    model.learn(env.num_envs * 2)
    buffer = model.replay_buffer
    positions = env.get_attr("uav_positions")  # after 2 steps
    for row in range(env.num_envs):
        sub_env, uav = divmod(row, 3)
        np.testing.assert_allclose(buffer.next_observations[1, sub_env, uav, 2:4], positions[row][uav], atol=1e-6)
    # predict on rows == the actor on the regrouped joint observation
    observations = env.reset()
    joint = th.as_tensor(observations).reshape(3, 3, -1)
    expected = model.actor(joint).reshape(9, 2).detach().numpy()
    np.testing.assert_allclose(model.predict(observations, deterministic=True)[0], expected, atol=1e-6)
    env.close()


def test_buffer_size_counts_rows_as_sb3_does():
    env = small_env(n_envs=2)  # 6 rows
    maddpg = MADDPG("MlpPolicy", env, buffer_size=600)
    td3 = TD3("MlpPolicy", env, buffer_size=600)
    assert maddpg.replay_buffer.buffer_size == td3.replay_buffer.buffer_size == 100  # vector steps
    assert maddpg.replay_buffer.observations.shape[:3] == (100, 2, 3)


def test_predict_on_a_pettingzoo_observation_dict():
    model = MATD3("MlpPolicy", small_env(), **SMALL)
    env = mutapp_v0.parallel_env()
    observations, _ = env.reset(seed=0)
    actions, _ = model.predict(observations, deterministic=True)
    assert set(actions) == set(env.agents)
    rows = np.stack([observations[agent] for agent in env.agents])
    np.testing.assert_array_equal(np.stack(list(actions.values())), model.predict(rows, deterministic=True)[0])
    env.step(actions)


@pytest.mark.parametrize(("share_actor", "agent_index"), [(True, True), (True, False), (False, True)])
def test_numpy_predict_equals_the_torch_actor(share_actor, agent_index):
    from stable_baselines3.common.base_class import BaseAlgorithm

    env = small_env()
    kwargs = dict(SMALL, policy_kwargs={"net_arch": [16, 16], "actor_agent_index": agent_index})
    model = MATD3("MlpPolicy", env, share_actor=share_actor, **kwargs)
    observations = env.reset()
    for _ in range(2):  # before and after the weights change in place
        torch_actions = BaseAlgorithm.predict(model, observations, deterministic=True)[0]
        np.testing.assert_allclose(model.predict(observations)[0], torch_actions, atol=1e-6)
        model.learn(200)


@pytest.mark.parametrize(("share_actor", "agent_index"), [(True, True), (True, False), (False, True)])
def test_numpy_actor_predicts_what_predict_does(share_actor, agent_index):
    env = small_env()
    kwargs = dict(SMALL, policy_kwargs={"net_arch": [16, 16], "actor_agent_index": agent_index})
    model = MATD3("MlpPolicy", env, share_actor=share_actor, **kwargs)
    numpy_actor = NumpyActor(model)
    observations = env.reset()
    for _ in range(2):  # before and after the weights change in place
        actions, state = numpy_actor.predict(observations)
        assert actions.dtype == np.float32 and state is None
        np.testing.assert_allclose(actions, model.predict(observations, deterministic=True)[0], atol=1e-6)
        model.learn(200)
    state = {key: value + 0.1 for key, value in model.policy.state_dict().items()}
    model.policy.load_state_dict(state, assign=True)  # new parameter tensors: the views follow
    np.testing.assert_allclose(numpy_actor.predict(observations)[0], model.predict(observations)[0], atol=1e-6)
    with pytest.raises(ValueError, match="rows of size 25, but the model reads observations of size 18"):
        numpy_actor.predict(np.zeros((3, 25), np.float32))
    if not model.policy.any_number_of_agents:
        with pytest.raises(ValueError, match="multiple of n_agents"):
            numpy_actor.predict(observations[:4])


def test_numpy_actor_acts_in_the_envs_bounds_and_refuses_what_it_cannot_run():
    env = unit_box_env()
    model = MATD3("MlpPolicy", env, **SMALL)
    observations = env.reset()
    actions = NumpyActor(model).predict(observations)[0]
    np.testing.assert_allclose(actions, model.predict(observations)[0], atol=1e-6)
    assert actions.min() >= 0 and actions.max() <= 1
    entity = MATD3("EntityPolicy", small_env(), **dict(SMALL, policy_kwargs={}))
    with pytest.raises(ValueError, match="needs an MlpPolicy's MultiAgentActor"):
        NumpyActor(entity)
    gelu = MATD3("MlpPolicy", small_env(), **dict(SMALL, policy_kwargs={"net_arch": [8], "activation_fn": nn.GELU}))
    with pytest.raises(ValueError, match="activation GELU is not ReLU or Tanh"):
        NumpyActor(gelu)


def test_learn_runs_numpys_blas_on_one_thread_and_restores_it():
    from stable_baselines3.common.callbacks import BaseCallback
    from threadpoolctl import ThreadpoolController

    blas = ThreadpoolController().select(internal_api=["openblas", "blis"])
    if not blas.lib_controllers:
        pytest.skip("numpy's BLAS here is neither OpenBLAS nor BLIS")
    seen: list[int] = []

    class BlasThreads(BaseCallback):
        def _on_step(self) -> bool:
            seen.extend(info["num_threads"] for info in blas.info())
            return True

    with blas.limit(limits=2):
        MATD3("MlpPolicy", small_env(), **SMALL).learn(100, callback=BlasThreads())
        assert [info["num_threads"] for info in blas.info()] == [2] * len(blas.lib_controllers)
    assert seen and set(seen) == {1}


def test_rows_must_be_a_multiple_of_the_agents():
    model = MADDPG("MlpPolicy", small_env(), **SMALL)
    with pytest.raises(ValueError, match="multiple of n_agents"):
        model.predict(np.zeros((4, model.observation_space.shape[0]), dtype=np.float32))


def test_predict_names_the_observation_size_it_reads():
    model = MATD3("MlpPolicy", small_env(), **SMALL)
    with pytest.raises(ValueError, match="rows of size 25, but the model reads observations of size 18"):
        model.predict(np.zeros((3, 25), np.float32))


def test_adam_runs_fused_by_default_and_plain_when_asked():
    fused = MATD3("MlpPolicy", small_env(), **SMALL)
    assert fused.actor.optimizer.defaults["fused"] is (True if FUSED_ADAM else None)
    plain = MATD3("MlpPolicy", small_env(), **dict(SMALL, policy_kwargs={"net_arch": [16, 16], "optimizer_kwargs": {}}))
    assert not plain.critic.optimizer.defaults["fused"]
    plain.learn(100)  # both train
    fused.learn(100)


def test_joint_samples_keep_each_step_and_sub_env_together():
    model = MADDPG("MlpPolicy", small_env(n_envs=3), **dict(SMALL, learning_starts=10_000)).learn(9 * 5)
    buffer = model.replay_buffer
    rng = np.random.default_rng(1)  # ends and time limits in some rows: the dones column must pick the right ones
    buffer.dones[:] = rng.random(buffer.dones.shape) < 0.5
    buffer.timeouts[:] = rng.random(buffer.timeouts.shape) < 0.5
    np.random.seed(0)
    samples = buffer.sample(64)
    np.random.seed(0)
    steps, subs = np.random.randint(0, buffer.pos, size=64), np.random.randint(0, buffer.n_sub_envs, size=64)
    np.testing.assert_array_equal(samples.observations.numpy(), buffer.observations[steps, subs])
    np.testing.assert_array_equal(samples.next_observations.numpy(), buffer.next_observations[steps, subs])
    np.testing.assert_array_equal(samples.actions.numpy(), buffer.actions[steps, subs])
    np.testing.assert_array_equal(samples.rewards.numpy(), buffer.rewards[steps, subs])
    expected_dones = buffer.dones[steps, subs] * (1 - buffer.timeouts[steps, subs])
    np.testing.assert_array_equal(samples.dones.numpy(), expected_dones[:, None])


@pytest.mark.parametrize("net_arch", [[], [0], [64, -1]])
def test_net_arch_needs_hidden_layers(net_arch):
    with pytest.raises(ValueError, match=r"net_arch: expected one or more hidden layer sizes >= 1"):
        MADDPG("MlpPolicy", small_env(), **dict(SMALL, policy_kwargs={"net_arch": net_arch}))


@pytest.mark.parametrize("algorithm", [MADDPG, MATD3, TD3])
def test_net_arch_sets_actor_and_critic_widths_apart_as_sb3s_td3_does(tmp_path, algorithm):
    env = small_env()
    widths = {"pi": [16, 16], "qf": [24, 8]}
    model = algorithm("MlpPolicy", env, **dict(SMALL, policy_kwargs={"net_arch": widths})).learn(100)
    actor_weights = [p for name, p in model.actor.named_parameters() if "weight" in name]
    critic_weights = [p for name, p in model.critic.named_parameters() if "weight" in name]
    # a weight's last two axes are (in, out) in our stacked MLPs and (out, in) in SB3's nn.Linear
    sizes = (lambda p: p.shape[-1]) if algorithm in (MADDPG, MATD3) else (lambda p: p.shape[0])
    assert [sizes(p) for p in actor_weights] == [16, 16, 2]
    assert [sizes(p) for p in critic_weights][:2] == [24, 8]
    model.save(tmp_path / "model.zip")
    loaded = algorithm.load(tmp_path / "model.zip", env=env)
    assert loaded.policy_kwargs["net_arch"] == widths
    observations = env.reset()
    np.testing.assert_array_equal(
        model.predict(observations, deterministic=True)[0], loaded.predict(observations, deterministic=True)[0]
    )


@pytest.mark.parametrize(
    ("net_arch", "message"),
    [
        ({"pi": [16]}, r"net_arch: expected a dict with the keys 'pi' and 'qf'"),
        ({"pi": [16], "qf": [16], "vf": [16]}, r"net_arch: expected a dict with the keys 'pi' and 'qf'"),
        ({"pi": [16], "qf": []}, r"net_arch\['qf'\]: expected one or more hidden layer sizes >= 1, got \[\]"),
        ({"pi": [0], "qf": [16]}, r"net_arch\['pi'\]: expected one or more hidden layer sizes >= 1, got \[0\]"),
    ],
)
def test_net_arch_dict_errors_name_the_key(net_arch, message):
    with pytest.raises(ValueError, match=message):
        MATD3("MlpPolicy", small_env(), **dict(SMALL, policy_kwargs={"net_arch": net_arch}))


@pytest.mark.parametrize("share_critic", [True, False])
def test_reward_term_head_q_is_the_rest_plus_the_term_head_over_its_scale(share_critic):
    model = MATD3("MlpPolicy", small_env(), share_critic=share_critic, reward_term_head=("r2", 20.0), **SMALL)
    observations, actions = th.randn(5, 3, model.observation_space.shape[0]), th.rand(5, 3, 2) * 2 - 1
    heads = model.critic.outputs(observations, actions)
    assert heads.shape == (2, 5, 3, 2)  # (twin critics, batch, UAVs, heads)
    th.testing.assert_close(model.critic(observations, actions), heads[..., 0] + heads[..., 1] / 20)


class InfosRecorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.step_infos: list[list[dict]] = []

    def _on_step(self) -> bool:
        self.step_infos.append(self.locals["infos"])
        return True


def test_buffer_keeps_each_rewards_term_from_the_step_infos():
    env = small_env(n_envs=2, n_uavs=5)
    model = MATD3("MlpPolicy", env, reward_term_head=("r2", 10.0), **dict(SMALL, learning_starts=10_000))
    recorder = InfosRecorder()
    model.learn(env.num_envs * 40, callback=recorder)
    buffer = model.replay_buffer
    expected = np.array([[info["r2"] for info in infos] for infos in recorder.step_infos]).reshape(40, 2, 5)
    np.testing.assert_array_equal(buffer.reward_terms[:40], expected.astype(np.float32))
    assert (expected < 0).any()  # some UAVs were inside each other's critical areas
    np.random.seed(0)
    samples = buffer.sample(32)
    np.random.seed(0)
    steps, subs = np.random.randint(0, buffer.pos, size=32), np.random.randint(0, buffer.n_sub_envs, size=32)
    np.testing.assert_array_equal(samples.reward_terms.numpy(), buffer.reward_terms[steps, subs])
    # Without the head nothing more is stored or sampled
    plain = MATD3("MlpPolicy", env, **dict(SMALL, learning_starts=10_000)).learn(env.num_envs * 2)
    assert plain.replay_buffer.reward_terms is None and plain.replay_buffer.sample(4).reward_terms is None


def test_buffer_names_the_missing_reward_term():
    model = MATD3("MlpPolicy", small_env(n_envs=1), reward_term_head=("r2", 10.0), **SMALL)
    rows = np.zeros((3, model.observation_space.shape[0]), dtype=np.float32)
    with pytest.raises(
        ValueError, match="infos: a step's infos hold no 'r2', the reward term that reward_term_head reads"
    ):
        model.replay_buffer.add(rows, rows, np.zeros((3, 2)), np.zeros(3), np.zeros(3), [{}, {}, {}])


@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_reward_term_head_trains_each_head_on_its_own_target(algorithm):
    scale = 20.0
    model = algorithm(
        "MlpPolicy", small_env(), reward_term_head=("r2", scale), **dict(SMALL, learning_starts=200)
    ).learn(200)
    buffer = model.replay_buffer
    buffer.reward_terms[:] = -0.1 * np.random.default_rng(0).random(buffer.reward_terms.shape)  # r2 in every row
    before = copy.deepcopy(model.policy)
    model.set_logger(configure(None, [""]))
    np.random.seed(3)
    th.manual_seed(3)
    model.train(gradient_steps=1, batch_size=16)
    np.random.seed(3)
    th.manual_seed(3)
    replay = buffer.sample(16)
    with th.no_grad():
        next_actions = before.actor_target(replay.next_observations)
        if model.target_policy_noise > 0:
            noise = (th.randn_like(next_actions) * model.target_policy_noise).clamp(-0.5, 0.5)
            next_actions = (next_actions + noise).clamp(-1, 1)
        heads = before.critic_target.outputs(replay.next_observations, next_actions)  # (critics, B, N, 2)
        q_values = heads[..., 0] + heads[..., 1] / scale
        chosen = heads[0]
        if model.n_critics == 2:  # both heads of the critic whose Q is the lesser
            chosen = th.where((q_values[1] < q_values[0]).unsqueeze(-1), heads[1], heads[0])
        r2 = replay.reward_terms
        head_rewards = th.stack([replay.rewards - r2, scale * r2], dim=-1)
        targets = head_rewards + model.gamma * (1 - replay.dones).unsqueeze(-1) * chosen
        expected = ((before.critic.outputs(replay.observations, replay.actions) - targets) ** 2).sum() / 16
    assert model.logger.name_to_value["train/critic_loss"] == pytest.approx(expected.item(), rel=1e-5)


def test_reward_term_head_survives_save_load_and_is_validated(tmp_path):
    env = small_env()
    model = MATD3("MlpPolicy", env, reward_term_head=("r2", 10.0), **SMALL).learn(150)
    model.save(tmp_path / "model.zip")
    loaded = MATD3.load(tmp_path / "model.zip", env=env)
    assert loaded.reward_term_head == ("r2", 10.0) and loaded.critic.n_heads == 2
    observations, actions = th.randn(4, 3, env.observation_space.shape[0]), th.rand(4, 3, 2)
    th.testing.assert_close(loaded.critic(observations, actions), model.critic(observations, actions))
    loaded.learn(60, reset_num_timesteps=False)
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(ValueError, match=r"reward_term_head: expected \(info key, finite scale > 0\)"):
            MATD3("MlpPolicy", env, reward_term_head=("r2", bad))


# --- the general plugin: a foreign PettingZoo env with Box(0, 1) actions -----------------------------------------


def unit_box_env(n_envs: int = 2, num_cpus: int = 0, **env_kwargs):
    from unit_box_env import UnitBoxEnv

    return make_vec_env(n_envs, num_cpus, 0, env_fn=lambda: UnitBoxEnv(**env_kwargs))


class ActionRecorder(BaseCallback):
    """The observations each step acted on and the actions the env was sent for them."""

    def __init__(self) -> None:
        super().__init__()
        self.observations: list[np.ndarray] = []
        self.sent: list[np.ndarray] = []

    def _on_rollout_start(self) -> None:
        self.last = self.model._last_obs.copy()

    def _on_step(self) -> bool:
        self.observations.append(self.last)
        self.sent.append(self.locals["actions"].copy())
        self.last = self.locals["new_obs"].copy()
        return True


@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_actions_are_the_envs_own_on_every_path(algorithm):
    env = unit_box_env()
    model = algorithm("MlpPolicy", env, **dict(SMALL, learning_starts=0))
    assert model.n_agents == 3
    observations = env.reset()
    predicted, _ = model.predict(observations, deterministic=True)
    with th.no_grad():
        tanh = model.actor(th.as_tensor(observations).reshape(2, 3, -1)).reshape(6, 2).numpy()
    # predict (both paths): the actor's [-1, 1] rescaled to Box(0, 1)
    np.testing.assert_allclose(predicted, (tanh + 1) / 2, atol=1e-6)
    np.testing.assert_allclose(model.policy.predict(observations, deterministic=True)[0], predicted, atol=1e-6)
    # learn without noise: the env gets the actor's actions in its bounds, the buffer keeps them in [-1, 1]
    recorder = ActionRecorder()
    model.learn(12, callback=recorder)
    buffer = model.replay_buffer
    for step, (acted_on, sent) in enumerate(zip(recorder.observations, recorder.sent)):
        assert sent.min() >= 0 and sent.max() <= 1
        np.testing.assert_allclose(buffer.actions[step].reshape(6, 2), 2 * sent - 1, atol=1e-6)
        np.testing.assert_allclose(buffer.observations[step].reshape(6, -1), acted_on)
    # exploration noise stays in the bounds too
    noisy = algorithm("MlpPolicy", env, action_noise=NormalActionNoise(np.zeros(2), np.ones(2)), **SMALL)
    recorder = ActionRecorder()
    noisy.learn(90, callback=recorder)
    sent = np.concatenate(recorder.sent)
    assert sent.min() >= 0 and sent.max() <= 1 and np.abs(noisy.replay_buffer.actions).max() <= 1


def test_mpe2_simple_spread_acts_in_its_bounds_without_warnings():
    simple_spread_v3 = pytest.importorskip("mpe2.simple_spread_v3")
    env = make_vec_env(2, 0, 0, env_fn=lambda: simple_spread_v3.parallel_env(continuous_actions=True, max_cycles=5))
    model = MATD3("MlpPolicy", env, **dict(SMALL, learning_starts=10))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # MPE2 warns for every action outside Box(0, 1)
        model.learn(60)
    actions, _ = model.predict(env.reset())
    assert actions.shape == (6, 5) and actions.min() >= 0 and actions.max() <= 1


@pytest.mark.parametrize("algorithm", [MADDPG, MATD3])
def test_a_foreign_env_saves_and_loads_with_env(tmp_path, algorithm):
    env = unit_box_env()
    model = algorithm("MlpPolicy", env, seed=3, **{k: v for k, v in SMALL.items() if k != "seed"}).learn(90)
    observations = env.reset()
    model.save(tmp_path / "model.zip")
    loaded = algorithm.load(tmp_path / "model.zip", env=env)
    assert loaded.n_agents == 3
    np.testing.assert_array_equal(loaded.predict(observations)[0], model.predict(observations)[0])
    loaded.learn(30, reset_num_timesteps=False)
    with pytest.raises(ValueError, match="n_agents: 3, but the env's sub-envs have 4 agents each"):
        algorithm.load(tmp_path / "model.zip", env=unit_box_env(n_agents=4))


def test_seeded_training_on_a_foreign_env_is_reproducible():
    runs = [MATD3("MlpPolicy", unit_box_env(num_cpus=0), **SMALL).learn(120) for _ in range(2)]
    for first, second in zip(runs[0].policy.parameters(), runs[1].policy.parameters()):
        th.testing.assert_close(first, second)


@pytest.mark.parametrize("n_agents", [2, 4])
def test_n_agents_contradicting_the_env_is_refused(n_agents):
    with pytest.raises(ValueError, match=f"n_agents: {n_agents}, but the env's sub-envs have 3 agents each"):
        MATD3("MlpPolicy", unit_box_env(), n_agents=n_agents, **SMALL)


def test_supersuits_own_stack_is_refused_with_the_way_to_build_one():
    import supersuit
    from unit_box_env import UnitBoxEnv

    bare = supersuit.concat_vec_envs_v1(
        supersuit.pettingzoo_env_to_vec_env_v1(UnitBoxEnv()), 2, base_class="stable_baselines3"
    )
    with pytest.raises(ValueError, match=r"SuperSuit's own VecEnv stack .*make_vec_env\(env_fn=..."):
        MATD3("MlpPolicy", bare, **{k: v for k, v in SMALL.items() if k != "seed"})


def test_gradient_clipping_clips_every_agents_network_on_its_own():
    from stapp_sb3.maddpg.policies import clip_grad_norm_per_member

    net = StackedMLP(3, 4, [5], 2, nn.ReLU, False)
    net(th.randn(3, 7, 4)).square().sum().backward()
    grads = [parameter.grad.clone() for parameter in net.parameters()]
    clip_grad_norm_per_member(list(net.parameters()), 0.5)
    for member in range(3):  # as torch's clip_grad_norm_ on that member's slices alone
        alone = [nn.Parameter(grad[member].clone()) for grad in grads]
        for parameter, grad in zip(alone, grads):
            parameter.grad = grad[member].clone()
        th.nn.utils.clip_grad_norm_(alone, 0.5)
        for parameter, clipped in zip(alone, net.parameters()):
            th.testing.assert_close(clipped.grad[member], parameter.grad)


def test_max_grad_norm_trains_saves_and_is_validated(tmp_path):
    model = MADDPG("MlpPolicy", small_env(), max_grad_norm=0.5, share_actor=False, share_critic=False, **SMALL)
    model.learn(150)
    model.save(tmp_path / "model.zip")
    assert MADDPG.load(tmp_path / "model.zip").max_grad_norm == 0.5
    with pytest.raises(ValueError, match="max_grad_norm: expected None or a finite number > 0"):
        MADDPG("MlpPolicy", small_env(), max_grad_norm=0.0, **SMALL)
