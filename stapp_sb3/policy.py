"""One small interface for everything that flies the UAVs: observations of all UAVs in, actions out.

SB3 models (TD3, DDPG), our MADDPG/MATD3, the classical planner and the random policy all satisfy it, so
evaluation, recording and reproduction never branch on the kind of policy.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from importlib import import_module
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from stapp_sb3.arrival import ArrivalHold
from stapp_sb3.envs.encoding import AssignmentEncoding, make_encoding
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.pretrained import ALIASES, PRETRAINED_DIR, verified_model_file
from stapp_sb3.safe_load import load_model

SHIELD_SUFFIX = "+shield"
ALGORITHM_BY_PREFIX = {
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "maddpg": "stapp_sb3.maddpg:MADDPG",
    "matd3": "stapp_sb3.maddpg:MATD3",
}


@runtime_checkable
class Policy(Protocol):
    """``act`` maps the observations of all UAVs, (n_uavs, obs_dim) float32, to their actions (n_uavs, 2)."""

    name: str

    def reset(self) -> None:
        """Called at the start of every episode (stateless policies do nothing)."""

    def act(self, observations: np.ndarray) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions in ``[-1, 1]^2`` from its own seeded generator."""

    def __init__(self, seed: int | None = 0) -> None:
        self.name = "random"
        self._seed = seed
        self._np_random = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self._np_random.uniform(-1.0, 1.0, size=(observations.shape[0], 2)).astype(np.float32)


class ModelPolicy:
    """A trained model (anything with SB3's ``predict``), acting deterministically on the VecEnv row layout.

    :param encoding: applied to the env's observations first (the ``observation_encoding`` the model was trained
        with, ``stapp_sb3.envs.encoding``); None: the model reads the env's observations as they are
    :param arrival: caps the model's actions where a UAV reaches its target (``stapp_sb3.arrival``); needs the
        assignment encoding, whose assigned targets it reads
    """

    def __init__(
        self,
        model: Any,
        name: str,
        encoding: AssignmentEncoding | None = None,
        arrival: ArrivalHold | None = None,
    ) -> None:
        if arrival is not None and encoding is None:
            raise ValueError(f"{name}: arrival_radius needs the assignment observation encoding (the model reads spec)")
        self.model = model
        self.name = name
        self.encoding = encoding
        self.arrival = arrival
        self.predict = _fastest_predict(model)

    @classmethod
    def for_env(cls, model: Any, name: str, env: Any, arrival_radius: float | None = None) -> ModelPolicy:
        """The model with the observation encoding it records (``ModelRecord``) and the arrival hold of
        ``arrival_radius`` (None: the one the model records; 0: off)."""
        record = ModelRecord.of(model)
        if arrival_radius is None:
            arrival_radius = record.arrival_radius
        arrival = ArrivalHold.for_env(arrival_radius, env.unwrapped) if arrival_radius else None
        return cls(model, name, make_encoding(record.observation_encoding, env), arrival)

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        if self.encoding is not None:
            observations = self.encoding.encode(observations)
        actions, _ = self.predict(observations, deterministic=True)
        if self.arrival is not None:
            actions = self.arrival.cap(actions, observations)
        return actions


def _fastest_predict(model: Any) -> Any:
    """``model.predict``, or for a MADDPG/MATD3 MLP actor on the CPU the same actions through
    ``stapp_sb3.maddpg.fast.NumpyActor`` (a handful of small matmuls decide faster in numpy; tested to agree)."""
    policy: Any = getattr(model, "policy", None)
    if type(policy).__module__ != "stapp_sb3.maddpg.policies" or policy.device.type != "cpu":
        return model.predict
    from stapp_sb3.maddpg.fast import NumpyActor

    try:
        return NumpyActor(model).predict
    except ValueError:  # an actor it does not run (another activation): torch's predict
        return model.predict


