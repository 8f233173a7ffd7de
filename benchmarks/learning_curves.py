"""TCR (and collisions) against wall time for groups of training runs, mean +- std over the runs of a group.

Reads each run folder's ``evaluations.json`` (written by ``stapp train``; GLOB matches run folders), puts every
group's runs on a common wall-time grid (each run's last value carried forward), prints a table and writes a PNG.
With ``--early S`` it also prints each group's mean evaluation over the first S seconds (how a group starts), and
with ``--at-timesteps T`` each group's latest evaluation at or before T timesteps (the same experience for all,
whatever each algorithm's speed).
With ``--final-episodes N`` it also flies every run's ``final_model.zip`` on N fresh random layouts (seed
``--final-seed``, the run's own env config), as ``stapp evaluate`` does: rare events such as collisions need more
episodes than the evaluations during training have. With ``--late-checkpoints K`` (and ``--final-episodes N``) it
flies each run's K latest checkpoints the same way (the last of them is the end-of-run model) and averages them per
run: one snapshot of a policy that still changes from evaluation to evaluation is a noisy measure of a rare event.
Both also print the UAV-UAV collisions of those flights by where they happen (``collision_kinds``) and their
returns under the reward the models were trained on, split into its terms (``discounted_returns``: does an
algorithm that collides more earn more of its objective elsewhere?), and both fly each model with its own arrival
hold unless ``--arrival-radius R`` gives another (0: none).

    python benchmarks/learning_curves.py --group "TD3 (shared)=logs/cmp/*td3*" \
        --group "MATD3=logs/cmp/*matd3*" --out docs/results/learning_n3d2.png --final-episodes 3000
"""

from __future__ import annotations

import argparse
import csv
import functools
import glob
import json
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np


def run_folders(pattern: str) -> list[Path]:
    folders = [Path(path) for path in sorted(glob.glob(pattern)) if (Path(path) / "config.yaml").exists()]
    if not folders:
        raise SystemExit(f"no run folders match {pattern!r}")
    return folders


def evaluations(run_dir: Path) -> list[dict]:
    """``evaluations.json``, after the imitation rounds' evaluations where ``benchmarks/imitation_curve.py`` wrote
    them (the run's own then start where the imitation ended, in wall time and timesteps); for run folders older than
    it, the ``eval/*`` rows of ``progress.csv``, timed by the next row SB3 dumped (``time/time_elapsed``)."""
    if (run_dir / "evaluations.json").exists():
        history = json.loads((run_dir / "evaluations.json").read_text())
        if not (run_dir / "imitation_evaluations.json").exists():
            return history
        rounds = json.loads((run_dir / "imitation_evaluations.json").read_text())
        seconds, labels = rounds[-1]["wall_seconds"], rounds[-1]["timesteps"]
        later = [
            {**entry, "wall_seconds": seconds + entry["wall_seconds"], "timesteps": labels + entry["timesteps"]}
            for entry in history
            if entry["timesteps"] > 0  # at 0: the imitated actor, the last round's
        ]
        return rounds + later
    with open(run_dir / "progress.csv") as handle:
        rows = list(csv.DictReader(handle))
    history = []
    for index, row in enumerate(rows):
        if not row.get("eval/tcr"):
            continue
        timed = [r for r in rows[index:] if r.get("time/time_elapsed")] or [
            r for r in rows[:index] if r.get("time/time_elapsed")
        ][-1:]
        history.append(
            {
                "wall_seconds": float(timed[0]["time/time_elapsed"]),
                "timesteps": int(float(timed[0]["time/total_timesteps"])),
                **{key: float(row[f"eval/{key}"]) for key in ("tcr", "cpbaa", "cpbat")},
            }
        )
    return history


def on_grid(run: list[dict], key: str, grid: np.ndarray) -> np.ndarray:
    """The metric at each grid time: the latest evaluation before it (NaN before the first)."""
    times = np.array([entry["wall_seconds"] for entry in run])
    values = np.array([entry[key] for entry in run])
    index = np.searchsorted(times, grid, side="right") - 1
    return np.where(index >= 0, values[np.clip(index, 0, None)], np.nan)


