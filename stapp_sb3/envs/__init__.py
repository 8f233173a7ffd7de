"""The MUTAPP environment: ``mutapp_v0`` (PettingZoo), its core maths, scenario sets and observation encodings.
Names load on first use (PEP 562): importing a light submodule does not load PettingZoo."""

from __future__ import annotations

from typing import TYPE_CHECKING

from stapp_sb3.lazy_imports import lazy_getattr

if TYPE_CHECKING:
    from stapp_sb3.envs import mutapp_v0
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.envs.scenario import (
        Layout,
        ScenarioError,
        ScenarioSet,
        draw_scenario_set,
        generate_scenarios,
        load_scenarios,
        save_scenarios,
        shipped_scenario_sets,
    )

_LAZY = {
    "mutapp_v0": "stapp_sb3.envs.mutapp_v0",
    "raw_env": "stapp_sb3.envs.mutapp",
    **dict.fromkeys(
        (
            "Layout",
            "ScenarioError",
            "ScenarioSet",
            "draw_scenario_set",
            "generate_scenarios",
            "load_scenarios",
            "save_scenarios",
            "shipped_scenario_sets",
        ),
        "stapp_sb3.envs.scenario",
    ),
}
__all__ = [
    "Layout",
    "ScenarioError",
    "ScenarioSet",
    "draw_scenario_set",
    "generate_scenarios",
    "load_scenarios",
    "mutapp_v0",
    "raw_env",
    "save_scenarios",
    "shipped_scenario_sets",
]


__getattr__ = lazy_getattr(__name__, _LAZY)