class EntityModelPolicy(ModelPolicy):
    """A model of the entity policy (``stapp_sb3.maddpg.entity``) flying any counts: its actor reads the env's
    entity layout (its weights do not depend on the counts). On the CPU it decides through
    ``stapp_sb3.maddpg.fast.NumpyEntityActor`` (the same actions, to float32 rounding; tested to agree)."""

    def __init__(self, model: Any, name: str, layout: Any) -> None:
        super().__init__(model, name)
        self.layout = layout
        policy = model.policy
        self.rows: Callable[[np.ndarray, Any], np.ndarray]  # actions for observation rows laid out as the layout
        if policy.device.type == "cpu":
            from stapp_sb3.maddpg.fast import NumpyEntityActor

            self.rows = NumpyEntityActor(policy.actor).rows
        else:
            self.rows = self._torch_rows

    def _torch_rows(self, observations: np.ndarray, layout: Any) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        with th.no_grad():
            rows = th.as_tensor(np.asarray(observations, dtype=np.float32), device=policy.device)
            return policy.actor.rows(rows, layout).cpu().numpy()

    def act(self, observations: np.ndarray) -> np.ndarray:
        actions = self.rows(observations, self.layout)
        return self.model.policy.unscale_action(actions) if getattr(self.model, "_rescale_actions", False) else actions


def flight_of(policy: Any) -> dict[str, Any]:
    """How a policy flies: the observation encoding its network reads, its arrival hold's radius and whether the
    safety filter overrides it (``stapp-eval/1``'s ``flight``). Planners and the random policy read the spec's
    observations with no helper."""
    from stapp_sb3.safety import SafetyFilter

    safety_filter = isinstance(policy, SafetyFilter)
    inner = policy.policy if safety_filter else policy
    encoding = getattr(inner, "encoding", None)
    arrival = getattr(inner, "arrival", None)
    return {
        "observation_encoding": "spec" if encoding is None else encoding.name,
        "arrival_radius": 0.0 if arrival is None else float(arrival.radius),
        "safety_filter": safety_filter,
    }


def recorded_env_config(spec: str) -> dict[str, Any]:
    """The env a model was trained on, as its zip (``env_config``) or, for a shipped name, its manifest records it;
    read from the zip's JSON, nothing unpickled; an earlier version's retired env arguments dropped at their inert
    values (``current_arguments``). Empty for planners, the random policy and zips without a record."""
    from stapp_sb3.envs.mutapp import current_arguments
    from stapp_sb3.pretrained import manifest

    name = spec.removesuffix(SHIELD_SUFFIX)
    name = ALIASES.get(name, name)  # load_policy warns of an old name
    if name in manifest():
        return current_arguments(manifest()[name].get("env", {}), f"{name}'s manifest entry")
    path = Path(name.partition(":")[2] if name.partition(":")[0] in ALGORITHM_BY_PREFIX else name)
    if not path.is_file():
        return {}
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError):
        return {}  # load_policy names what is wrong with the file
    if not isinstance(data, dict) or not isinstance(data.get("env_config"), dict):
        return {}
    return current_arguments(ModelRecord.from_data(data).env_config, f"{path}: env_config")


def _import(qualified: str) -> Any:
    module, _, attribute = qualified.partition(":")
    return getattr(import_module(module), attribute)


def shipped_policies() -> dict[str, Path]:
    """Names of the policies inside the package, with their model files (old names: ``pretrained.ALIASES``)."""
    return {path.stem: path for path in sorted(PRETRAINED_DIR.glob("*.zip"))}


