"""Ship a training run's model as a named policy: ``python -m stapp_sb3.pretrained.ship RUN_DIR NAME``.

Copies ``RUN_DIR/best_model.zip`` (or ``--model``) to ``stapp_sb3/pretrained/NAME.zip`` and writes the manifest
entry from the run folder: the ``stapp train`` command that reproduces it (the config's differences from the
defaults), seed, algorithm, wall time, timesteps and git revision.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import shutil
from pathlib import Path

from stapp_sb3.envs.scenario import write_json_atomic
from stapp_sb3.pretrained import MANIFEST, PRETRAINED_DIR, manifest
from stapp_sb3.training import TrainConfig, load_train_config

# Fields that only say where and how loudly a run writes: left out of the reproducing command.
OUTPUT_FIELDS = {"log_dir", "progress_bar", "verbose"}


def train_command(config: TrainConfig) -> str:
    """The ``stapp train`` command line that rebuilds ``config`` from the defaults."""
    words = ["stapp", "train"]
    for field in dataclasses.fields(TrainConfig):
        value = getattr(config, field.name)
        if field.name in OUTPUT_FIELDS or value == getattr(TrainConfig(), field.name):
            continue
        flag = "--" + field.name.replace("_", "-")
        if isinstance(value, bool):
            words.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, list):
            words += [flag, *map(str, value)]
        else:
            words += [flag, str(value)]
    return shlex.join(words)


def ship(run_dir: Path, name: str, model_file: str = "best_model.zip") -> dict:
    source = run_dir / model_file
    if not source.is_file():
        raise ValueError(f"{source}: no such model file")
    config = load_train_config(run_dir / "config.yaml")
    info = json.loads((run_dir / "run_info.json").read_text())
    entry = {
        "file": f"{name}.zip",
        "algo": config.algo,
        "seed": config.seed,
        "env": config.env_kwargs,
        "train_command": train_command(config),
        "model": model_file,
        "timesteps": info.get("timesteps"),
        "wall_seconds": round(info.get("wall_seconds", 0.0), 1),
        "git_revision": info.get("git_revision"),
        "stapp_sb3": info.get("stapp_sb3"),
    }
    shutil.copyfile(source, PRETRAINED_DIR / entry["file"])
    write_json_atomic(MANIFEST, {**manifest(), name: entry})
    return entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("name")
    parser.add_argument("--model", default="best_model.zip", help="model file of the run folder to ship")
    args = parser.parse_args()
    print(json.dumps(ship(args.run_dir, args.name, args.model), indent=1))


if __name__ == "__main__":
    main()
