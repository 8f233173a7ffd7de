"""Trained policies shipped inside the package, loadable by name (``stapp evaluate --policy matd3-assign-n3d2``).

A name says what flies: ``<algo>-<observation encoding>-n<UAVs>d<threats>[-moving]``, e.g. ``matd3-assign-n5d4``,
MATD3 on the assignment encoding trained at 5 UAVs and 4 threats; ``stapp evaluate --list`` adds the arrival hold
and the safety filter each flies with. ``ALIASES`` keeps the names of 0.2.1 loadable, with a ``FutureWarning``.

``manifest.json`` records, for every ``<name>.zip``, the exact ``stapp train`` command, the seed, the algorithm,
the wall time, the timesteps and the git revision of the training run, and the sha256 of the zip, checked before
it is loaded. ``python -m stapp_sb3.training.ship`` copies a run's model here and writes its entry.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

PRETRAINED_DIR = Path(__file__).parent
MANIFEST = PRETRAINED_DIR / "manifest.json"
# Old name -> current name: the names of 0.2.1 said "maddpg" for MATD3 and nothing of the helpers it flies with.
ALIASES = {
    "maddpg-n3d2": "matd3-assign-n3d2",
    "maddpg-n3d2-moving": "matd3-assign-n3d2-moving",
    "maddpg-n5d4": "matd3-assign-n5d4",
    "td3-n5d4": "td3-assign-n5d4",
}


def manifest() -> dict[str, dict[str, Any]]:
    """Name -> entry of every shipped policy."""
    return json.loads(MANIFEST.read_text(encoding="utf-8")) if MANIFEST.exists() else {}


def flight_summary(entry: dict[str, Any]) -> str:
    """What a manifest entry flies, in words: "MATD3 on the assignment encoding, arrival hold, safety filter"."""
    hold = "arrival hold" if entry.get("arrival_radius") else "no arrival hold"
    safety_filter = "no safety filter" if entry.get("safety_filter", "none") == "none" else "safety filter"
    return f"{entry['algo'].upper()} on the {entry['observation_encoding']} encoding, {hold}, {safety_filter}"


def current_name(name: str) -> str:
    """The shipped name ``name`` now has (``ALIASES``), with a ``FutureWarning`` for an old one; others unchanged."""
    new = ALIASES.get(name)
    if new is None:
        return name
    warnings.warn(
        f"{name} is now {new} ({flight_summary(manifest()[new])}); the old name will go in a later release",
        FutureWarning,
        stacklevel=4,  # current_name <- verified_model_file <- load_policy <- its caller
    )
    return new


def verified_model_file(name: str) -> Path:
    """The model file of the shipped policy ``name`` (an old name: its current one), after checking it against the
    sha256 its manifest records."""
    from stapp_sb3.safe_load import file_sha256  # loads torch: stapp evaluate --list reads the manifest only

    name = current_name(name)
    path = PRETRAINED_DIR / f"{name}.zip"
    expected = manifest().get(name, {}).get("sha256")
    if expected is None:
        raise ValueError(f"{path}: the manifest {MANIFEST} records no sha256 for {name!r}; refusing to load it")
    actual = file_sha256(path)
    if actual != expected:
        raise ValueError(
            f"{path}: sha256 {actual} differs from the {expected} that {MANIFEST.name} records (the file was changed "
            "after shipping; reinstall stapp_sb3)"
        )
    return path
