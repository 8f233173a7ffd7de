"""The paper preset's update schedule against Algorithm 4's, on one run each, over the same env steps.

Algorithm 4 of the paper updates every agent after every env step; Lowe et al.'s code, which the preset follows,
once every 100 env steps. Both run the paper preset at N = 3, sigma 0.1, seed 0, with 10 sub-envs: Lowe's schedule
as ``train_freq 10, gradient_steps 1``, Algorithm 4's as ``train_freq 1, gradient_steps 10`` (10 sub-env steps a
vector step, an update after each). Every ``--eval-every`` env steps the current policy flies 100 fixed layouts;
the printed table and ``--out`` (JSON) hold TCR, CPBAA, CPBAT and wall time against env steps. Each run is a
``stapp train`` run folder under ``--work-dir``, resumed if it was stopped, so the script can be killed and rerun.

    python benchmarks/paper_schedule.py --env-steps 400000
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stapp_sb3.atomic_write import write_json_atomic
from stapp_sb3.reproduce import PaperRun
from stapp_sb3.training import train

SCHEDULES = {"lowe": {"train_freq": 10, "gradient_steps": 1}, "algorithm4": {"train_freq": 1, "gradient_steps": 10}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=400_000, help="env steps (sub-env steps) a run")
    parser.add_argument("--eval-every", type=int, default=20_000, help="env steps between evaluations")
    parser.add_argument("--work-dir", default="logs/paper_schedule")
    parser.add_argument("--out", default="docs/results/paper/schedule.json")
    args = parser.parse_args()
    run, n_uavs = PaperRun(3, 0.1, 0), 3
    results = {}
    for name, schedule in SCHEDULES.items():
        run_dir = Path(args.work_dir) / name
        overrides = {
            **schedule,
            "episodes": 0,
            "total_timesteps": args.env_steps * n_uavs,
            "eval_freq": args.eval_every * n_uavs,
            "eval_episodes": 100,
            "checkpoint_freq": 10_000 * n_uavs,  # Algorithm 4 takes hours: a stop loses at most 10k env steps
        }
        config = run.config(0, Path(args.work_dir), overrides)
        resume = any((run_dir / "checkpoints").glob("model_*_steps.zip"))
        if not (run_dir / "final_model.zip").exists():
            train(config, run_dir, resume=resume)
        history = json.loads((run_dir / "evaluations.json").read_text())
        results[name] = [
            {
                "env_steps": entry["timesteps"] // n_uavs,
                "wall_seconds": entry["wall_seconds"],
                **{key: entry[key] for key in ("tcr", "cpbaa", "cpbat")},
            }
            for entry in history
        ]
    # once both ran (a run stopped by Ctrl-C returns early: its part so far), so a kill leaves the file as it was
    write_json_atomic(Path(args.out), {"command": "python benchmarks/paper_schedule.py", **results})
    print("| env steps | " + " | ".join(f"{name} TCR | {name} wall s" for name in results) + " |")
    for rows in zip(*results.values()):
        cells = " | ".join(f"{row['tcr']:.3f} | {row['wall_seconds']:.0f}" for row in rows)
        print(f"| {rows[0]['env_steps']} | {cells} |")


if __name__ == "__main__":
    main()