def summary_row(label: str, runs: list[list[dict]], window: float, threshold: float) -> str:
    """Wall time to the first TCR >= ``threshold``, final TCR, the mean and the least TCR over the last ``window``
    of wall time (steadiness), and final collision rates."""
    finals = [run[-1] for run in runs]
    reached = [next((e["wall_seconds"] for e in run if e["tcr"] >= threshold), np.nan) / 60 for run in runs]
    late_runs = [[e["tcr"] for e in run if e["wall_seconds"] >= run[-1]["wall_seconds"] - window] for run in runs]
    late = [np.mean(values) for values in late_runs]
    cells = [
        " / ".join("never" if np.isnan(minutes) else f"{minutes:.1f}" for minutes in reached),
        f"{np.mean([f['tcr'] for f in finals]):.3f} ± {np.std([f['tcr'] for f in finals]):.3f}",
        f"{np.mean(late):.3f} ± {np.std(late):.3f}",
        f"{min(min(values) for values in late_runs):.2f}",
        f"{np.mean([max(e['tcr'] for e in run) for run in runs]):.3f}",
        f"{100 * np.mean([f['cpbaa'] for f in finals]):.3f}%",
        f"{100 * np.mean([f['cpbat'] for f in finals]):.3f}%",
        f"{np.mean([f['wall_seconds'] for f in finals]):.0f}",
    ]
    return f"| {label} | {len(runs)} | " + " | ".join(cells) + " |"


def early_row(label: str, runs: list[list[dict]], seconds: float) -> str:
    """Each run's mean TCR, CPBAA and CPBAT over its evaluations in the first ``seconds``; mean ± std over runs."""
    early = [[entry for entry in run if entry["wall_seconds"] <= seconds] for run in runs]
    if any(not entries for entries in early):
        raise SystemExit(f"{label}: a run has no evaluation in the first {seconds:.0f} s")
    means = {
        key: [np.mean([entry[key] for entry in entries]) for entries in early] for key in ("tcr", "cpbaa", "cpbat")
    }
    cells = [mean_std(means["tcr"]), mean_std(means["cpbaa"], percent=True), mean_std(means["cpbat"], percent=True)]
    return f"| {label} | {len(runs)} | " + " | ".join(cells) + " |"


def at_timesteps_row(label: str, runs: list[list[dict]], timesteps: int) -> str:
    """Each run's latest evaluation at or before ``timesteps``: TCR per run, then mean ± std of TCR and CPBAA."""
    latest = [[entry for entry in run if entry["timesteps"] <= timesteps][-1:] for run in runs]
    if any(not entries for entries in latest):
        raise SystemExit(f"{label}: a run has no evaluation within {timesteps} timesteps")
    entries = [entries[0] for entries in latest]
    cells = [
        " / ".join(f"{entry['tcr']:.2f}" for entry in entries),
        mean_std([entry["tcr"] for entry in entries]),
        mean_std([entry["cpbaa"] for entry in entries], percent=True),
    ]
    return f"| {label} | {len(runs)} | " + " | ".join(cells) + " |"


def mean_std(values: list[float], percent: bool = False) -> str:
    """``values`` (one per run) as mean ± std, in percent for collision rates."""
    array = np.array(values, dtype=float) * (100 if percent else 1)
    unit = "%" if percent else ""
    return f"{array.mean():.3f}{unit} ± {array.std():.3f}{unit}"


def final_model_summary(run_dir: Path, episodes: int, seed: int, arrival_radius: float | None = None) -> dict:
    """The run's final model on ``episodes`` random layouts of its own env config."""
    model = run_dir / "final_model.zip"
    if not model.exists():
        raise SystemExit(f"{run_dir}: no final_model.zip (is the run still training?)")
    return model_summary(run_dir, model, episodes, seed, arrival_radius)


