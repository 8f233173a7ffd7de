"""The paper's experiments as the paper ran them: Table 1 (sigma 0, 0.1, 0.2, 0.3 at N = 3) and the scaling study
(N = 3, 4, 5 at sigma 0.1; Figs. 7-9), each run trained with the paper preset (``PAPER_SETTINGS``) for the paper's
150,000 episodes, or fewer by the convergence rule of ``stapp_sb3.training.episodes``.

A study's runs are trials of an Optuna study in the storage ``stapp tune`` uses (a journal file under
``work_dir`` by default, or ``--storage``: a journal on a shared disk, or PostgreSQL), one trial per
(n_uavs, sigma, seed), so that any number of workers on any number of machines claim each run once. A run's
folder is ``work_dir/runs/<key>/``: a worker that dies leaves its checkpoints there, its trial is failed and
enqueued again (``stapp_sb3.tuning.storage``), and the next worker resumes it from its newest complete checkpoint.
Each finished run writes ``out_dir/runs/<key>.json`` at once; a run whose result file exists is never trained
again. ``table1.json`` / ``scaling.json`` and their ``.md`` and PNGs are written from the finished runs whenever a
worker ends, so partial studies have partial tables that say how many seeds they hold.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stapp_sb3.atomic_write import atomic_path, write_json_atomic, write_text_atomic
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.evaluation import evaluate
from stapp_sb3.pretrained import ALIASES
from stapp_sb3.training.callbacks import evaluation_layouts
from stapp_sb3.training.config import TrainConfig, resume_config
from stapp_sb3.training.episodes import training_tcr
from stapp_sb3.training.run import train

# Paper, Table 1 (N_U = 3, 150,000 training episodes): sigma -> (CPBAA, CPBAT, TCR).
PAPER_TABLE1 = {
    0.0: (0.0042, 0.0204, 0.8995),
    0.1: (0.0036, 0.0199, 0.9101),
    0.2: (0.0038, 0.0208, 0.9086),
    0.3: (0.0045, 0.0197, 0.8287),
}
PAPER_EPISODES = 150_000  # l. 239
CONVERGENCE_EPISODES = 20_000
EVAL_EPISODES = 1000
EVAL_SEED = 20191115
LOWE_BUFFER = 1_000_000  # joint transitions (Lowe et al.'s code, replay buffer of 1e6)
LOWE_WARMUP = 1024 * 25  # joint transitions before the first update: batch size x episode length in Lowe's code

# The paper preset: TrainConfig values, and where each comes from (docs/maddpg.md prints this table).
PAPER_SETTINGS: dict[str, tuple[Any, str]] = {
    "algo": ("maddpg", "MADDPG (l. 43; Lowe et al. 2017)"),
    "share_actor": (False, "one actor per UAV (Lowe et al.)"),
    "share_critic": (False, "one critic per UAV (Lowe et al.)"),
    "policy_gradient": ("replayed", "eq. 4: the other UAVs' actions from the buffer"),
    "observation_encoding": ("spec", "the env's own observations (location information, l. 43)"),
    "arrival_radius": (0.0, "no arrival hold (not in the paper)"),
    "shield": (False, "no safety filter (not in the paper)"),
    "uav_penalty_head": (0.0, "one critic head (Lowe et al.)"),
    "net_arch": ([128, 128], "2-layer 128-unit MLPs (l. 43; Lowe et al.'s code: 64)"),
    "max_steps": (50, "50 steps an episode (l. 239)"),
    "episodes": (PAPER_EPISODES, "150,000 training episodes (l. 239)"),
    "convergence_episodes": (CONVERGENCE_EPISODES, "stated convergence rule (stapp_sb3.training.episodes)"),
    "learning_rate": (1e-2, "Lowe et al.'s code: lr 1e-2 (the paper: original configuration, l. 261)"),
    "batch_size": (1024, "Lowe et al.'s code: batch 1024"),
    "gamma": (0.95, "Lowe et al.'s code: gamma 0.95"),
    "tau": (0.01, "Lowe et al.'s code: polyak 1 - 1e-2"),
    "max_grad_norm": (0.5, "Lowe et al.'s code: gradients clipped to norm 0.5"),
    "n_envs": (10, "10 sub-envs, so that train_freq 10 is one update every 100 env steps"),
    "train_freq": (
        10,
        "Lowe et al.'s code: one update of every agent every 100 env steps (deviation from Algorithm 4)",
    ),
    "gradient_steps": (1, "one minibatch per agent per update (Algorithm 4, l. 9)"),
    "exploration_noise": (0.1, "a_i = mu(o_i) + N_t (Algorithm 4, l. 5); N_t's scale is not given: std 0.1"),
    "eval_freq": (0, "no evaluation during training: the paper's curves are of training episodes"),
    "eval_episodes": (EVAL_EPISODES, "the trained model on 1,000 fixed layouts, deterministic (TCR's second count)"),
}


def threats_for(n_uavs: int) -> int:
    """Threat areas: 2 at N = 3 (Fig. 10a), 4 at N = 5 (Fig. 10b), N - 1 in between."""
    return n_uavs - 1


def paper_preset(given: dict[str, Any]) -> dict[str, Any]:
    """The preset's TrainConfig values for the UAV count in ``given`` (what flags and YAML set; they win over these):
    buffer and warm-up counted in joint transitions as Lowe et al. count them, the budget in episodes."""
    n_uavs = int(given.get("n_uavs", 3))
    values = {name: value for name, (value, _) in PAPER_SETTINGS.items()}
    episodes = int(given.get("episodes", values["episodes"]))
    max_steps = int(given.get("max_steps", values["max_steps"]))
    values.update(
        n_threats=threats_for(n_uavs),
        buffer_size=LOWE_BUFFER * n_uavs,  # VecEnv rows: one joint transition is n_uavs rows
        learning_starts=LOWE_WARMUP * n_uavs,
        # a cap only, twice the longest the budget can take: the episode budget ends the run (episodes in progress
        # when a run is stopped are not counted, their steps are)
        total_timesteps=2 * episodes * max_steps * n_uavs,
        checkpoint_freq=1_000_000 * n_uavs,  # about every 10 minutes here; a buffer of 1e6 joint transitions is ~0.5 GB
    )
    return values


PRESETS: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {"paper": paper_preset}


@dataclasses.dataclass(frozen=True)
class PaperRun:
    n_uavs: int
    sigma: float
    seed: int

    @property
    def key(self) -> str:
        return f"n{self.n_uavs}d{threats_for(self.n_uavs)}_sigma{self.sigma:g}_seed{self.seed}"

    def config(self, episodes: int, work_dir: Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
        given = {"n_uavs": self.n_uavs, "sigma": self.sigma, "seed": self.seed, "episodes": episodes}
        given.update(overrides or {})
        values = {**paper_preset(given), **given, "log_dir": str(work_dir), "progress_bar": False, "verbose": 0}
        return TrainConfig(**values)


EXPERIMENTS: dict[str, Callable[[int], list[PaperRun]]] = {
    "table1": lambda seeds: [PaperRun(3, sigma, seed) for seed in range(seeds) for sigma in PAPER_TABLE1],
    # N = 3 last: Table 1 holds it too, and a run whose result exists is not trained again
    "scaling": lambda seeds: [PaperRun(n, 0.1, seed) for n in (5, 4, 3) for seed in range(seeds)],
}


class RunInterrupted(Exception):
    """A run stopped by SIGINT or SIGTERM; its checkpoint is saved, and the next ``--resume`` continues it."""


def train_run(
    run: PaperRun,
    episodes: int,
    work_dir: Path,
    progress: Callable[[str], None],
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train (or resume, or only evaluate, if its training ended) one run; its result entry."""
    run_dir = work_dir / "runs" / run.key
    config = run.config(episodes, work_dir, overrides)
    final = run_dir / "final_model.zip"
    if final.exists():
        from stapp_sb3.maddpg import MADDPG

        progress(f"{run.key}: training ended before, evaluating {final}")
        model: Any = MADDPG.load(final, device="cpu")
    else:
        resume = _started(work_dir, run)
        progress(f"{run.key}: {'resuming' if resume else 'training'} in {run_dir}")
        if resume:
            config = resume_config(run_dir, {"episodes": episodes})
        result = train(config, run_dir, resume=resume)
        if result.interrupted:
            raise RunInterrupted(result.interrupted_by)
        model = result.model
    record = model.training_episodes  # type: ignore[attr-defined]
    info = json.loads((run_dir / "run_info.json").read_text(encoding="utf-8"))
    return {
        "key": run.key,
        "sigma": run.sigma,
        "n_uavs": run.n_uavs,
        "n_threats": threats_for(run.n_uavs),
        "seed": run.seed,
        "algo": config.algo,
        "observation_encoding": config.observation_encoding,
        "share_actor": config.share_actor,
        "share_critic": config.share_critic,
        "policy_gradient": config.policy_gradient,
        "episodes": record["episodes"],
        "env_steps": record["env_steps"],
        "wall_seconds": info.get("wall_seconds"),
        "stopped": record["stopped"] or "budget",
        "train_tcr": training_tcr(record),
        "eval": evaluate_model(model, config),
        "curve": record["blocks"],
        "git_revision": info.get("git_revision"),
        "overrides": dict(overrides or {}),
    }


