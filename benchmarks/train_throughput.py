"""Training throughput on the MUTAPP VecEnv: env-steps/s of ``learn`` and gradient updates/s of ``train``.

Compares, in one process with interleaved repeats (medians reported):
- SB3's TD3 with parameter sharing (each VecEnv row is one agent's transition), the reference of issue 3;
- our MATD3 and MADDPG (joint transitions, centralized critics, networks batched over agents), on their defaults:
  one shared actor (MATD3's reads no UAV index, MADDPG's a one-hot UAV index), one shared critic trunk with a Q head
  per UAV; MATD3's actors ascend the sum of the critics at the current joint action (``policy_gradient="joint"``),
  MADDPG's eq. 4;
- the same two with ``share_actor=False, share_critic=False`` ("separate networks"): one actor and one critic (two
  for MATD3) per UAV, stacked; and MATD3 with ``share_critic=False`` only ("separate critics": the shared actor,
  a critic pair per UAV);
- MATD3 with eq. 4's policy gradient (``policy_gradient="replayed"``), and MATD3 with
  ``reward_term_head=("r2", 30)`` (a second Q head per UAV for the UAV-UAV penalty; ``stapp train``'s matd3
  default);
- per-agent-loop MADDPG and MATD3 written here: the losses and update of eqs. 3-4 with one actor and one (or two)
  critic modules per agent and a Python loop over agents, the way MADDPG is usually written (Lowe et al.'s model:
  the same model as "separate networks"): MADDPG's and MATD3's (eq. 4), and MATD3's with the joint policy
  gradient; each of our algorithms is compared with the loop of its own update.

Updates/s are medians over the repeats. A ratio against a per-agent loop is the median (with quartiles) of
``--pairs`` ratios, each of two blocks of 10 updates timed back to back: this machine's speed drifts within
seconds, which a ratio of two medians timed a minute apart carries and a pair shares.

Settings: 8 sub-envs, batch 256 (rows for TD3, joint transitions for the multi-agent ones), one gradient step per
vector step, 2 x 128 networks (``--critic-net-arch`` sets every critic's hidden sizes, the actors' stay). Each row
also gives the arithmetic of one update (matmul MFLOP, forward and backward, counted by
``torch.utils.flop_counter`` over two updates, so that a delayed actor step counts half): an update cannot run
faster than its matmuls, so the loop's arithmetic over ours bounds the updates/s ratio where matmuls
dominate the time, and only the loop's per-module overhead takes the ratio above it.

    python benchmarks/train_throughput.py            # N = 3 and 5
    python benchmarks/train_throughput.py --quick    # fewer steps, for a smoke run
    python benchmarks/train_throughput.py --n-uavs 5 --critic-net-arch 256 256    # wider critics

``--paired P`` prints only a focused comparison instead: env-steps/s of ``learn`` of the default MATD3 over SB3's
TD3 on the same VecEnv, in P interleaved pairs of blocks (each pair two blocks of 100 vector steps timed back to
back, which goes first alternating), median and range of the P ratios.

    OMP_NUM_THREADS=1 python benchmarks/train_throughput.py --n-uavs 5 --paired 15

``--profile`` prints where ``learn``'s time goes for TD3 and MATD3 (cProfile, ms per vector step, medians of
``--repeats`` interleaved runs): env stepping, the actions, the buffer, and the update's parts.

    OMP_NUM_THREADS=1 python benchmarks/train_throughput.py --n-uavs 5 --profile --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from torch import nn
from torch.nn import functional as F
from torch.utils.flop_counter import FlopCounterMode

from stapp_sb3 import MADDPG, MATD3, make_vec_env
from stapp_sb3.maddpg.policies import FUSED_ADAM

N_ENVS, BATCH, HIDDEN = 8, 256, [128, 128]


def mlp(in_dim: int, hidden: list[int], out_dim: int, squash: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for size in hidden:
        layers += [nn.Linear(in_dim, size), nn.ReLU()]
        in_dim = size
    layers.append(nn.Linear(in_dim, out_dim))
    if squash:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class PerAgentLoop:
    """Reference: MADDPG (eqs. 3-4) with a module per agent and a loop over agents, on a MADDPG's replay buffer.
    With ``n_critics=2, policy_delay=2, target_policy_noise=0.2`` it is MATD3's maths (twin critics with the
    minimum in the target, target policy smoothing, delayed actor and target updates); with
    ``policy_gradient="joint"`` the actors ascend the sum of the critics at the current joint action."""

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        n_critics: int = 1,
        policy_delay: int = 1,
        target_policy_noise: float = 0.0,
        target_noise_clip: float = 0.5,
        gamma: float = 0.95,
        tau: float = 0.01,
        policy_gradient: str = "replayed",
        critic_hidden: list[int] = HIDDEN,
    ) -> None:
        joint = n_agents * (obs_dim + 2)
        self.n_agents, self.gamma, self.tau = n_agents, gamma, tau
        self.policy_delay, self.noise, self.noise_clip = policy_delay, target_policy_noise, target_noise_clip
        self.policy_gradient = policy_gradient
        self.actors = [mlp(obs_dim, HIDDEN, 2, True) for _ in range(n_agents)]
        self.critics = [[mlp(joint, critic_hidden, 1, False) for _ in range(n_critics)] for _ in range(n_agents)]
        self.actor_targets = [mlp(obs_dim, HIDDEN, 2, True) for _ in range(n_agents)]
        self.critic_targets = [[mlp(joint, critic_hidden, 1, False) for _ in range(n_critics)] for _ in range(n_agents)]
        self.pairs = list(zip(self.actors, self.actor_targets)) + [
            pair for online, target in zip(self.critics, self.critic_targets) for pair in zip(online, target)
        ]
        for online, target in self.pairs:
            target.load_state_dict(online.state_dict())
        adam = {"lr": 1e-3, "fused": True} if FUSED_ADAM else {"lr": 1e-3}  # as our algorithms' default
        self.actor_optimizers = [th.optim.Adam(actor.parameters(), **adam) for actor in self.actors]
        self.critic_optimizers = [
            th.optim.Adam([p for critic in critics for p in critic.parameters()], **adam) for critics in self.critics
        ]
        self.n_updates = 0

    def update(self, replay) -> None:
        obs, actions, next_obs = replay.observations, replay.actions, replay.next_observations
        batch = obs.shape[0]
        self.n_updates += 1
        delayed = self.n_updates % self.policy_delay == 0
        for i in range(self.n_agents):
            with th.no_grad():
                next_actions = th.stack([self.actor_targets[j](next_obs[:, j]) for j in range(self.n_agents)], 1)
                if self.noise > 0:
                    smoothing = (th.randn_like(next_actions) * self.noise).clamp(-self.noise_clip, self.noise_clip)
                    next_actions = (next_actions + smoothing).clamp(-1, 1)
                next_input = th.cat([next_obs.reshape(batch, -1), next_actions.reshape(batch, -1)], 1)
                next_q = th.min(th.cat([target(next_input) for target in self.critic_targets[i]], 1), 1).values
                target = replay.rewards[:, i : i + 1] + (1 - replay.dones) * self.gamma * next_q[:, None]
            current = th.cat([obs.reshape(batch, -1), actions.reshape(batch, -1)], 1)
            critic_loss = sum(F.mse_loss(critic(current), target) for critic in self.critics[i])
            self.critic_optimizers[i].zero_grad()
            critic_loss.backward()
            self.critic_optimizers[i].step()
            if delayed and self.policy_gradient == "replayed":
                own = actions.clone()
                own[:, i] = self.actors[i](obs[:, i])
                actor_input = th.cat([obs.reshape(batch, -1), own.reshape(batch, -1)], 1)
                actor_loss = -self.critics[i][0](actor_input).mean()
                self.actor_optimizers[i].zero_grad()
                actor_loss.backward()
                self.actor_optimizers[i].step()
        if delayed and self.policy_gradient == "joint":
            joint = th.stack([self.actors[j](obs[:, j]) for j in range(self.n_agents)], 1)
            actor_input = th.cat([obs.reshape(batch, -1), joint.reshape(batch, -1)], 1)
            actor_loss = -sum(self.critics[i][0](actor_input).mean() for i in range(self.n_agents))
            for optimizer in self.actor_optimizers:
                optimizer.zero_grad()
            actor_loss.backward()
            for optimizer in self.actor_optimizers:
                optimizer.step()
        if delayed:
            with th.no_grad():
                for online, target in self.pairs:
                    for p, p_target in zip(online.parameters(), target.parameters()):
                        p_target.mul_(1 - self.tau).add_(self.tau * p)


SEPARATE = " (separate networks)"
SEPARATE_CRITICS = " (separate critics)"
EQ4 = " (eq. 4)"
HEAD = " (UAV-UAV head)"
VARIANTS = (SEPARATE, SEPARATE_CRITICS, EQ4, HEAD)


def build(name: str, n_uavs: int, critic_hidden: list[int] = HIDDEN, **policy_kwargs):
    env = make_vec_env(N_ENVS, seed=0, n_uavs=n_uavs, n_threats=2 if n_uavs == 3 else 4)
    common = dict(
        learning_starts=0,
        batch_size=BATCH,
        gamma=0.95,
        tau=0.01,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(2), 0.2 * np.ones(2)),
        policy_kwargs={
            "net_arch": HIDDEN if critic_hidden == HIDDEN else {"pi": HIDDEN, "qf": critic_hidden},
            **policy_kwargs,
        },
        seed=0,
        device="cpu",
    )
    base = name
    for variant in VARIANTS:
        base = base.removesuffix(variant)
    algorithm = {"td3": TD3, "matd3": MATD3, "maddpg": MADDPG}[base]
    if name.endswith(SEPARATE):
        common.update(share_actor=False, share_critic=False)
    if name.endswith(SEPARATE_CRITICS):
        common.update(share_critic=False)
    if name.endswith(EQ4):
        common.update(policy_gradient="replayed")
    if name.endswith(HEAD):
        common.update(reward_term_head=("r2", 30.0))
    model = algorithm("MlpPolicy", env, **common)
    model.learn(env.num_envs * 300)  # fill the buffer, warm up
    model.set_logger(configure(None, [""]))
    return model


def time_learn(model, vector_steps: int) -> float:
    started = time.perf_counter()
    model.learn(model.env.num_envs * vector_steps, reset_num_timesteps=False)
    return vector_steps * N_ENVS / (time.perf_counter() - started)  # env-steps/s (sub-env steps)


def time_updates(update, n_updates: int) -> float:
    started = time.perf_counter()
    for _ in range(n_updates):
        update()
    return n_updates / (time.perf_counter() - started)


def paired_ratios(update, reference, n_updates: int, pairs: int) -> list[float]:
    """updates/s of ``update`` over ``reference``'s, one ratio per pair of blocks of ``n_updates`` timed back to
    back (which goes first alternates)."""
    ratios = []
    for pair in range(pairs):
        if pair % 2:
            reference_rate, rate = time_updates(reference, n_updates), time_updates(update, n_updates)
        else:
            rate, reference_rate = time_updates(update, n_updates), time_updates(reference, n_updates)
        ratios.append(rate / reference_rate)
    return ratios


def matmul_mflop(update) -> float:
    """Matmul MFLOP of one update, the mean of two (MATD3 steps its actors every second update)."""
    counter = FlopCounterMode(display=False)
    with counter:
        update()
        update()
    return counter.get_total_flops() / 2 / 1e6


def paired_learn(models: dict, reference: str, vector_steps: int, pairs: int) -> dict[str, list[float]]:
    """env-steps/s of each model's ``learn`` over ``reference``'s, one ratio per pair of blocks timed back to back
    (which goes first alternates)."""
    ratios: dict[str, list[float]] = {name: [] for name in models if name != reference}
    for pair in range(pairs):
        for name in ratios:
            order = (name, reference) if pair % 2 == 0 else (reference, name)
            rates = {which: time_learn(models[which], vector_steps) for which in order}
            ratios[name].append(rates[name] / rates[reference])
    return ratios


def paired_main(args) -> None:
    """The focused comparison of ``--paired``."""
    (n_uavs,) = args.n_uavs
    print(
        f"torch {th.__version__}, {th.get_num_threads()} threads; N = {n_uavs}, {N_ENVS} sub-envs, batch {BATCH};"
        f" env-steps/s of learn, {args.paired} interleaved pairs of blocks of 100 vector steps; median (range)"
    )
    models = {name: build(name, n_uavs, HIDDEN) for name in ("td3", "matd3")}
    ratios = paired_learn(models, "td3", 100, args.paired)["matd3"]
    rates = {name: statistics.median(time_learn(model, 100) for _ in range(3)) for name, model in models.items()}
    print("| compared | ratio of env-steps/s, median (range) | env-steps/s, medians of 3 blocks after |")
    print("|---|---|---|")
    print(
        f"| MATD3 / TD3 | {statistics.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f})"
        f" | {rates['matd3']:.0f} / {rates['td3']:.0f} |"
    )


# Where ``learn``'s time goes: (label, function name, a part of its file's path, the name of its caller or None)
# whose cumulative cProfile time is summed (with a caller: only the calls from it). The update's forward passes are
# what is left of ``train`` after its other parts.
PROFILE_PARTS = (
    ("env step (VecEnv.step)", "step", "vec_env/base_vec_env.py", None),
    ("actions: predict", "predict", "common/base_class.py", None),
    ("actions: exploration noise", "__call__", "common/noise.py", None),
    ("replay buffer add", "add", "buffers.py", None),
    ("update: minibatch sample", "sample", "buffers.py", "train"),
    ("update: backward", "backward", "torch/_tensor.py", "train"),
    ("update: Adam step", "wrapper", "torch/optim/optimizer.py", "train"),
    ("update: zero_grad", "zero_grad", "torch/optim/optimizer.py", None),  # called through a wrapper
    ("update: polyak_update", "polyak_update", "common/utils.py", "train"),
    ("update: set_training_mode", "set_training_mode", "policies.py", "train"),
)


def profile_learn(model, vector_steps: int) -> dict[str, float]:
    """ms per vector step of ``learn`` and of each of ``PROFILE_PARTS`` under cProfile."""
    import cProfile
    import pstats

    profiler = cProfile.Profile()
    profiler.enable()
    model.learn(model.env.num_envs * vector_steps, reset_num_timesteps=False)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]

    def cumulative(function: str, path: str, caller: str | None = None) -> float:
        """The function's cumulative time; with ``caller``, of its calls from that function. Without, not counted
        again where a namesake of the same files calls it (SB3's ``set_training_mode`` calls its networks')."""
        total = 0.0
        for (file, _, name), row in stats.items():
            if name != function or path not in file:
                continue
            if caller is not None:
                total += sum(timing[3] for (_, _, calling), timing in row[4].items() if calling == caller)
            elif not all(calling == name and path in calling_file for calling_file, _, calling in row[4]):
                total += row[3]
        return total

    parts = {label: cumulative(function, path, caller) for label, function, path, caller in PROFILE_PARTS}
    train = cumulative("train", "maddpg/maddpg.py") + cumulative("train", "td3/td3.py")
    parts["update: forward passes, losses and the rest"] = train - sum(
        value for label, value in parts.items() if label.startswith("update:")
    )
    parts["learn, all"] = cumulative("learn", "common/off_policy_algorithm.py")
    return {label: 1e3 * value / vector_steps for label, value in parts.items()}


def matmul_share(model, n_updates: int) -> tuple[float, list[tuple[str, float]]]:
    """torch.profiler over ``n_updates`` of ``train(1, batch)``: the share of the operators' self CPU time in matrix
    products (mm, bmm, addmm, baddbmm, and their backward's), and the five operators of most self CPU time (ms an
    update)."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        for _ in range(n_updates):
            model.train(1, BATCH)
    events = [event for event in profiler.key_averages() if event.key.startswith("aten::")]
    total = sum(event.self_cpu_time_total for event in events)
    products = ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm")
    matmuls = sum(event.self_cpu_time_total for event in events if event.key in products)
    top = sorted(events, key=lambda event: -event.self_cpu_time_total)[:5]
    return matmuls / total, [(event.key, event.self_cpu_time_total / 1e3 / n_updates) for event in top]


