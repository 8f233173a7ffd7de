"""Checkpoints of a run: model zips and the newest replay buffer, written atomically, and the newest complete one
found again for ``--resume``."""

from __future__ import annotations

import pickle
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm

from stapp_sb3.atomic_write import atomic_path


def save_model(model: BaseAlgorithm, path: Path) -> None:
    with atomic_path(path) as temporary:
        model.save(temporary)


def replay_buffer_path(checkpoint_dir: Path, timesteps: int) -> Path:
    return checkpoint_dir / f"replay_buffer_{timesteps}_steps.pkl"


def save_checkpoint(model: BaseAlgorithm, checkpoint_dir: Path, with_replay_buffer: bool) -> Path:
    """``model_{N}_steps.zip`` and (``with_replay_buffer``) ``replay_buffer_{N}_steps.pkl``, each written
    atomically, the buffer first. Buffers are large: once both files of step N are in place, the others go, so the
    newest pair is the only one with a buffer (a kill before that leaves the previous pair whole)."""
    path = checkpoint_dir / f"model_{model.num_timesteps}_steps.zip"
    buffer = replay_buffer_path(checkpoint_dir, model.num_timesteps)
    with_replay_buffer = with_replay_buffer and hasattr(model, "save_replay_buffer")
    if with_replay_buffer:
        with atomic_path(buffer) as temporary:
            model.save_replay_buffer(temporary)  # type: ignore[attr-defined]
    save_model(model, path)
    if with_replay_buffer:
        for older in checkpoint_dir.glob("replay_buffer*.pkl"):
            if older != buffer:
                older.unlink()
    return path


def checkpoint_step(path: Path) -> int:
    return int(re.findall(r"model_(\d+)_steps", path.name)[0])


def zip_problem(path: Path) -> str | None:
    """Why ``path`` is not a whole SB3 model zip (None: it is one)."""
    try:
        with zipfile.ZipFile(path) as archive:
            corrupt = archive.testzip()
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError) as error:
        return f"not a readable zip ({error})"
    if corrupt is not None:
        return f"entry {corrupt!r} fails its CRC check"
    return None if "data" in names else "no 'data' entry (not an SB3 model)"


@dataclass
class Checkpoint:
    model: Path
    replay_buffer: Path | None


def latest_checkpoint(run_dir: Path, with_replay_buffer: bool = False) -> Checkpoint:
    """The newest complete checkpoint of ``run_dir``: a whole model zip and (``with_replay_buffer``) the replay
    buffer of the same step. Newer incomplete ones are named on the terminal and skipped."""
    checkpoint_dir = run_dir / "checkpoints"
    models = sorted(checkpoint_dir.glob("model_*_steps.zip"), key=checkpoint_step, reverse=True)
    if not models:
        raise ValueError(f"--resume {run_dir}: no checkpoints/model_*_steps.zip to resume from")
    legacy = checkpoint_dir / "replay_buffer.pkl"  # before 0.3: one buffer, overwritten, of the newest model
    for newest, model in enumerate(models):
        buffer = replay_buffer_path(checkpoint_dir, checkpoint_step(model))
        if newest == 0 and legacy.exists() and not buffer.exists():
            buffer = legacy
        problem = zip_problem(model)
        if problem is None and with_replay_buffer and not buffer.exists():
            problem = f"no replay buffer {buffer.name} (resume with --save-replay-buffer false to go on without)"
        if problem is None:
            return Checkpoint(model, buffer if with_replay_buffer else None)
        print(f"skipping {model}: {problem}", flush=True)
    raise ValueError(f"--resume {run_dir}: no complete checkpoint (the reasons are above)")


def load_replay_buffer(model: BaseAlgorithm, path: Path) -> None:
    try:
        model.load_replay_buffer(path)  # type: ignore[attr-defined]
    except (EOFError, pickle.UnpicklingError, ValueError, AttributeError) as error:
        raise ValueError(f"{path}: not a whole replay buffer ({type(error).__name__}: {error})") from None
