"""Evaluation: any policy on a fixed set of layouts, the spec's metrics, and the ``stapp-eval/1`` document.

Metrics (``docs/environment.md``, "Metrics"), over the episodes of one evaluation:

- TCR = episodes that reached task complete / episodes;
- CPBAA = UAV-UAV collision pair-steps / sum over episodes of (steps x N_U); CPBAT likewise for UAV-threat pairs;
- distance ratio = total path length of all UAVs until completion / total of the distance optimum
  (:func:`stapp_sb3.planners.optimal_total_distance`), both summed over the *completed* episodes only, and only
  over layouts with static targets (the optimum is defined for those); ``None`` when there is no such episode;
- mean steps over all episodes;
- decision time per step = median over all steps of the policy's wall time to decide for all UAVs, in µs.

Collisions and completion are the env's own counts (its ``infos``, kept in the :class:`EpisodeRecord`), never
recomputed here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stapp_sb3.atomic_write import write_json_atomic
from stapp_sb3.envs.mutapp import DEFAULTS, raw_env
from stapp_sb3.envs.scenario import Layout, ScenarioSet, generate_scenarios
from stapp_sb3.planners import optimal_total_distance
from stapp_sb3.policy import Policy, flight_of
from stapp_sb3.rollout import EpisodeRecord, run_episode

EVAL_FORMAT = "stapp-eval/1"
CONFIG_KEYS = ("max_steps", "dt", "max_speed", "sigma")


@dataclass
class EvaluationResult:
    """One policy evaluated on a list of layouts.

    :param policy: the policy spec string (what ``load_policy`` took), or the policy's name
    :param scenarios: the scenario file the layouts came from (None for generated or given layouts)
    :param env_config: the env's keyword arguments (``raw_env(**env_config)``), action noise 0
    :param records: one :class:`EpisodeRecord` per layout, in order
    :param optimal_distances: per episode, the distance optimum of its layout (None where targets move)
    :param summary: the ``summary`` object of ``stapp-eval/1``
    :param flight: how the policy flew (``stapp_sb3.policy.flight_of``): its observation encoding, arrival hold radius
        and safety filter
    """

    policy: str
    scenarios: str | None
    env_config: dict[str, Any]
    records: list[EpisodeRecord]
    optimal_distances: list[float | None]
    summary: dict[str, Any]
    flight: dict[str, Any] | None = None


def summarize(records: Sequence[EpisodeRecord], optimal_distances: Sequence[float | None]) -> dict[str, Any]:
    """The spec's metrics over episodes (see the module docstring), as the ``summary`` object of ``stapp-eval/1``."""
    if not records:
        raise ValueError("no episodes to summarize")
    n_uavs = records[0].agents.shape[1]
    uav_steps = sum(record.steps for record in records) * n_uavs
    static_completed = [
        (record.path_lengths.sum(), optimum)
        for record, optimum in zip(records, optimal_distances)
        if record.completed and optimum is not None
    ]
    distance_ratio = None
    if static_completed:
        flown, optimum = np.sum(static_completed, axis=0)
        distance_ratio = float(flown / optimum) if optimum > 0 else None
    decisions = np.concatenate([record.decision_seconds for record in records])
    return {
        "episodes": len(records),
        "tcr": float(np.mean([record.completed for record in records])),
        "cpbaa": float(sum(int(record.agent_agent_collisions.sum()) for record in records) / uav_steps),
        "cpbat": float(sum(int(record.agent_threat_collisions.sum()) for record in records) / uav_steps),
        "distance_ratio": distance_ratio,
        "mean_steps": float(np.mean([record.steps for record in records])),
        "decision_us_per_step": float(np.median(decisions) * 1e6),
    }


def scenario_env_config(
    scenario_set: ScenarioSet, sigma: float = DEFAULTS["sigma"], max_steps: int = DEFAULTS["max_steps"]
) -> dict[str, Any]:
    """The env keyword arguments for a scenario set: its counts and radii (target velocities come with each layout)."""
    return {
        "n_uavs": scenario_set.n_uavs,
        "n_targets": scenario_set.n_targets,
        "n_threats": scenario_set.n_threats,
        "sigma": sigma,
        "max_steps": max_steps,
        "uav_radius": scenario_set.sizes["agent"],
        "target_radius": scenario_set.sizes["target"],
        "threat_radius": scenario_set.sizes["threat"],
    }


def layout_optimum(layout: Layout) -> float | None:
    """The distance optimum of a layout with static targets; None when its targets move."""
    if np.any(layout.target_velocities):
        return None
    return optimal_total_distance(layout.agents, layout.targets, layout.threats, layout.sizes)