def timed_learn(model, vector_steps: int) -> tuple[float, float]:
    """ms per vector step of ``learn``, and of the ``train`` calls within it."""
    in_train = [0.0]
    train = model.train

    def timed_train(*args, **kwargs):
        started = time.perf_counter()
        try:
            return train(*args, **kwargs)
        finally:
            in_train[0] += time.perf_counter() - started

    model.train = timed_train
    try:
        started = time.perf_counter()
        model.learn(model.env.num_envs * vector_steps, reset_num_timesteps=False)
        elapsed = time.perf_counter() - started
    finally:
        del model.train
    return 1e3 * elapsed / vector_steps, 1e3 * in_train[0] / vector_steps


def profile_main(args) -> None:
    """The breakdown of ``--profile``."""
    (n_uavs,) = args.n_uavs
    models = {name: build(name, n_uavs, HIDDEN) for name in ("td3", "matd3")}
    # Without a profiler first: a vector step of learn, and the part of it in train (timed around each call)
    steps: dict[str, list[float]] = {name: [] for name in models}
    updates: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.repeats):
        for name, model in models.items():
            step, update = timed_learn(model, 100)
            steps[name].append(step)
            updates[name].append(update)
    print(
        f"torch {th.__version__}, {th.get_num_threads()} threads; N = {n_uavs}, {N_ENVS} sub-envs, batch {BATCH};"
        f" ms per vector step, medians of {args.repeats} interleaved runs of 100 vector steps"
    )
    print("| without a profiler | TD3 (ms) | MATD3 (ms) | MATD3 - TD3 (ms) |")
    print("|---|---|---|---|")
    step = {name: statistics.median(values) for name, values in steps.items()}
    update = {name: statistics.median(values) for name, values in updates.items()}
    rest = {name: statistics.median(s - u for s, u in zip(steps[name], updates[name])) for name in models}
    rows = (
        ("a vector step of learn", step),
        ("its update (train)", update),
        ("the rest: env step, actions, buffer", rest),
    )
    for label, values in rows:
        print(f"| {label} | {values['td3']:.2f} | {values['matd3']:.2f} | {values['matd3'] - values['td3']:+.2f} |")
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in models}
    for _ in range(args.repeats):
        for name, model in models.items():
            runs[name].append(profile_learn(model, 100))
    print()
    print("| under cProfile (inflates Python calls) | TD3 (ms) | MATD3 (ms) | MATD3 - TD3 (ms) |")
    print("|---|---|---|---|")
    for label in runs["td3"][0]:
        td3, matd3 = (statistics.median(run[label] for run in runs[name]) for name in ("td3", "matd3"))
        print(f"| {label} | {td3:.2f} | {matd3:.2f} | {matd3 - td3:+.2f} |")
    print()
    for name, model in models.items():
        share, top = matmul_share(model, 50)
        tops = ", ".join(f"{key} {ms:.2f}" for key, ms in top)
        print(f"{name}: torch.profiler, matrix products {share:.0%} of operator self time; most (ms an update): {tops}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-uavs", type=int, nargs="+", default=[3, 5])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="short measurements")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (stapp train's default: 1)")
    parser.add_argument("--pairs", type=int, default=30, help="paired blocks of each ratio against a per-agent loop")
    parser.add_argument(
        "--critic-net-arch", type=int, nargs="+", default=HIDDEN, help="hidden layer sizes of every critic"
    )
    parser.add_argument("--paired", type=int, default=0, help="only the focused comparison, in this many pairs")
    parser.add_argument("--profile", action="store_true", help="only where learn's time goes, TD3 and MATD3")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.paired or args.profile:
        if len(args.n_uavs) != 1:
            parser.error("--paired and --profile: give one --n-uavs")
        (paired_main if args.paired else profile_main)(args)
        return
    vector_steps, n_updates = (60, 60) if args.quick else (400, 300)
    if args.pairs < 1:
        parser.error(f"--pairs: expected an integer >= 1, got {args.pairs}")
    if min(args.critic_net_arch) < 1:
        parser.error(f"--critic-net-arch: expected sizes >= 1, got {args.critic_net_arch}")
    critic_hidden = list(args.critic_net_arch)
    pairs = 4 if args.quick else args.pairs
    print(
        f"torch {th.__version__}, {th.get_num_threads()} threads; {N_ENVS} sub-envs, batch {BATCH},"
        f" actors {' x '.join(map(str, HIDDEN))}, critics {' x '.join(map(str, critic_hidden))};"
        f" {args.repeats} interleaved repeats, medians; ratios to a loop: median (quartiles) of {pairs} paired"
        f" blocks of 10 updates"
    )
    floors: list[str] = []
    print(
        "| N | algorithm | env-steps/s | updates/s | env-steps/s vs TD3 | updates/s vs its per-agent loop"
        " | matmul MFLOP an update | its loop's MFLOP over its own |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n_uavs in args.n_uavs:
        names = (
            "td3",
            "matd3",
            "maddpg",
            "matd3" + SEPARATE,
            "maddpg" + SEPARATE,
            "matd3" + SEPARATE_CRITICS,
            "matd3" + EQ4,
            "matd3" + HEAD,
        )
        models = {name: build(name, n_uavs, critic_hidden) for name in names}
        obs_dim = models["maddpg"].observation_space.shape[0]
        matd3_loop = dict(n_critics=2, policy_delay=2, target_policy_noise=0.2)
        loops = {
            "per-agent loop (maddpg)": PerAgentLoop(n_uavs, obs_dim, critic_hidden=critic_hidden),
            "per-agent loop (matd3)": PerAgentLoop(
                n_uavs, obs_dim, **matd3_loop, policy_gradient="joint", critic_hidden=critic_hidden
            ),
            f"per-agent loop (matd3{EQ4})": PerAgentLoop(n_uavs, obs_dim, **matd3_loop, critic_hidden=critic_hidden),
        }
        buffer = models["maddpg"].replay_buffer
        updates = {name: (lambda m=model: m.train(1, BATCH)) for name, model in models.items()}
        for name, loop in loops.items():
            updates[name] = lambda loop=loop, buffer=buffer: loop.update(buffer.sample(BATCH))
        mflop = {name: matmul_mflop(update) for name, update in updates.items()}
        env_rates: dict[str, list[float]] = {name: [] for name in models}
        update_rates: dict[str, list[float]] = {name: [] for name in updates}
        for _ in range(args.repeats):
            for name, model in models.items():
                env_rates[name].append(time_learn(model, vector_steps))
            for name, update in updates.items():
                update_rates[name].append(time_updates(update, n_updates))
        env_rate = {name: statistics.median(rates) for name, rates in env_rates.items()}
        update_rate = {name: statistics.median(rates) for name, rates in update_rates.items()}
        for name, update in updates.items():
            steps = f"{env_rate[name]:.0f}" if name in env_rate else "-"
            ratio = f"{env_rate[name] / env_rate['td3']:.2f}x" if name in env_rate else "-"
            # the loop of the same maths; the UAV-UAV head's is the plain MATD3's (its extra head is ours alone)
            reference = (
                f"per-agent loop ({name.removesuffix(SEPARATE).removesuffix(SEPARATE_CRITICS).removesuffix(HEAD)})"
            )
            loop_ratio = "-"
            if reference in update_rate:
                ratios = paired_ratios(update, updates[reference], 10, pairs)
                low, middle, high = np.percentile(ratios, [25, 50, 75])
                loop_ratio = f"{middle:.1f}x ({low:.1f}-{high:.1f})"
            arithmetic = f"{mflop[reference] / mflop[name]:.2f}x" if reference in mflop else "-"
            print(
                f"| {n_uavs} | {name} | {steps} | {update_rate[name]:.0f} | {ratio} | {loop_ratio}"
                f" | {mflop[name]:.0f} | {arithmetic} |"
            )
        # The same update on 4 joint transitions: what is left does not scale with the batch (Python, autograd,
        # dispatch, and Adam over all parameters)
        floor = statistics.median(time_updates(lambda m=models["matd3"]: m.train(1, 4), n_updates) for _ in range(3))
        floors.append(f"N = {n_uavs}: {1e3 / update_rate['matd3']:.2f} ms at batch {BATCH}, {1e3 / floor:.2f} ms at 4")
    print("MATD3 update time (medians):", "; ".join(floors))


if __name__ == "__main__":
    main()
