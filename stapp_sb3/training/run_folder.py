"""A run folder's name and its record ``run_info.json`` (revision, wall time, segments), and the SB3 log a resume
moves aside."""

from __future__ import annotations

import functools
import json
import subprocess
import time
from pathlib import Path
from typing import Any

from stapp_sb3.atomic_write import write_json_atomic
from stapp_sb3.training.config import TrainConfig, env_name


def new_run_dir(config: TrainConfig) -> Path:
    name = f"{env_name(config)}__{config.algo}__{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = Path(config.log_dir) / name
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = Path(config.log_dir) / f"{name}-{suffix}"
    return run_dir


@functools.cache
def git_revision() -> str:
    """The revision of the source tree this package runs from ("unknown" outside a git checkout), read once per
    process: a long-lived worker (``stapp reproduce``, ``stapp tune``) keeps the code it imported, so a commit made
    while it runs must not be recorded as its runs' revision."""

    def git(*arguments: str) -> str:
        return subprocess.run(
            ["git", *arguments], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        revision = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return revision + ("-dirty" if dirty else "")


def read_run_info(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}


def write_run_info(path: Path, info: dict[str, Any]) -> None:
    write_json_atomic(path, {**read_run_info(path), **info})


def keep_previous_log(run_dir: Path, timesteps: int) -> None:
    """SB3's CSV writer truncates ``progress.csv``: move the earlier log aside as ``progress_until_{timesteps}.csv``
    (``-2``, ``-3``... when a run resumed from the same checkpoint before)."""
    previous = run_dir / "progress.csv"
    if not previous.exists():
        return
    target = run_dir / f"progress_until_{timesteps}.csv"
    copy = 1
    while target.exists():
        copy += 1
        target = run_dir / f"progress_until_{timesteps}-{copy}.csv"
    previous.rename(target)