def late_checkpoints_summary(
    run_dir: Path, count: int, episodes: int, seed: int, arrival_radius: float | None = None
) -> dict:
    """The mean of ``model_summary`` over the run's ``count`` latest checkpoints (``checkpoints/model_T_steps.zip``)."""

    def steps(path: Path) -> int:
        return int(path.stem.split("_")[1])

    checkpoints = sorted((run_dir / "checkpoints").glob("model_*_steps.zip"), key=steps)[-count:]
    if len(checkpoints) < count:
        raise SystemExit(f"{run_dir}: --late-checkpoints {count}, but it has {len(checkpoints)} checkpoints")
    # The end-of-run checkpoint holds the final model's weights: fly final_model.zip instead, whose summary the
    # final-model table has already computed (model_summary is cached)
    run_info = run_dir / "run_info.json"
    final_steps = json.loads(run_info.read_text())["timesteps"] if run_info.exists() else None
    final = run_dir / "final_model.zip"
    models = [final if steps(path) == final_steps and final.exists() else path for path in checkpoints]
    summaries = [model_summary(run_dir, path, episodes, seed, arrival_radius) for path in models]
    means = {}
    for key in ("tcr", "cpbaa", "cpbat", "collisions_per_episode", "distance_ratio", *COLLISION_KINDS, *RETURN_TERMS):
        values = [summary[key] for summary in summaries]
        means[key] = None if None in values else float(np.mean(values))  # no distance optimum where targets move
    return means


@functools.cache
def model_summary(run_dir: Path, model: Path, episodes: int, seed: int, arrival_radius: float | None = None) -> dict:
    """The run's ``model`` on ``episodes`` random layouts of the run's env config, flown with its own arrival hold
    or, if given, with ``arrival_radius`` (0: none)."""
    from stapp_sb3.envs.mutapp import raw_env
    from stapp_sb3.evaluation import evaluate_random
    from stapp_sb3.policy import load_policy
    from stapp_sb3.training import load_train_config

    config = load_train_config(run_dir / "config.yaml")
    env = raw_env(**config.env_kwargs)
    try:
        policy = load_policy(f"{config.algo}:{model}", env, arrival_radius=arrival_radius)
    except ValueError as error:
        if arrival_radius is None:
            raise
        # a radius the hold refuses, or a model without the assignment encoding that the hold reads
        raise SystemExit(f"--arrival-radius {arrival_radius}: {error}") from None
    result = evaluate_random(policy, episodes, seed, config.env_kwargs)
    summary = dict(result.summary)
    # CPBAA's denominator is UAV-steps, so a policy that completes sooner collides at a higher rate for as many
    # collisions: count them per episode as well (pair-steps; CPBAA x steps x UAVs)
    summary["collisions_per_episode"] = summary["cpbaa"] * summary["mean_steps"] * config.n_uavs
    summary.update(collision_kinds(result.records, env.sizes["agent"], env.sizes["target"]))
    summary.update(discounted_returns(result.records, config.gamma))
    return summary


# Indexed by how many UAVs of a colliding pair are at their targets
COLLISION_KINDS = ("both in flight", "past a UAV at its target", "both at their targets")


def collision_kinds(records: list, uav_radius: float, target_radius: float) -> dict[str, float]:
    """UAV-UAV collision pair-steps an episode by where they happen, from the positions after each step. A UAV is
    at its target when it is within ``target_radius`` of the target that the one-to-one assignment of least total
    distance gives it (the assignment encoding's, on those positions): "both in flight", "past a UAV at its target"
    (one of the pair is, the other flies by or through that UAV's target) and "both at their targets" (neighbours
    on two targets). The three add up to the episodes' collision count (``collisions_per_episode``)."""
    from scipy.optimize import linear_sum_assignment

    counts = dict.fromkeys(COLLISION_KINDS, 0)
    for record in records:
        positions, targets = record.agents[1:], record.targets[1:]  # (steps, N, 2), (steps, N_T, 2)
        gaps = np.linalg.norm(positions[:, :, None] - positions[:, None], axis=-1)  # (steps, N, N)
        for step, first, second in zip(*np.nonzero(np.triu(gaps < 2 * uav_radius, k=1))):
            distances = np.linalg.norm(positions[step][:, None] - targets[step][None], axis=-1)  # (N, N_T)
            uavs, assigned = linear_sum_assignment(distances)
            at_target = np.zeros(len(positions[step]), dtype=bool)
            at_target[uavs] = distances[uavs, assigned] < target_radius
            counts[COLLISION_KINDS[int(at_target[first]) + int(at_target[second])]] += 1
    return {kind: count / len(records) for kind, count in counts.items()}


