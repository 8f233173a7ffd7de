"""SuperSuit vectorization of any PettingZoo ``ParallelEnv`` (MUTAPP by default) for Stable-Baselines3, with
SuperSuit 3.11's defects mended.

``make_vec_env`` stacks ``n_envs`` copies of the env, each contributing its ``n_agents`` agents as rows, into one
SB3 ``VecEnv`` of ``num_envs = n_envs * n_agents`` rows, laid out sub-env-major:

    row k * n_agents + i  =  (sub-env k, agent i, in ``possible_agents`` order)

so ``obs.reshape(n_envs, n_agents, obs_dim)`` regroups rows into joint observations (MADDPG relies on this, and
reads ``n_agents`` from the VecEnv).

What ``SubEnvVecEnv`` mends, without forking SuperSuit:

- ``seed()`` / ``TD3(..., seed=0)`` raised AttributeError on ``ConcatVecEnv`` / ``ProcConcatVec``;
- with ``num_cpus > 0``, process p passed ``seed + p`` and its sub-env j got ``seed + p + j``, so sub-envs shared
  seeds (and layouts). Here sub-env k always gets ``seed + k``, for any ``num_cpus``;
- ``get_attr`` / ``set_attr`` / ``env_method`` raised or returned nonsense;
- SuperSuit's SB3 wrapper folded truncations into ``dones`` and dropped them, so SB3's replay buffer treated time
  limits as terminal. Here ``infos[row]["TimeLimit.truncated"]`` is set from the truncation flags.

The sub-envs live in this process or in worker processes that SuperSuit owns and reaches through only a few
instructions. ``env_is_wrapped`` is one of them that carries any picklable argument to every sub-env and returns
their answers in row order, so it serves as the channel for seeding and attribute calls (``_SubEnvCall``); each
sub-env answers to a random token drawn in its own copy, which tells copies apart after SuperSuit clones them.

Assumptions of the stack (SuperSuit's): every agent has the same observation and action space (``make_vec_env``
refuses others and says how to pad them), and all agents of a sub-env are alive until its episode ends.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import supersuit
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
from supersuit.vector import MarkovVectorEnv

from stapp_sb3.envs.encoding import EncodedObservations, make_encoding
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.safety import ShieldedActions


@dataclass
class _SubEnvCall:
    """An instruction for the sub-envs: ``kind`` is "token", "seed", "get_attr", "set_attr" or "env_method";
    ``per_token`` holds each addressed sub-env's argument (sub-envs not in it answer None)."""

    kind: str
    name: str = ""
    per_token: dict[str, Any] = field(default_factory=dict)


class _AddressableMarkovVectorEnv(MarkovVectorEnv):
    """SuperSuit's one-env-to-rows converter that also answers ``_SubEnvCall`` instructions."""

    def __init__(self, par_env: Any) -> None:
        super().__init__(par_env)
        self._token: str | None = None
        self._pending_seed: int | None = None

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, list[dict]]:
        if self._pending_seed is not None:  # set by a "seed" instruction: this sub-env's own seed
            seed, self._pending_seed = self._pending_seed, None
        return super().reset(seed=seed, options=options)

    def env_is_wrapped(self, wrapper_class: Any) -> list[Any]:
        if not isinstance(wrapper_class, _SubEnvCall):
            return super().env_is_wrapped(wrapper_class)
        if self._token is None:  # drawn in this copy, after SuperSuit's cloudpickle clone
            self._token = secrets.token_hex(8)
        call = wrapper_class
        if call.kind == "token":
            return [self._token]
        if self._token not in call.per_token:
            return [None]
        argument = call.per_token[self._token]
        env = self.par_env.unwrapped  # the env under its wrappers (MUTAPP: under any observation encoding)
        if call.kind == "seed":
            self._pending_seed = argument
            return [argument]
        if call.kind == "get_attr":
            return [getattr(env, call.name)]
        if call.kind == "set_attr":
            setattr(env, call.name, argument)
            return [None]
        if call.kind == "env_method":
            args, kwargs = argument
            return [getattr(env, call.name)(*args, **kwargs)]
        raise ValueError(f"unknown sub-env instruction {call.kind!r}")


