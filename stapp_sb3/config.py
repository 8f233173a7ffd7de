"""Config schemas as dataclasses: one source for defaults, CLI flags, YAML keys and the logged table.

A field's type annotation decides its flag and its YAML check; its ``metadata["help"]`` is the flag's help.
Precedence: dataclass defaults < ``--config FILE`` (YAML) < flags given on the command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml

from stapp_sb3.atomic_write import write_text_atomic

ConfigT = TypeVar("ConfigT")


def option(
    default: Any,
    help: str,
    choices: tuple[Any, ...] | None = None,
    metavar: str | None = None,
    default_help: str | None = None,
) -> Any:
    """A dataclass field with its help text (and allowed values, if any). ``metavar`` names the flag's value in
    ``--help``; ``default_help`` is what ``--help`` says of the default in place of its value (e.g. "the model's own"
    for a None that defers to the model; "": nothing)."""
    metadata = {"help": help, "choices": choices, "metavar": metavar, "default_help": default_help}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def flag(name: str) -> str:
    """A field's command-line flag: ``n_uavs`` -> ``--n-uavs``."""
    return "--" + name.replace("_", "-")


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _split_optional(annotation: Any) -> tuple[Any, bool]:
    """``X | None`` -> (X, True); ``X`` -> (X, False)."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        members = [member for member in typing.get_args(annotation) if member is not type(None)]
        if len(members) == 1:
            return members[0], True
    return annotation, False


def check_value(name: str, annotation: Any, value: Any, choices: tuple[Any, ...] | None = None) -> Any:
    """``value`` converted to the field's type, or ValueError naming the field."""
    base, optional = _split_optional(annotation)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{name}: expected {getattr(base, '__name__', base)}, got null")
    if typing.get_origin(base) is list:
        (item_type,) = typing.get_args(base)
        if not isinstance(value, list):
            raise ValueError(f"{name}: expected a list, got {value!r}")
        return [check_value(f"{name}[{i}]", item_type, item) for i, item in enumerate(value)]
    if base is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected true or false, got {value!r}")
    elif base is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name}: expected an integer, got {value!r}")
    elif base is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name}: expected a finite number, got {value!r}")
        value = float(value)
    elif base is str:
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
    if choices is not None and value not in choices:
        raise ValueError(f"{name}: expected one of {list(choices)}, got {value!r}")
    return value