# The return and the paper's reward terms (docs/environment.md, "Reward"): r_i = r1 + r2_i + r3_i
RETURN_TERMS = ("return", "coverage r1", "UAV-UAV r2", "UAV-threat r3")


def discounted_returns(records: list, gamma: float) -> dict[str, float]:
    """The discounted return from the layout, sum_t gamma^t r_{i,t} until the episode ends, averaged over UAVs and
    episodes (what the critics estimate at t = 0), and the same sum of each reward term: coverage r1 (shared),
    the UAV-UAV critical-area penalty r2_i and the UAV-threat one r3_i. With the "global" reward mode every UAV's
    reward also holds the others' penalties, so there the terms do not add up to the return."""
    sums = dict.fromkeys(RETURN_TERMS, 0.0)
    for record in records:
        discounts = gamma ** np.arange(record.steps)  # (steps,)
        sums["return"] += float(discounts @ record.rewards.mean(axis=1))
        sums["coverage r1"] += float(discounts @ record.r1)
        sums["UAV-UAV r2"] += float(discounts @ record.r2.mean(axis=1))
        sums["UAV-threat r3"] += float(discounts @ record.r3.mean(axis=1))
    return {term: total / len(records) for term, total in sums.items()}


def final_row(label: str, summaries: list[dict]) -> str:
    def cell(key: str, percent: bool = False) -> str:
        values = [summary[key] for summary in summaries]
        return "-" if None in values else mean_std(values, percent)  # no distance optimum where targets move

    cells = [
        " / ".join(f"{summary['tcr']:.3f}" for summary in summaries),
        cell("tcr"),
        cell("cpbaa", percent=True),
        cell("cpbat", percent=True),
        cell("collisions_per_episode"),
        cell("distance_ratio"),
    ]
    return f"| {label} | {len(summaries)} | " + " | ".join(cells) + " |"


def columns_row(label: str, summaries: list[dict], keys: tuple[str, ...]) -> str:
    return (
        f"| {label} | {len(summaries)} | "
        + " | ".join(mean_std([summary[key] for summary in summaries]) for key in keys)
        + " |"
    )