def _started(work_dir: Path, run: PaperRun) -> bool:
    """Whether ``run`` has a checkpoint to resume from (it was interrupted)."""
    return any((work_dir / "runs" / run.key / "checkpoints").glob("model_*_steps.zip"))


def eval_config(n_uavs: int, sigma: float, episodes: int) -> TrainConfig:
    """The fixed evaluation set of an (N, sigma): ``episodes`` layouts from ``EVAL_SEED``."""
    return TrainConfig(
        n_uavs=n_uavs,
        n_threats=threats_for(n_uavs),
        sigma=sigma,
        eval_episodes=episodes,
        eval_seed=EVAL_SEED,
        arrival_radius=0.0,
        observation_encoding="spec",
    )


def evaluate_model(model: Any, config: TrainConfig) -> dict[str, float]:
    from stapp_sb3.policy import model_policy

    evaluation = eval_config(config.n_uavs, config.sigma, config.eval_episodes)
    env_kwargs: dict[str, Any] = dict(evaluation.env_kwargs, action_noise=0.0)
    policy = model_policy(model, "paper", raw_env(**env_kwargs))
    summary = evaluate(policy, evaluation_layouts(evaluation), env_kwargs).summary
    return {key: summary[key] for key in ("tcr", "cpbaa", "cpbat", "distance_ratio")}


