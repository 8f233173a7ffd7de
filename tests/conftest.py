"""Shared fixtures: where the read-only ``shared/`` material is, and a builder of explicit layouts."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# CI checks the repo out beside ``shared/``; STAPP_SHARED_DIR points elsewhere when it is not there.
SHARED_DIR = Path(os.environ.get("STAPP_SHARED_DIR", Path(__file__).resolve().parents[2] / "shared"))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not SHARED_DIR.is_dir():
        pytest.skip(f"shared material not found at {SHARED_DIR} (set STAPP_SHARED_DIR)")
    return SHARED_DIR


@pytest.fixture(scope="session")
def public_scenario_files(shared_dir: Path) -> list[Path]:
    files = sorted((shared_dir / "scenarios").glob("public-*.json"))
    if not files:
        pytest.skip(f"no public-*.json scenario sets in {shared_dir / 'scenarios'}")
    return files


def make_scenario(agents, targets, threats=(), target_velocities=None, scenario_id="test"):
    """One ``stapp-scenarios/1`` entry, as ``reset(options={"scenario": ...})`` takes it."""
    entry = {
        "id": scenario_id,
        "agents": [list(map(float, point)) for point in agents],
        "targets": [list(map(float, point)) for point in targets],
        "threats": [list(map(float, point)) for point in threats],
    }
    if target_velocities is not None:
        entry["target_velocities"] = [list(map(float, point)) for point in target_velocities]
    return entry