def evaluate(
    policy: Policy,
    layouts: ScenarioSet | Sequence[Layout],
    env_config: dict[str, Any],
    policy_spec: str | None = None,
    scenarios: str | None = None,
) -> EvaluationResult:
    """Run ``policy`` once on every layout in a deterministic env and compute the spec's metrics.

    :param policy: anything with the :class:`stapp_sb3.policy.Policy` interface
    :param layouts: a scenario set or a list of layouts
    :param env_config: keyword arguments of ``raw_env``; ``action_noise`` is forced to 0 (evaluation is deterministic)
    :param policy_spec: the spec string to record (default: ``policy.name``)
    :param scenarios: the scenario file to record (default: a scenario set's source, else None)
    """
    env_config = dict(env_config, action_noise=0.0)
    env = raw_env(**env_config)
    scenario_list = layouts.layouts if isinstance(layouts, ScenarioSet) else list(layouts)
    if not scenario_list:
        raise ValueError("evaluate: no layouts given")
    records = [run_episode(env, policy, layout) for layout in scenario_list]
    env.close()
    optimal_distances = [layout_optimum(layout) for layout in scenario_list]
    return EvaluationResult(
        policy=policy_spec if policy_spec is not None else policy.name,
        scenarios=scenarios if scenarios is not None or not isinstance(layouts, ScenarioSet) else layouts.source,
        env_config=env.config,
        records=records,
        optimal_distances=optimal_distances,
        summary=summarize(records, optimal_distances),
        flight=flight_of(policy),
    )


def evaluate_random(
    policy: Policy,
    n_episodes: int,
    seed: int,
    env_config: dict[str, Any],
    policy_spec: str | None = None,
) -> EvaluationResult:
    """Evaluate on ``n_episodes`` random layouts drawn from ``seed`` with the env's counts and target speed."""
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes: expected a positive integer, got {n_episodes!r}")
    env = raw_env(**env_config)
    generated = generate_scenarios(
        n_episodes, seed, env.n_uavs, env.n_targets, env.n_threats, env.target_speed, prefix="eval"
    )
    return evaluate(policy, generated.layouts, env_config, policy_spec)


def evaluation_document(result: EvaluationResult) -> dict[str, Any]:
    """The ``stapp-eval/1`` document of an evaluation (``docs/environment.md``); positions at full precision."""
    return {
        "format": EVAL_FORMAT,
        "policy": result.policy,
        "scenarios": result.scenarios,
        "config": {key: result.env_config[key] for key in CONFIG_KEYS},
        "flight": result.flight,
        "summary": dict(result.summary),
        "episodes": [
            {
                "id": record.id,
                "completed": record.completed,
                "steps": record.steps,
                "agent_agent_collisions": int(record.agent_agent_collisions.sum()),
                "agent_threat_collisions": int(record.agent_threat_collisions.sum()),
                "path_length": float(record.path_lengths.sum()),
                "agents": record.agents.tolist(),
                "targets": record.targets.tolist(),
            }
            for record in result.records
        ],
    }


def write_evaluation(path: str | os.PathLike[str], result: EvaluationResult) -> None:
    """Write the ``stapp-eval/1`` document atomically (no partial file, even on failure)."""
    write_json_atomic(path, evaluation_document(result))


def format_summary(result: EvaluationResult) -> str:
    """The summary as a Markdown table: one header row and one row for this policy."""
    summary = result.summary
    ratio = "-" if summary["distance_ratio"] is None else f"{summary['distance_ratio']:.3f}"
    header = (
        "| policy | flight | scenarios | episodes | TCR | CPBAA | CPBAT | distance ratio | mean steps "
        "| decision / step |"
    )
    row = (
        f"| {result.policy} | {format_flight(result.flight)} | {result.scenarios or 'generated'} "
        f"| {summary['episodes']} | {summary['tcr']:.2%} | {summary['cpbaa']:.3%} | {summary['cpbat']:.3%} | {ratio} "
        f"| {summary['mean_steps']:.1f} | {summary['decision_us_per_step']:.0f} µs |"
    )
    return "\n".join([header, "|" + "---|" * 10, row])


def format_flight(flight: dict[str, Any] | None) -> str:
    """``spec``, or the helpers a policy flies with: ``assignment + hold 0.07 + filter``."""
    if flight is None:
        return "-"
    parts = [flight["observation_encoding"]]
    if flight["arrival_radius"]:
        parts.append(f"hold {flight['arrival_radius']:g}")
    if flight["safety_filter"]:
        parts.append("filter")
    return " + ".join(parts)
