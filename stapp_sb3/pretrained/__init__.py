"""Trained policies shipped inside the package, loadable by name (``stapp evaluate --policy maddpg-n3d2``).

``manifest.json`` records, for every ``<name>.zip``, the exact ``stapp train`` command, the seed, the algorithm,
the wall time, the timesteps and the git revision of the training run. ``python -m stapp_sb3.pretrained.ship``
copies a run's model here and writes its entry.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

PRETRAINED_DIR = Path(__file__).parent
MANIFEST = PRETRAINED_DIR / "manifest.json"


def manifest() -> dict[str, dict[str, Any]]:
    """Name -> entry of every shipped policy."""
    return json.loads(MANIFEST.read_text(encoding="utf-8")) if MANIFEST.exists() else {}
