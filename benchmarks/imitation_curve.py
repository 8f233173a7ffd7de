"""The learning curve of an imitating run: each DAgger round's actor flown on the run's fixed evaluation layouts.

``stapp train --imitation-rounds K`` keeps every round's actor (``RUN_DIR/imitation/actor_round_{k}.pt``) and the
rounds' records (``imitation.json``: seconds since the start, labels). For each run folder given, this flies every
round's actor in the run's model (its final model, or newest checkpoint) on the run's own evaluation layouts (as
``stapp train``'s evaluations: ``eval_episodes`` layouts from ``eval_seed``, or ``eval_scenarios``) and writes
``RUN_DIR/imitation_evaluations.json``, a list in the schema of ``evaluations.json`` (``wall_seconds``, ``timesteps``
= labelled UAV-steps so far, as SB3 counts VecEnv rows, ``tcr``, ``cpbaa``, ``cpbat``, ``distance_ratio``), which
``benchmarks/learning_curves.py`` puts before the run's own evaluations.

    python benchmarks/imitation_curve.py logs/joint/mutapp_n5d4__matd3__0__*
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch as th

from stapp_sb3.atomic_write import write_json_atomic
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.evaluation import evaluate
from stapp_sb3.policy import model_policy
from stapp_sb3.safe_load import load_model
from stapp_sb3.training import latest_checkpoint, load_train_config
from stapp_sb3.training.callbacks import evaluation_layouts


def round_evaluations(run_dir: Path) -> list[dict]:
    config = load_train_config(run_dir / "config.yaml")
    rounds = json.loads((run_dir / "imitation.json").read_text())["rounds"]
    final = run_dir / "final_model.zip"
    model = load_model(final if final.exists() else latest_checkpoint(run_dir).model)
    layouts = evaluation_layouts(config)
    history = []
    for record in rounds:
        weights = run_dir / "imitation" / f"actor_round_{record['round']}.pt"
        if not weights.exists():
            raise SystemExit(f"{weights}: missing (was the run trained before imitation kept each round's actor?)")
        model.policy.actor.load_state_dict(th.load(weights, weights_only=True))
        policy = model_policy(model, "training", raw_env(**config.env_kwargs))
        summary = evaluate(policy, layouts, config.env_kwargs).summary
        history.append(
            {
                "round": record["round"],
                "wall_seconds": record["seconds"],
                "timesteps": record["labels"],
                **{key: summary[key] for key in ("tcr", "cpbaa", "cpbat", "distance_ratio")},
            }
        )
        print(f"{run_dir.name} round {record['round']}: {history[-1]}", flush=True)
    return history


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    parser.add_argument("--torch-threads", type=int, default=1, help="as stapp evaluate's default")
    args = parser.parse_args()
    th.set_num_threads(args.torch_threads)
    for run_dir in args.run_dirs:
        write_json_atomic(run_dir / "imitation_evaluations.json", round_evaluations(run_dir))


if __name__ == "__main__":
    main()
