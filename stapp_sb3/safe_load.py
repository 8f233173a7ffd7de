"""Load an SB3 model zip to fly it (evaluate, record, replay) without unpickling anything the zip holds.

SB3 stores what JSON cannot hold in the zip's ``data`` file as cloudpickle (``{":serialized:": base64}``), and its
``load`` unpickles those entries: a crafted zip runs code. Here ``data`` is read as JSON and every serialized entry
is rebuilt instead, and handed to ``load`` as ``custom_objects``, which SB3 then never deserializes:

- ``observation_space``, ``action_space``: the ``Box`` of the shape, dtype and bounds the JSON records;
- ``lr_schedule``, ``critic_lr_schedule``: constant schedules of the recorded ``learning_rate`` (and
  ``critic_learning_rate``); ``policy_kwargs``: its JSON items, with ``critic_lr_schedule`` rebuilt likewise;
- the policy class, the replay buffer class, action noise, ``train_freq``, the last observations and the episode
  buffers: the values a new model of the algorithm starts with (training state that prediction never reads), the
  policy class checked against the module and class the JSON names; MADDPG's parameter lists: rebuilt by its
  ``_setup_model``.

A serialized entry outside this list is refused with an error naming the file and the key. The tensors (``.pth``)
are read with ``torch.load(weights_only=True)`` first (``check_tensors``), which refuses anything but tensors and
plain containers.
A model loaded this way predicts; to train on, load it with the algorithm's own ``load`` (trusted files only).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
import zipfile
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import FloatSchedule

SERIALIZED = ":serialized:"
# Which algorithm class loads a zip, by the module of the policy class recorded in SB3's "data" file.
# TD3 loads DDPG's zips too (DDPG is TD3 configured); MADDPG loads MATD3's likewise.
ALGORITHM_BY_POLICY_MODULE = {
    "stable_baselines3.td3.policies": "stable_baselines3:TD3",
    "stapp_sb3.maddpg.policies": "stapp_sb3.maddpg:MADDPG",
    "stapp_sb3.maddpg.entity": "stapp_sb3.maddpg:MADDPG",
}
SPACES = ("observation_space", "action_space")
SCHEDULES = ("lr_schedule", "critic_lr_schedule")
# Taken from a new model of the algorithm: training state that prediction does not read, and the parameter lists
# that MADDPG's _setup_model builds again on load.
FROM_ALGORITHM = (
    "replay_buffer_class",
    "action_noise",
    "train_freq",
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "_actor_parameters",
    "_critic_parameters",
    "_target_parameters",
    "_online_parameters",
)
ALLOWED = ("policy_class", "policy_kwargs", *SPACES, *SCHEDULES, *FROM_ALGORITHM)
_MAX_DATA_BYTES = 64 * 2**20
_FUNCTION_OF_CLASS = re.compile(r"^<function (\w+)\.")


def _import(qualified: str) -> Any:
    module, _, attribute = qualified.partition(":")
    return getattr(import_module(module), attribute)


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(2**20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_data(path: str | Path) -> dict[str, Any]:
    """The JSON of the zip's ``data`` file, nothing deserialized; ValueError naming ``path`` if it is not one."""
    try:
        with zipfile.ZipFile(path) as archive:
            if archive.getinfo("data").file_size > _MAX_DATA_BYTES:
                raise ValueError(f"{path}: its data file is over {_MAX_DATA_BYTES // 2**20} MiB")
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a Stable-Baselines3 model zip ({error})") from None
    if not isinstance(data, dict) or not isinstance(data.get("policy_class"), dict):
        raise ValueError(f"{path}: not a Stable-Baselines3 model zip (no policy_class in its data file)")
    return data


def algorithm_for(path: str | Path, data: dict[str, Any]) -> type[BaseAlgorithm]:
    module = data["policy_class"].get("__module__")
    if module not in ALGORITHM_BY_POLICY_MODULE:
        raise ValueError(f"{path}: policy class from {module!r}, which stapp_sb3 cannot load")
    return _import(ALGORITHM_BY_POLICY_MODULE[module])


def algorithm_of(path: str | Path) -> type[BaseAlgorithm]:
    """The algorithm class that loads an SB3 zip, read from the policy class it records."""
    return algorithm_for(path, read_data(path))


def _number(path: str | Path, data: dict[str, Any], key: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{path}: data key {key!r} is {value!r}, expected a number")
    return float(value)


def _box(path: str | Path, key: str, entry: dict[str, Any]) -> spaces.Box:
    """The ``Box`` a serialized space's JSON describes (its ``_shape``, ``dtype``, and ``low``/``high`` as printed)."""
    if entry.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        raise ValueError(f"{path}: data key {key!r} is a {entry.get(':type:')}, stapp_sb3 rebuilds Box spaces only")
    try:
        shape = tuple(int(size) for size in entry["_shape"])
        dtype = np.dtype(entry["dtype"])
        low, high = (
            np.array(entry[name].replace("[", " ").replace("]", " ").split(), dtype=dtype).reshape(shape)
            for name in ("low", "high")
        )
        return spaces.Box(low, high, shape, dtype)  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f"{path}: data key {key!r} is not a Box this loader can rebuild ({error})") from None