class SubEnvVecEnv(VecEnvWrapper):
    """The SB3 ``VecEnv`` over SuperSuit's stack, with seeding, attribute access and timeouts mended.

    :param venv: ``concat_vec_envs_v1(..., base_class="stable_baselines3")`` of ``_AddressableMarkovVectorEnv``
    :param n_envs: number of sub-envs (copies of the PettingZoo env)
    :param n_agents: rows per sub-env: the agents of one sub-env, which MADDPG / MATD3 read from here
    """

    def __init__(self, venv: VecEnv, n_envs: int, n_agents: int) -> None:
        # Set before VecEnvWrapper.__init__, which already calls get_attr.
        self.n_envs = n_envs
        self.n_agents = n_agents
        self._gym_vec_env: Any = venv.venv  # type: ignore[attr-defined]  # SuperSuit's ConcatVecEnv / ProcConcatVec under its SB3 wrapper
        self._tokens: list[str] = self._gym_vec_env.env_is_wrapped(_SubEnvCall("token"))
        if len(set(self._tokens)) != n_envs:
            raise RuntimeError(f"expected {n_envs} distinct sub-envs, SuperSuit built {len(set(self._tokens))}")
        self._pending_seeds: list[int] | None = None
        super().__init__(venv)

    def _call(self, kind: str, name: str, per_sub_env: dict[int, Any]) -> list[Any]:
        """Send an instruction to the sub-envs given by index (sub-env k: rows k*n_agents .. k*n_agents+n_agents-1)."""
        call = _SubEnvCall(kind, name, {self._tokens[k]: value for k, value in per_sub_env.items()})
        return self._gym_vec_env.env_is_wrapped(call)

    def _sub_envs_of(self, indices: VecEnvIndices) -> list[int]:
        return sorted({row // self.n_agents for row in self._get_indices(indices)})

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Sub-env k gets ``seed + k`` at the next ``reset`` (the same for any ``num_cpus``)."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))
        self._pending_seeds = [seed + k for k in range(self.n_envs)]
        return [seed + row // self.n_agents for row in range(self.num_envs)]

    def reset(self) -> np.ndarray:
        if self._pending_seeds is not None:
            self._call("seed", "", dict(enumerate(self._pending_seeds)))
            self._pending_seeds = None
        observations = self.venv.reset()
        self.reset_infos = self.venv.reset_infos
        return observations  # type: ignore[return-value]

    def step_async(self, actions: np.ndarray) -> None:
        expected = (self.num_envs, *self.action_space.shape)  # type: ignore[misc]
        if np.shape(actions) != expected:
            raise ValueError(
                f"actions: expected an array of shape {expected} (one row per agent), got {np.shape(actions)}"
            )
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        # SuperSuit's SB3 wrapper would drop the truncation flags: take the gymnasium-style 5-tuple instead.
        observations, rewards, terminations, truncations, infos = self._gym_vec_env.step_wait()
        dones = np.logical_or(terminations, truncations)
        infos = [
            {**info, "TimeLimit.truncated": bool(truncated and not terminated)}
            for info, terminated, truncated in zip(infos, terminations, truncations)
        ]
        return observations, rewards, dones, infos

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        rows = self._get_indices(indices)
        answers = self._call("get_attr", attr_name, dict.fromkeys(self._sub_envs_of(rows)))
        return [answers[row // self.n_agents] for row in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", attr_name, dict.fromkeys(self._sub_envs_of(indices), value))

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Calls the method once per sub-env and returns its answer for each addressed row."""
        rows = self._get_indices(indices)
        answers = self._call(
            "env_method", method_name, dict.fromkeys(self._sub_envs_of(rows), (method_args, method_kwargs))
        )
        return [answers[row // self.n_agents] for row in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


def make_vec_env(
    n_envs: int = 8,
    num_cpus: int = 0,
    seed: int | None = None,
    *,
    env_fn: Callable[[], ParallelEnv] | None = None,
    observation_encoding: str = "spec",
    shield: bool = False,
    **env_kwargs: Any,
) -> VecEnv:
    """SB3 ``VecEnv`` of ``n_envs`` copies of a PettingZoo ``ParallelEnv``, ``n_envs * n_agents`` rows (row
    ``k * n_agents + i`` = sub-env k, agent i); ``vec_env.n_agents`` is the number of agents of one sub-env.

    :param n_envs: copies of the PettingZoo env
    :param num_cpus: worker processes (0: all in this process)
    :param seed: sub-env k is seeded with ``seed + k`` at the first reset, for any ``num_cpus`` (None: unseeded)
    :param env_fn: builds one ``ParallelEnv`` (any PettingZoo env whose agents share one observation and one action
        space and end their episodes together); None: MUTAPP, ``mutapp_v0.parallel_env(**env_kwargs)``
    :param observation_encoding: MUTAPP only: "spec" (the env's observations) or "assignment"
        (``stapp_sb3.envs.encoding``)
    :param shield: MUTAPP only: pass the actions through the safety filter before each step
        (``stapp_sb3.safety.ShieldedActions``)
    :param env_kwargs: MUTAPP only: keywords of ``mutapp_v0.parallel_env`` (validated there)
    """
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs: expected an integer >= 1, got {n_envs!r}")
    if isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 0:
        raise ValueError(f"num_cpus: expected an integer >= 0, got {num_cpus!r}")
    if env_fn is None:
        par_env = _mutapp_env(observation_encoding, shield, env_kwargs)
    else:
        mutapp_only = {"observation_encoding": observation_encoding != "spec", "shield": shield}
        mutapp_only.update(dict.fromkeys(env_kwargs, True))
        if any(mutapp_only.values()):
            names = ", ".join(name for name, given in mutapp_only.items() if given)
            raise ValueError(
                f"{names}: MUTAPP's options, which do not apply with env_fn (configure that env in env_fn)"
            )
        par_env = env_fn()
        _check_parallel_env(par_env)
    stacked = supersuit.concat_vec_envs_v1(
        _AddressableMarkovVectorEnv(par_env), n_envs, num_cpus=num_cpus, base_class="stable_baselines3"
    )
    vec_env = SubEnvVecEnv(stacked, n_envs, len(par_env.possible_agents))
    if seed is not None:
        vec_env.seed(seed)
    return VecMonitor(vec_env)


def _mutapp_env(observation_encoding: str, shield: bool, env_kwargs: dict) -> ParallelEnv:
    env = raw_env(**env_kwargs)
    encoding = make_encoding(observation_encoding, env)
    par_env = ShieldedActions(env) if shield else env
    if encoding is not None:
        par_env = EncodedObservations(par_env, encoding)
    return par_env


PAD_HINT = (
    "pad them to one space first, with the agent's index in the observation: env_fn=lambda: "
    "supersuit.agent_indicator_v0(supersuit.pad_action_space_v0(supersuit.pad_observations_v0(make_env()))) "
    "(docs/maddpg.md, 'Use it on your own env')"
)


def _check_parallel_env(env: Any) -> None:
    """What the row layout needs of a user's env: a ``ParallelEnv`` whose agents share one observation space and one
    action space."""
    if not all(hasattr(env, name) for name in ("possible_agents", "observation_space", "action_space", "step")):
        raise ValueError(f"env_fn: expected a function returning a PettingZoo ParallelEnv, it returned {env!r}")
    agents = list(env.possible_agents)
    if not agents:
        raise ValueError("env_fn: the env has no possible_agents")
    for kind in ("observation_space", "action_space"):
        first = getattr(env, kind)(agents[0])
        for agent in agents[1:]:
            if getattr(env, kind)(agent) != first:
                raise ValueError(
                    f"env_fn: agents {agents[0]!r} and {agent!r} have different {kind}s ({first} and "
                    f"{getattr(env, kind)(agent)}); the VecEnv rows need one space for every agent: {PAD_HINT}"
                )