def load_policy(
    spec: str, env: Any, seed: int | None = 0, device: str = "cpu", arrival_radius: float | None = None
) -> Policy:
    """Resolve a policy SPEC: ``random``, ``classical``, a shipped name, ``ALGO:PATH`` or a model PATH.

    :param env: the MUTAPP env (``raw_env``) the policy will fly; the classical planner takes its geometry
    :param arrival_radius: a model's arrival hold (``stapp_sb3.arrival``; None: the one the model records, 0: off)
    A ``+shield`` suffix (``matd3-assign-n3d2+shield``) wraps the policy in ``stapp_sb3.safety.SafetyFilter``.
    Model zips are loaded without unpickling anything in them (``stapp_sb3.safe_load``); a shipped name's file must
    match the sha256 its manifest entry records.
    """
    if spec.endswith(SHIELD_SUFFIX):
        inner = load_policy(spec[: -len(SHIELD_SUFFIX)], env, seed, device, arrival_radius)
        safety_filter = _import("stapp_sb3.safety:SafetyFilter")
        if isinstance(inner, safety_filter):  # a model that already flies behind the filter
            return inner
        return safety_filter.for_env(inner, env)
    if spec in ("random", "classical") and arrival_radius is not None:
        raise ValueError(f"--arrival-radius: applies to trained models only, not to the {spec} policy")
    if spec == "random":
        return RandomPolicy(seed)
    if spec == "classical":
        return _import("stapp_sb3.planners:ClassicalPlanner").for_env(env)
    shipped = shipped_policies()
    if spec in shipped or spec in ALIASES:
        return model_policy(load_model(verified_model_file(spec), device=device), spec, env, arrival_radius)
    prefix, _, rest = spec.partition(":")
    algorithm, path = (
        (_import(ALGORITHM_BY_PREFIX[prefix]), rest) if rest and prefix in ALGORITHM_BY_PREFIX else (None, spec)
    )
    if not Path(path).is_file():
        if algorithm is None:
            known = ", ".join(["random", "classical", *shipped])
            raise ValueError(f"--policy {spec!r}: no such model file or policy name (known names: {known})")
        raise ValueError(f"--policy {spec!r}: no such model file {path!r}")
    return model_policy(load_model(path, algorithm, device), spec, env, arrival_radius)


def model_policy(model: Any, spec: str, env: Any, arrival_radius: float | None = None) -> Policy:
    """``model`` flying ``env`` as it was trained to, as its ``ModelRecord`` says: with its observation encoding,
    its arrival hold (unless ``arrival_radius`` overrides it) and behind the safety filter if it records one.
    Refused if trained for another world (its observation size after its encoding, or its number of UAVs where its
    actors need it)."""
    policy = ModelPolicy.for_env(model, spec, env, arrival_radius)
    model_shape = model.observation_space.shape
    if policy.encoding is None:
        env_shape = env.observation_space(env.possible_agents[0]).shape
    else:
        env_shape = policy.encoding.observation_space.shape
    if policy.encoding is None and _is_entity_model(model):
        from stapp_sb3.maddpg.entity import mutapp_layout

        return model_policy_behind_filter(
            model, EntityModelPolicy(model, spec, mutapp_layout(env_shape[0], env.n_uavs, env.n_targets)), env
        )
    # MADDPG/MATD3 with one index-free shared actor fly any number of UAVs, as parameter-shared TD3 does
    any_number = getattr(getattr(model, "policy", None), "any_number_of_agents", False)
    model_uavs = None if any_number else getattr(model, "n_agents", None)
    if model_shape != env_shape or (model_uavs is not None and model_uavs != env.n_uavs):
        trained = f"{model_uavs} UAVs, " if model_uavs is not None else ""
        encoded = "" if policy.encoding is None else f"{policy.encoding.name}-encoded "
        raise ValueError(
            f"--policy {spec!r}: trained for {trained}{encoded}observations of size {model_shape[0]}, but this env "
            f"has {env.n_uavs} UAVs, {env.n_targets} targets and {env.n_threats} threats ({encoded}observations of "
            f"size {env_shape[0]}); fly it on the N it was trained for: --n-uavs and --n-threats, or a --scenarios"
            " set of that N (stapp scenarios --list)"
        )
    return model_policy_behind_filter(model, policy, env)


def model_policy_behind_filter(model: Any, policy: Policy, env: Any) -> Policy:
    """``policy`` behind the safety filter if its model records one (``ModelRecord``)."""
    if ModelRecord.of(model).safety_filter:
        return _import("stapp_sb3.safety:SafetyFilter").for_env(policy, env)
    return policy


def _is_entity_model(model: Any) -> bool:
    from stapp_sb3.maddpg.entity import EntityPolicy  # torch is loaded already: the model is a torch model

    return isinstance(getattr(model, "policy", None), EntityPolicy)
