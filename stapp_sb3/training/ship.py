"""Ship a training run's model as a named policy: ``python -m stapp_sb3.training.ship RUN_DIR NAME``.

Copies ``RUN_DIR/best_model.zip`` (or ``--model``) to ``stapp_sb3/pretrained/NAME.zip`` and writes the manifest
entry from the run folder: the ``stapp train`` command that reproduces it (the config's differences from the
defaults), seed, algorithm, wall time, timesteps, git revision, and the sha256 of the shipped zip (checked before
every load of the name). ``--safety-filter`` ships a model trained without the filter so that it flies behind it
(its ``ModelRecord`` says so, and the manifest);
``--arrival-radius R`` sets the arrival hold it flies with (``stapp_sb3.arrival``; default: the run's);
``--n-uavs N --n-threats D`` ship a model that flies any counts (the entity policy) for another world than its run's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import shutil
from pathlib import Path

from stapp_sb3.atomic_write import atomic_path, write_json_atomic
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.model_record import ModelRecord
from stapp_sb3.policy import model_policy
from stapp_sb3.pretrained import MANIFEST, PRETRAINED_DIR, manifest
from stapp_sb3.safe_load import algorithm_of, file_sha256
from stapp_sb3.training.config import TrainConfig, load_train_config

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


def ship(
    run_dir: Path,
    name: str,
    model_file: str = "best_model.zip",
    safety_filter: bool = False,
    notes: str = "",
    arrival_radius: float | None = None,
    world: dict[str, int] | None = None,
) -> dict:
    source = run_dir / model_file
    if not source.is_file():
        raise ValueError(f"{source}: no such model file")
    config = load_train_config(run_dir / "config.yaml")
    model = algorithm_of(source).load(source, device="cpu")  # the run's own model: trusted, loaded by SB3 itself
    info = json.loads((run_dir / "run_info.json").read_text())
    changed = (safety_filter and not config.shield) or arrival_radius is not None
    record = ModelRecord.of(model)
    if arrival_radius is not None:
        record = record.replace(arrival_radius=arrival_radius)
    if safety_filter:
        record = record.replace(safety_filter=True)
    record.attach(model)
    env_kwargs = {**config.env_kwargs, **(world or {})}
    model_policy(model, name, raw_env(**env_kwargs))  # refuses what it could not fly, before anything is written
    entry = {
        "file": f"{name}.zip",
        "algo": config.algo,
        "seed": config.seed,
        "env": env_kwargs,
        "train_command": train_command(config),
        "model": model_file,
        "timesteps": info.get("timesteps"),
        "wall_seconds": round(info.get("wall_seconds", 0.0), 1),
        "git_revision": info.get("git_revision"),
        "resumed_at_revisions": info.get("resumed_at_revisions", []),
        "stapp_sb3": info.get("stapp_sb3"),
        "observation_encoding": record.observation_encoding,
        "safety_filter": "trained behind it" if config.shield else ("added at shipping" if safety_filter else "none"),
        "arrival_radius": record.arrival_radius,
    }
    if world:
        flown = ", ".join(f"{key} {value}" for key, value in world.items())
        trained = ", ".join(f"{key} {config.env_kwargs[key]}" for key in world)
        entry["notes"] = f"Flies {flown}; its run trained it with {trained} in the env. {notes}".strip()
    elif notes:
        entry["notes"] = notes
    with atomic_path(PRETRAINED_DIR / entry["file"]) as temporary:
        if changed:
            model.save(temporary)
        else:
            shutil.copyfile(source, temporary)
    entry["sha256"] = file_sha256(PRETRAINED_DIR / entry["file"])
    write_json_atomic(MANIFEST, {**manifest(), name: entry})
    return entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("name")
    parser.add_argument("--model", default="best_model.zip", help="model file of the run folder to ship")
    parser.add_argument("--safety-filter", action="store_true", help="ship it to fly behind the safety filter")
    parser.add_argument("--notes", default="", help="free text for the manifest entry")
    parser.add_argument(
        "--arrival-radius", type=float, metavar="R", help="the arrival hold it flies with (0: off; default: the run's)"
    )
    parser.add_argument("--n-uavs", type=int, help="the N it flies, if not the run's (models that fly any N only)")
    parser.add_argument("--n-threats", type=int, help="the threats it flies, if not the run's (as --n-uavs)")
    args = parser.parse_args()
    world = {key: value for key, value in (("n_uavs", args.n_uavs), ("n_threats", args.n_threats)) if value is not None}
    entry = ship(args.run_dir, args.name, args.model, args.safety_filter, args.notes, args.arrival_radius, world)
    print(json.dumps(entry, indent=1))


if __name__ == "__main__":
    main()