def _schedule(path: str | Path, data: dict[str, Any], key: str) -> FloatSchedule:
    if key == "critic_lr_schedule" and data.get("critic_learning_rate") is not None:
        return FloatSchedule(_number(path, data, "critic_learning_rate"))
    return FloatSchedule(_number(path, data, "learning_rate"))


def _policy_kwargs(path: str | Path, data: dict[str, Any], entry: dict[str, Any]) -> dict[str, Any]:
    """A serialized ``policy_kwargs``: its JSON items (SB3 keeps those as they are), ``critic_lr_schedule`` rebuilt;
    an item SB3 could only print (a class, a function) is refused."""
    kwargs = {}
    for name, value in entry.items():
        if name.startswith(":") and name.endswith(":"):
            continue
        if name == "critic_lr_schedule":
            kwargs[name] = _schedule(path, data, name)
        elif isinstance(value, str) and value.startswith("<") and value.endswith(">"):
            raise ValueError(f"{path}: policy_kwargs[{name!r}] is {value}, which stapp_sb3 does not rebuild")
        else:
            kwargs[name] = value
    return kwargs


def _policy_class(path: str | Path, algorithm: type[BaseAlgorithm], entry: dict[str, Any]) -> type:
    """The algorithm's policy class (one of its ``policy_aliases``) that the JSON names: its module, and the class
    its methods belong to."""
    named = {
        match.group(1)
        for value in entry.values()
        if isinstance(value, str) and (match := _FUNCTION_OF_CLASS.match(value))
    }
    policy_classes: list[type] = list(dict.fromkeys(algorithm.policy_aliases.values()))
    for policy_class in policy_classes:
        if entry.get("__module__") == policy_class.__module__ and (not named or policy_class.__name__ in named):
            return policy_class
    found = f"{entry.get('__module__')}.{'/'.join(sorted(named)) or '?'}"
    loadable = ", ".join(f"{policy_class.__module__}.{policy_class.__name__}" for policy_class in policy_classes)
    raise ValueError(f"{path}: policy class {found}, stapp_sb3 loads {loadable}")


def custom_objects(path: str | Path, algorithm: type[BaseAlgorithm], data: dict[str, Any]) -> dict[str, Any]:
    """A rebuilt value for every serialized entry of ``data``; ValueError naming ``path`` and the first entry that
    is not on the allow-list (nothing of it deserialized)."""
    serialized = [key for key, value in data.items() if isinstance(value, dict) and SERIALIZED in value]
    for key in serialized:
        if key not in ALLOWED:
            raise ValueError(
                f"{path}: data key {key!r} is pickled code or data, which stapp_sb3 does not unpickle (it rebuilds "
                f"only {', '.join(ALLOWED)}); load a file you trust with the algorithm's own load()"
            )
    fresh = algorithm("MlpPolicy", env=None, _init_setup_model=False)  # type: ignore[call-arg, arg-type]
    objects: dict[str, Any] = {}
    for key in serialized:
        if key == "policy_class":
            objects[key] = _policy_class(path, algorithm, data[key])
        elif key == "policy_kwargs":
            objects[key] = _policy_kwargs(path, data, data[key])
        elif key in SPACES:
            objects[key] = _box(path, key, data[key])
        elif key in SCHEDULES:
            objects[key] = _schedule(path, data, key)
        else:
            objects[key] = getattr(fresh, key, None)
    return objects


def check_tensors(path: str | Path) -> None:
    """Refuse a zip whose ``.pth`` files hold anything but tensors and plain containers: each is read here with
    ``torch.load(weights_only=True)`` before SB3 reads it (the installed SB3, 2.9, passes ``weights_only=True`` too,
    and torch >= 2.6 defaults to it; this check does not depend on either)."""
    with zipfile.ZipFile(path) as archive:
        for name in archive.namelist():
            if name.endswith(".pth"):
                try:
                    with archive.open(name) as handle:
                        th.load(handle, map_location="cpu", weights_only=True)
                except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, zipfile.BadZipFile) as error:
                    first = str(error).splitlines()[0] if str(error) else type(error).__name__
                    raise ValueError(
                        f"{path}: {name} is not tensors only, refused by torch.load(weights_only=True) ({first})"
                    ) from None


def load_model(path: str | Path, algorithm: type[BaseAlgorithm] | None = None, device: str = "cpu") -> BaseAlgorithm:
    """The model of the zip at ``path``, for prediction, loaded without unpickling (see the module docstring).

    :param algorithm: the class to load it with (None: the one its policy class names, ``algorithm_of``)
    """
    data = read_data(path)
    algorithm = algorithm or algorithm_for(path, data)
    objects = custom_objects(path, algorithm, data)
    check_tensors(path)
    try:
        return algorithm.load(path, device=device, custom_objects=objects)
    except (KeyError, TypeError, ValueError, RuntimeError, AssertionError) as error:
        raise ValueError(
            f"{path}: not a model {algorithm.__name__} can load ({type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else 'no detail'})"
        ) from None