def result_path(out_dir: Path, run: PaperRun) -> Path:
    return out_dir / "runs" / f"{run.key}.json"


def read_results(out_dir: Path, runs: Sequence[PaperRun]) -> list[dict[str, Any]]:
    return [json.loads(path.read_text()) for path in map(lambda run: result_path(out_dir, run), runs) if path.exists()]


def run_study(
    experiment: str,
    out_dir: Path,
    seeds: int = 3,
    episodes: int = PAPER_EPISODES,
    storage: str | None = None,
    work_dir: Path = Path("logs/paper"),
    max_runs: int | None = None,
    progress: Callable[[str], None] = print,
    resume: bool = False,
    overrides: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Claim and train the runs of ``experiment`` until none is left (or ``max_runs`` are done); then write its
    tables from every finished run. Returns the finished runs' results.

    :param resume: continue a study that already has runs in ``storage`` (without it such a study is an error)
    :param overrides: TrainConfig values over the preset's (recorded in each result; for tests and smaller studies)
    """
    import optuna

    from stapp_sb3.tuning.storage import fail_dead_worker_trials, open_storage

    runs = EXPERIMENTS[experiment](seeds)
    study_name = f"paper-{experiment}"
    backend = open_storage(storage, study_name, work_dir, heartbeat_interval=60, grace_period=600, max_retry=3)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=study_name, storage=backend, load_if_exists=True)
    if study.get_trials(deepcopy=False) and not resume:
        raise ValueError(f"study {study_name} already has runs in this storage: add --resume to continue them")
    recorded = study.user_attrs.get("episodes")
    if recorded is not None and recorded != episodes:
        raise ValueError(f"--episodes {episodes}: study {study_name} in this storage runs {recorded} episodes a run")
    study.set_user_attr("episodes", episodes)
    states = optuna.trial.TrialState
    fail_dead_worker_trials(study, backend, max_retry=3)
    live = study.get_trials(deepcopy=False, states=(states.WAITING, states.RUNNING, states.COMPLETE))
    claimed = {run.key for run in map(_run_of, live) if run is not None}
    for run in runs:  # new runs, and those whose trial failed (a run interrupted, or out of retries)
        if run.key not in claimed:
            study.enqueue_trial(dataclasses.asdict(run), user_attrs={"run": dataclasses.asdict(run)})
    done = 0
    try:
        while max_runs is None or done < max_runs:
            fail_dead_worker_trials(study, backend, max_retry=3)
            if not study.get_trials(deepcopy=False, states=(states.WAITING,)):
                break
            objective = _Objective(study, runs, out_dir, episodes, work_dir, progress, overrides)
            study.optimize(objective, n_trials=1)
            done += objective.finished
    finally:
        eval_episodes = int((overrides or {}).get("eval_episodes", EVAL_EPISODES))
        write_tables(experiment, out_dir, runs, progress, eval_episodes)
    return read_results(out_dir, runs)


def _run_of(trial: Any) -> PaperRun | None:
    """The run a trial holds: its parameters, or (still waiting) the run it was enqueued with (``enqueue_trial``
    keeps those in the ``fixed_params`` system attribute; a retry has only that)."""
    values = trial.params or trial.user_attrs.get("run") or trial.system_attrs.get("fixed_params")
    return PaperRun(**values) if values else None


@dataclasses.dataclass
class _Objective:
    """One trial: claim the run it holds, train it (or take its result file), return its training TCR.

    An interrupted run goes first: a trial that pops a run never started while an interrupted one (a checkpoint,
    its trial failed and enqueued again behind the others) waits is pruned and its run enqueued again, behind it.
    Otherwise one worker stopped every few hours would start a new run each time and finish none.
    """

    study: Any
    runs: Sequence[PaperRun]
    out_dir: Path
    episodes: int
    work_dir: Path
    progress: Callable[[str], None]
    overrides: dict[str, Any] | None
    finished: bool = False  # the trial ended with its run's result (not pruned)

    def __call__(self, trial: Any) -> float:
        import optuna

        from stapp_sb3.tuning.storage import worker_identity

        if not {"run", "retry_of"} & set(trial.user_attrs):  # no waiting trial was left when this one was asked for
            raise optuna.TrialPruned("no run left to claim")
        run = PaperRun(
            trial.suggest_categorical("n_uavs", sorted({r.n_uavs for r in self.runs})),
            trial.suggest_categorical("sigma", sorted({r.sigma for r in self.runs})),
            trial.suggest_categorical("seed", sorted({r.seed for r in self.runs})),
        )
        running = self.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
        if any(other.number != trial.number and _run_of(other) == run for other in running):
            raise optuna.TrialPruned(f"{run.key} is claimed by another worker")  # two workers enqueued it at once
        path = result_path(self.out_dir, run)
        if not path.exists() and not _started(self.work_dir, run):
            waiting = self.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))
            interrupted = [other for other in map(_run_of, waiting) if other and _started(self.work_dir, other)]
            if interrupted:
                self.study.enqueue_trial(dataclasses.asdict(run), user_attrs={"run": dataclasses.asdict(run)})
                raise optuna.TrialPruned(f"{run.key} waits behind the interrupted {interrupted[0].key}")
        trial.set_user_attr("worker", worker_identity())
        if not path.exists():  # the other study (both have N = 3 at sigma 0.1) may have run it
            write_json_atomic(path, train_run(run, self.episodes, self.work_dir, self.progress, self.overrides))
            self.progress(f"{run.key}: result in {path}")
        result = json.loads(path.read_text())
        self.finished = True
        return float(result["train_tcr"] or 0.0)  # NaN would fail the trial, and the run be claimed again


# --- tables and figures ------------------------------------------------------------------------------------------

# The shipped policies and what they fly with (stapp evaluate --list; their training in the manifest).
REFERENCE_POLICIES = {
    "classical": "classical planner (Hungarian assignment over shortest paths, replanned every step)",
    "matd3-assign-n3d2": "MATD3 on the assignment encoding, with the arrival hold and the safety filter",
    "matd3-assign-n5d4": "MATD3 on the assignment encoding, with the arrival hold and the safety filter",
    "td3-assign-n5d4": "parameter-shared TD3 on the assignment encoding, with the arrival hold and the safety filter",
    "joint-n3d2": "the learned joint policy (entity policy imitating the planner), the env's own observations alone",
    "joint-n5d4": "the learned joint policy (entity policy imitating the planner), the env's own observations alone",
}


def reference_rows(out_dir: Path, n_uavs: int, episodes: int) -> dict[str, dict[str, Any] | None]:
    """The project's own methods and the classical planner on the same evaluation layouts (cached in
    ``out_dir/runs/reference-n<N>-<episodes>.json``, with each shipped file's sha256: the metrics do not depend on
    sigma, and a name shipped anew is flown again); None where a policy cannot fly N."""
    from stapp_sb3.policy import load_policy
    from stapp_sb3.pretrained import manifest

    path = out_dir / "runs" / f"reference-n{n_uavs}-{episodes}.json"
    cached = json.loads(path.read_text()) if path.exists() else {}
    cached = {ALIASES.get(spec, spec): row for spec, row in cached.items()}  # caches written under the old names
    shipped = {spec: manifest().get(spec, {}).get("sha256") for spec in REFERENCE_POLICIES}
    cached = {
        spec: row
        for spec, row in cached.items()
        if spec in shipped and (row or {}).get("sha256", shipped[spec]) == shipped[spec]  # rows before sha256: kept
    }
    if set(cached) != set(REFERENCE_POLICIES):
        evaluation = eval_config(n_uavs, 0.1, episodes)
        env_kwargs: dict[str, Any] = dict(evaluation.env_kwargs, action_noise=0.0)
        layouts = evaluation_layouts(evaluation)
        for spec in REFERENCE_POLICIES:
            if spec in cached:
                continue
            try:
                policy = load_policy(spec, raw_env(**env_kwargs))
            except ValueError:  # trained for another N
                cached[spec] = None
                continue
            summary = evaluate(policy, layouts, env_kwargs).summary
            row = {key: summary[key] for key in ("tcr", "cpbaa", "cpbat", "distance_ratio")}
            cached[spec] = {**row, "sha256": shipped[spec]}
        write_json_atomic(path, cached)
    return cached


def _stat(values: Sequence[float], percent: bool = True, digits: int = 2) -> str:
    if not values:
        return "-"
    scale = 100 if percent else 1
    mean, std = scale * float(np.mean(values)), scale * float(np.std(values))
    unit = "%" if percent else ""
    return f"{mean:.{digits}f}{unit} ± {std:.{digits}f}" if len(values) > 1 else f"{mean:.{digits}f}{unit}"


def _machine() -> str:
    import os
    import platform

    return f"{os.cpu_count()} cores ({platform.machine()}, {platform.processor() or 'unknown CPU'})"


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def write_tables(
    experiment: str,
    out_dir: Path,
    runs: Sequence[PaperRun],
    progress: Callable[[str], None],
    eval_episodes: int = EVAL_EPISODES,
) -> None:
    """``<experiment>.json``, ``.md`` and ``.png`` in ``out_dir`` from the finished runs."""
    results = read_results(out_dir, runs)
    if not results:
        return
    write_json_atomic(out_dir / f"{experiment}.json", {"preset": "paper", "runs": results})
    groups = sorted({(run.n_uavs, run.sigma) for run in runs})
    seeds = len({run.seed for run in runs})
    lines = [
        f"# {'Table 1' if experiment == 'table1' else 'The scaling study'} with the paper preset",
        "",
        f"`stapp reproduce {experiment} --preset paper --seeds {seeds} --resume` (every run: "
        f"`stapp train --preset paper --n-uavs N --sigma S --seed K`; presets in docs/maddpg.md). "
        f"{len(results)} of {len(runs)} runs finished. Evaluation: {eval_episodes} layouts from seed {EVAL_SEED}, "
        "deterministic; train TCR: the last 1,000 training episodes, with exploration (eq. 5). Mean ± std over "
        "the finished seeds.",
        "",
        f"Trained one run per CPU core (torch on one thread) on {_machine()}, at revision"
        f" {', '.join(sorted({str(r.get('git_revision')) for r in results}))}.",
        "",
        "| N_U | N_D | sigma | seeds | eval TCR | eval CPBAA | eval CPBAT | train TCR | episodes | wall hours "
        "| paper TCR | paper CPBAA | paper CPBAT |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n_uavs, sigma in groups:
        group = [r for r in results if (r["n_uavs"], r["sigma"]) == (n_uavs, sigma)]
        paper = PAPER_TABLE1.get(sigma) if n_uavs == 3 else None
        paper_cells = [f"{100 * paper[i]:.2f}%" for i in (2, 0, 1)] if paper else ["-", "-", "-"]
        episodes = _stat([r["episodes"] for r in group], percent=False, digits=0)
        hours = _stat([r["wall_seconds"] / 3600 for r in group if r["wall_seconds"]], percent=False)
        lines.append(
            f"| {n_uavs} | {threats_for(n_uavs)} | {sigma:g} | {len(group)}"
            f" | {_stat([r['eval']['tcr'] for r in group])}"
            f" | {_stat([r['eval']['cpbaa'] for r in group], digits=3)}"
            f" | {_stat([r['eval']['cpbat'] for r in group], digits=3)}"
            f" | {_stat([r['train_tcr'] for r in group if r['train_tcr'] is not None])} | {episodes} | {hours} | "
            + " | ".join(paper_cells)
            + " |"
        )
    lines += ["", "The project's own methods and the classical planner on the same evaluation layouts:", ""]
    lines += ["| N_U | policy | TCR | CPBAA | CPBAT | distance ratio |", "|---|---|---|---|---|---|"]
    for n_uavs in sorted({n for n, _ in groups}):
        for spec, summary in reference_rows(out_dir, n_uavs, eval_episodes).items():
            if summary is not None:
                lines.append(
                    f"| {n_uavs} | {spec}: {REFERENCE_POLICIES[spec]} | {100 * summary['tcr']:.1f}% |"
                    f" {100 * summary['cpbaa']:.3f}% |"
                    f" {100 * summary['cpbat']:.3f}% | {_ratio(summary['distance_ratio'])} |"
                )
    lines += ["", *claims(experiment, results, len(runs)), "", f"![{experiment}]({experiment}.png)", ""]
    write_text_atomic(out_dir / f"{experiment}.md", "\n".join(lines))
    plot_curves(out_dir / f"{experiment}.png", results, "sigma" if experiment == "table1" else "n_uavs")
    progress(f"{experiment}: {len(results)} of {len(runs)} runs in {out_dir / (experiment + '.md')}")


def claims(experiment: str, results: list[dict[str, Any]], n_runs: int) -> list[str]:
    """The paper's claims, each held or not on the finished runs (or not yet measured). Table 1's are judged as the
    paper measures (eq. 5): on the last 1,000 training episodes of each run (``curve``'s last point), and a
    difference of means counts only beyond twice its standard error over the seeds."""
    if len(results) < n_runs:
        return [f"The paper's claims are judged once all {n_runs} runs have finished."]

    if experiment == "table1":
        if any(not r["curve"] for r in results):
            return [
                "The paper's claims are judged on the last 1,000 training episodes of each run (eq. 5); runs of fewer"
                " episodes have none, so they are not judged here."
            ]

        def final(sigma: float, key: str) -> np.ndarray:
            return np.array([r["curve"][-1][key] for r in results if r["sigma"] == sigma])

        def compare(key: str, low: float, high: float) -> tuple[float, float, bool]:
            """(mean at ``low``, mean at ``high``, whether high - low exceeds twice its standard error)."""
            a, b = final(low, key), final(high, key)
            error = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b)) if min(len(a), len(b)) > 1 else math.inf
            return float(a.mean()), float(b.mean()), abs(b.mean() - a.mean()) > 2 * error

        def verdict(held: bool, beyond_noise: bool) -> str:
            return ("held" if held else "did not hold") + ("" if beyond_noise else ", within the seeds' spread")

        tcr = {sigma: float(final(sigma, "tcr").mean()) for sigma in PAPER_TABLE1}
        best = max(tcr, key=tcr.__getitem__)
        runner_up = max((sigma for sigma in tcr if sigma != 0.1), key=tcr.__getitem__)
        at_best = compare("tcr", runner_up, 0.1)
        at_03 = compare("tcr", 0.3, 0.1)
        lines = [
            "Claims of the paper, judged as it measures (eq. 5: the last 1,000 training episodes of each run; a"
            " difference counts beyond twice its standard error over the seeds):",
            f"- sigma = 0.1 has the best TCR: {verdict(best == 0.1, at_best[2])} (sigma = 0.1: {tcr[0.1]:.1%}; best"
            f" of the others, sigma = {runner_up:g}: {tcr[runner_up]:.1%});",
            f"- sigma = 0.3 has a lower TCR than 0.1: {verdict(at_03[0] < at_03[1], at_03[2])} ({at_03[0]:.1%} against"
            f" {at_03[1]:.1%});",
        ]
        for key, name in (("cpbaa", "CPBAA"), ("cpbat", "CPBAT")):
            means = [float(final(sigma, key).mean()) for sigma in PAPER_TABLE1]
            falls = all(later < earlier for earlier, later in zip(means, means[1:]))
            ends = compare(key, 0.0, 0.3)
            lines.append(
                f"- {name} falls as sigma grows (Fig. 7): {verdict(falls, ends[2])} ("
                + ", ".join(f"{sigma:g}: {mean:.3%}" for sigma, mean in zip(PAPER_TABLE1, means))
                + ");"
            )
        lines[-1] = lines[-1][:-1] + "."
        return lines
    hours = {n: np.mean([r["wall_seconds"] for r in results if r["n_uavs"] == n]) for n in (3, 4, 5)}
    slower = hours[3] < hours[4] < hours[5]
    return [
        "Claims of the paper:",
        f"- training takes longer with N: {'held' if slower else 'did not hold'} (wall hours "
        + ", ".join(f"N = {n}: {h / 3600:.2f}" for n, h in hours.items())
        + ");",
        "- TCR at N = 4 and 5: the paper gives no number (Fig. 8d); ours are in the table.",
    ]


def plot_curves(path: Path, results: list[dict[str, Any]], by: str) -> None:
    """Figs. 7-8 from the training episodes (reward, CPBAA, CPBAT, TCR per 1,000 episodes, mean over seeds) and,
    for the scaling study, Fig. 9's training time against N."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ("mean_reward", "cpbaa", "cpbat", "tcr")
    panels = len(keys) + (by == "n_uavs")
    figure, axes = plt.subplots(1, panels, figsize=(4 * panels, 3.4))
    for value in sorted({r[by] for r in results}):
        curves = [r["curve"] for r in results if r[by] == value and r["curve"]]
        if not curves:
            continue
        length = min(len(curve) for curve in curves)
        episodes = [block["episodes"] for block in curves[0][:length]]
        for axis, key in zip(axes, keys):
            values = np.array([[block[key] for block in curve[:length]] for curve in curves])
            axis.plot(episodes, values.mean(axis=0), label=f"{'sigma' if by == 'sigma' else 'N'} = {value:g}")
            axis.set_title(key)
            axis.set_xlabel("training episodes")
    if by == "n_uavs":
        sizes = sorted({r["n_uavs"] for r in results})
        hours = [[r["wall_seconds"] / 3600 for r in results if r["n_uavs"] == n] for n in sizes]
        axes[-1].bar([str(n) for n in sizes], [np.mean(h) for h in hours], yerr=[np.std(h) for h in hours], capsize=3)
        axes[-1].set_title("training wall hours")
        axes[-1].set_xlabel("N_U")
    axes[0].legend()
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=100)
    plt.close(figure)
