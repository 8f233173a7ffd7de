"""``ModelRecord``: what a model zip records beside SB3's own state, the env it was trained on and how it flies.

SB3's ``save`` writes a model's instance attributes into the zip's ``data`` (JSON for these plain values) and
``load`` sets them back, so the record lives on the model as four attributes of these names; this class is the one
place that writes or reads them (``stapp train`` and ``ship.py`` write, ``load_policy`` and ``stapp evaluate`` /
``record`` read). It imports nothing heavy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any


@dataclasses.dataclass(frozen=True)
class ModelRecord:
    """How a model flies, as its zip records it; the defaults are a zip that records nothing (SB3's own, or one
    saved before the record): the env's own observations, no arrival hold, no safety filter, no recorded env.

    :param env_config: the env's keyword arguments it was trained on (``raw_env(**env_config)``; ``stapp evaluate``
        and ``record`` fly it on that sigma and ``max_steps`` unless flags override)
    :param observation_encoding: what its networks read ("spec" or "assignment", ``stapp_sb3.envs.encoding``)
    :param arrival_radius: the arrival hold it flies with (``stapp_sb3.arrival``; 0: none)
    :param safety_filter: it flies behind the safety filter (``stapp_sb3.safety``)
    """

    env_config: dict[str, Any] = dataclasses.field(default_factory=dict)
    observation_encoding: str = "spec"
    arrival_radius: float = 0.0
    safety_filter: bool = False

    @classmethod
    def of(cls, model: Any) -> ModelRecord:
        """The record a model carries (built, or loaded from a zip)."""
        names = (field.name for field in dataclasses.fields(cls))
        return cls.from_data({name: getattr(model, name) for name in names if hasattr(model, name)})

    @classmethod
    def from_data(cls, data: Mapping[str, Any]) -> ModelRecord:
        """The record in a zip's ``data`` mapping (or a model's attributes); the default of each field it lacks."""
        return cls(**{field.name: data[field.name] for field in dataclasses.fields(cls) if field.name in data})

    def attach(self, model: Any) -> None:
        """Write this record on ``model``, for its flight now and for the zip its ``save`` writes."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            setattr(model, field.name, dict(value) if isinstance(value, dict) else value)

    def replace(self, **changes: Any) -> ModelRecord:
        return dataclasses.replace(self, **changes)