def config_from_dict(cls: type[ConfigT], values: dict[str, Any], source: str = "config") -> ConfigT:
    """Build ``cls`` from a mapping; unknown keys and wrong types are errors naming ``source`` and the key.

    Keys that ``cls.retired_keys()`` names (options of earlier versions, with the one value each may still carry)
    are dropped at that value, so a config written by an earlier version loads; at any other value they are errors
    that say what was found, since the run would differ from the one recorded."""
    if not isinstance(values, dict):
        raise ValueError(f"{source}: expected a mapping of option names to values")
    retired: dict[str, tuple[Any, str]] = getattr(cls, "retired_keys", dict)()
    for key in sorted(set(values) & set(retired)):
        inert, finding = retired[key]
        if values[key] != inert:
            raise ValueError(
                f"{source}: {key!r} was retired ({finding}); only {inert!r}, what runs now always do, is accepted,"
                f" got {values[key]!r}"
            )
    values = {key: value for key, value in values.items() if key not in retired}
    fields = {field.name: field for field in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = _field_types(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"{source}: unknown key {unknown[0]!r} (known: {', '.join(sorted(fields))})")
    checked = {}
    for key, value in values.items():
        try:
            checked[key] = check_value(key, hints[key], value, fields[key].metadata.get("choices"))
        except ValueError as error:
            raise ValueError(f"{source}: {error}") from None
    config = cls(**checked)
    validate = getattr(config, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as error:
            raise ValueError(f"{source}: {error}") from None
    return config


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping read with ``safe_load``; errors name the file."""
    try:
        with open(path, encoding="utf-8") as handle:
            document = yaml.safe_load(handle)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise ValueError(f"{path}: not valid YAML ({error})") from None
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise ValueError(f"{path}: expected a mapping of option names to values")
    return document


def save_yaml(path: str | Path, config: Any) -> None:
    write_text_atomic(path, yaml.safe_dump(dataclasses.asdict(config), sort_keys=False))


def add_config_arguments(
    parser: argparse.ArgumentParser, cls: type, title: str | None = None, required: tuple[str, ...] = ()
) -> None:
    """One ``--flag`` per field (underscores become dashes); flags not given stay absent from the namespace; the
    fields named in ``required`` are flags the command line must give. A class composed of dataclass bases (as
    ``TrainConfig`` is) gets one group per base, titled by its docstring; a flat one one group named ``title``."""
    hints = _field_types(cls)
    for group_title, fields in _field_groups(cls, title or f"{cls.__name__} options (also YAML keys of --config)"):
        group = parser.add_argument_group(group_title)
        for field in fields:
            _add_argument(group, field, hints[field.name], field.name in required)


def _field_groups(cls: type, title: str) -> list[tuple[str, list[dataclasses.Field]]]:
    """The fields of ``cls`` by the dataclass (``cls`` or a base) that declares them, in field order."""
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]
    groups = []
    for base in reversed(cls.__mro__):
        declared = base.__dict__.get("__annotations__", {})
        own = [field for field in fields if field.name in declared]
        if own:
            groups.append(((base.__doc__ or base.__name__).strip().rstrip("."), own))
    return groups if len(groups) > 1 else [(title, list(fields))]


def _add_argument(group: Any, field: dataclasses.Field, annotation: Any, required: bool) -> None:
    base, optional = _split_optional(annotation)
    default = field.default if field.default is not dataclasses.MISSING else field.default_factory()  # type: ignore[misc,operator]
    shown = field.metadata.get("default_help")
    help_text = field.metadata.get("help", "") + (
        "" if shown == "" else f" (default: {default if shown is None else shown})"
    )
    kwargs: dict[str, Any] = {"dest": field.name, "default": argparse.SUPPRESS, "help": help_text}
    if required:
        kwargs["required"] = True
    if field.metadata.get("metavar"):
        kwargs["metavar"] = field.metadata["metavar"]
    if field.metadata.get("choices"):
        kwargs["choices"] = field.metadata["choices"]
    if base is bool:
        group.add_argument(flag(field.name), action=argparse.BooleanOptionalAction, **kwargs)
    elif typing.get_origin(base) is list:
        (item_type,) = typing.get_args(base)
        group.add_argument(flag(field.name), nargs="+", type=item_type, **kwargs)
    else:
        group.add_argument(flag(field.name), type=_none_or(base) if optional else base, **kwargs)


def _none_or(base: type) -> Any:
    def parse(text: str) -> Any:
        return None if text.lower() in ("none", "null") else base(text)

    parse.__name__ = base.__name__
    return parse


def config_from_args(
    cls: type[ConfigT],
    args: argparse.Namespace,
    yaml_path: str | None = None,
    preset: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> ConfigT:
    """Defaults, then ``preset`` (values it derives from what was given), then the YAML file, then the flags."""
    values: dict[str, Any] = load_yaml(yaml_path) if yaml_path else {}
    names = {field.name for field in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values.update({name: value for name, value in vars(args).items() if name in names})
    if preset is not None:
        values = {**preset(values), **values}
    return config_from_dict(cls, values, str(yaml_path) if yaml_path else "flags")


def config_table(config: Any) -> str:
    """The hyperparameter table logged at the start of a run (markdown)."""
    rows = [f"|{field.name}|{getattr(config, field.name)}|" for field in dataclasses.fields(config)]
    return "\n".join(["|param|value|", "|-|-|", *rows])