FLOWN_HEADING = (
    "| group | runs | TCR (each run) | TCR | CPBAA | CPBAT | UAV-UAV collisions an episode | distance ratio |\n"
    "|---|---|---|---|---|---|---|---|"
)
KINDS_HEADING = "| group | runs | " + " | ".join(COLLISION_KINDS) + " |\n|---|---|---|---|---|"
RETURNS_HEADING = "| group | runs | " + " | ".join(RETURN_TERMS) + " |\n|---|---|---|---|---|---|"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--group", action="append", required=True, metavar="LABEL=GLOB", help="runs of one curve")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--window", type=float, default=300.0, help="seconds of the late-training average")
    parser.add_argument("--threshold", type=float, default=0.95, help="TCR whose first wall time is reported")
    parser.add_argument("--early", type=float, default=0.0, help="also average the first S seconds (0: no)")
    parser.add_argument("--at-timesteps", type=int, default=0, help="also compare at T timesteps (0: no)")
    parser.add_argument("--final-episodes", type=int, default=0, help="fly each final model on N layouts (0: no)")
    parser.add_argument("--final-seed", type=int, default=11, help="seed of those layouts")
    parser.add_argument(
        "--late-checkpoints", type=int, default=0, help="also fly each run's K latest checkpoints (0: no)"
    )
    parser.add_argument(
        "--arrival-radius", type=float, help="fly the models with this arrival hold (0: none; default: each one's own)"
    )
    args = parser.parse_args()
    for flag, value in (
        ("--early", args.early),
        ("--at-timesteps", args.at_timesteps),
        ("--final-episodes", args.final_episodes),
        ("--late-checkpoints", args.late_checkpoints),
        ("--arrival-radius", args.arrival_radius or 0),
    ):
        if value < 0:
            parser.error(f"{flag}: expected a number >= 0, got {value}")
    if args.late_checkpoints and not args.final_episodes:
        parser.error("--late-checkpoints: needs --final-episodes N, the layouts to fly them on")
    folders = {label: run_folders(pattern) for label, pattern in (group.split("=", 1) for group in args.group)}
    groups = {label: [evaluations(folder) for folder in runs] for label, runs in folders.items()}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    end = max(run[-1]["wall_seconds"] for runs in groups.values() for run in runs)
    grid = np.linspace(0, end, 200)
    figure, axes = plt.subplots(1, 3, figsize=(15, 4))
    for label, runs in groups.items():
        for axis, key in zip(axes, ("tcr", "cpbaa", "cpbat")):
            values = np.array([on_grid(run, key, grid) for run in runs])
            with warnings.catch_warnings():  # grid times before any run's first evaluation are all NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(values, axis=0), np.nanstd(values, axis=0)
            axis.plot(grid / 60, mean, label=f"{label} (n={len(runs)})")
            axis.fill_between(grid / 60, mean - std, mean + std, alpha=0.2)
            axis.set_title(key.upper())
            axis.set_xlabel("wall time (min)")
    axes[0].set_ylim(0, 1)
    axes[0].legend()
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=100)
    print(
        f"| group | runs | minutes to TCR >= {args.threshold} (each run) | final TCR | TCR over the last"
        f" {args.window:.0f} s | least TCR in it | best TCR | final CPBAA | final CPBAT | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, runs in groups.items():
        print(summary_row(label, runs, args.window, args.threshold))
    print(f"wrote {args.out}")
    if args.early:
        print_table(
            f"\nMean over the evaluations of the first {args.early:.0f} s, mean ± std over runs:\n"
            "| group | runs | TCR | CPBAA | CPBAT |\n|---|---|---|---|---|",
            (early_row(label, runs, args.early) for label, runs in groups.items()),
        )
    if args.at_timesteps:
        print_table(
            f"\nLatest evaluation at or before {args.at_timesteps} timesteps, mean ± std over runs:\n"
            "| group | runs | TCR (each run) | TCR | CPBAA |\n|---|---|---|---|---|",
            (at_timesteps_row(label, runs, args.at_timesteps) for label, runs in groups.items()),
        )
    hold = {None: "", 0: ", without the arrival hold"}.get(args.arrival_radius, f", arrival hold {args.arrival_radius}")
    flown: dict[str, dict[str, list[dict]]] = {}  # models flown -> group -> a summary per run

    def fly_rows(models: str, summarize: Callable[[Path], dict]) -> Iterator[str]:
        flown[models] = {}
        for label, runs in folders.items():
            flown[models][label] = [summarize(run) for run in runs]
            yield final_row(label, flown[models][label])

    if args.final_episodes:
        print_table(
            f"\nFinal models on {args.final_episodes} random layouts (seed {args.final_seed}){hold}, mean ± std over"
            f" runs:\n{FLOWN_HEADING}",
            fly_rows(
                "Final models",
                lambda run: final_model_summary(run, args.final_episodes, args.final_seed, args.arrival_radius),
            ),
        )
    if args.late_checkpoints:
        print_table(
            f"\nThe {args.late_checkpoints} latest checkpoints of each run on the same layouts, averaged per run,"
            f" mean ± std over runs:\n{FLOWN_HEADING}",
            fly_rows(
                f"The {args.late_checkpoints} latest checkpoints",
                lambda run: late_checkpoints_summary(
                    run, args.late_checkpoints, args.final_episodes, args.final_seed, args.arrival_radius
                ),
            ),
        )
    for models, summaries_by_group in flown.items():
        print_table(
            f"\n{models}: UAV-UAV collisions an episode by where they happen, mean ± std over runs:\n{KINDS_HEADING}",
            (columns_row(label, summaries, COLLISION_KINDS) for label, summaries in summaries_by_group.items()),
        )
    for models, summaries_by_group in flown.items():
        print_table(
            f"\n{models}: discounted return of the training reward from the layout (each run's gamma), mean over"
            f" UAVs and layouts, and its terms, mean ± std over runs:\n{RETURNS_HEADING}",
            (columns_row(label, summaries, RETURN_TERMS) for label, summaries in summaries_by_group.items()),
        )


def print_table(heading: str, rows: Iterable[str]) -> None:
    """A markdown table: its heading, then each row as soon as it is computed."""
    print(heading)
    for row in rows:
        print(row, flush=True)


if __name__ == "__main__":
    main()
