"""MCAP recording cost: write speed, slowdown of an evaluation, hand framing vs the SDK (interleaved repeats).

    python benchmarks/mcap_write.py [--scenarios FILE] [--episodes N] [--repeats R]

For each policy (random, and a cheap deterministic one) it times, alternately, ``evaluate`` alone and ``evaluate``
followed by ``write_mcap`` of its episodes, and prints medians. Recording must not slow an evaluation by more than 2x.

Then, on the same episodes, it times ``write_mcap`` as it is (each SceneUpdate framed by hand from encoded parts) and
with ``PlainScene`` in its place (the whole ``SceneUpdate`` built from foxglove-sdk messages every frame and encoded
by the SDK), in alternating order, checks that both files are byte for byte the same, and prints the medians and the
ratio of the two times (median and range over the repeats). The hand framing stays only while it is at least 1.3x
faster.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.envs.scenario import load_scenarios
from stapp_sb3.evaluation import evaluate, scenario_env_config
from stapp_sb3.policy import Policy, RandomPolicy
from stapp_sb3.recording import topics, write_mcap, writer
from stapp_sb3.rollout import EpisodeRecord

MAX_SLOWDOWN = 2.0
MIN_FRAMING_SPEEDUP = 1.3


class TowardsOwnTarget:
    """Deterministic and cheap: UAV i flies straight at target i (i modulo the targets), from its observation."""

    name = "towards-own-target"

    def __init__(self, layout: ObservationLayout) -> None:
        self.layout = layout

    def reset(self) -> None:
        pass

    def act(self, observations: np.ndarray) -> np.ndarray:
        rows = np.arange(observations.shape[0])
        relative = self.layout.targets_of(observations)[rows, rows % self.layout.n_targets]
        return relative / np.maximum(np.linalg.norm(relative, axis=1, keepdims=True), 1e-9)


class PlainScene:
    """The ``/scene`` updates of one episode the plain way: every frame a whole ``SceneUpdate`` of foxglove-sdk
    messages, encoded by the SDK. The same content as the writer's ``_EpisodeScene`` and the same interface (it takes
    its place in ``write_mcap``); tests/test_recording.py compares the two byte for byte."""

    def __init__(self, style: Any, index: int, record: EpisodeRecord) -> None:
        m = style.m
        self.style = style
        self.agents = record.agents.tolist()
        self.targets = record.targets.tolist()
        self.covered_by = record.covered_by.tolist()
        self.metadata = [m.KeyValuePair(key="episode", value=str(index))]
        self.uav_ids = [f"uav_{i}" for i in range(record.agents.shape[1])]
        self.target_ids = [f"target_{j}" for j in range(record.targets.shape[1])]
        self.paths: list[list[Any]] = [[] for _ in self.uav_ids]  # each UAV's Point3s so far
        self.threats = [self._threat(k, x, y) for k, (x, y) in enumerate(record.threats.tolist())]
        self.deletions = [m.SceneEntityDeletion(type=m.SceneEntityDeletionType.All)]

    def _threat(self, k: int, x: float, y: float) -> Any:
        style, m = self.style, self.style.m
        discs = [(style.threat_size, style.threat)] + (
            [(style.critical_size, style.critical)] if style.sigma > 0 else []
        )
        cylinders = [
            m.CylinderPrimitive(pose=style.pose(x, y), size=size, bottom_scale=1.0, top_scale=1.0, color=colour)
            for size, colour in discs
        ]
        return m.SceneEntity(frame_id=topics.FRAME_ID, id=f"threat_{k}", metadata=self.metadata, cylinders=cylinders)

    def _uav(self, i: int, x: float, y: float) -> Any:
        style, m = self.style, self.style.m
        colour = style.uav_colour(i)
        self.paths[i].append(m.Point3(x=x, y=y, z=0.0))
        return m.SceneEntity(
            frame_id=topics.FRAME_ID,
            id=self.uav_ids[i],
            metadata=self.metadata,
            spheres=[m.SpherePrimitive(pose=style.pose(x, y), size=style.uav_size, color=colour)],
            lines=[
                m.LinePrimitive(
                    type=m.LinePrimitiveLineType.LineStrip,
                    pose=style.origin,
                    thickness=writer._PATH_WIDTH_PX,
                    scale_invariant=True,
                    points=self.paths[i],
                    color=colour,
                )
            ],
            texts=[
                m.TextPrimitive(
                    pose=style.pose(x, y, style.label_height),
                    billboard=True,
                    font_size=writer._LABEL_FONT_PX,
                    scale_invariant=True,
                    color=style.label,
                    text=self.uav_ids[i],
                )
            ],
        )

    def _target(self, j: int, x: float, y: float, coverer: int) -> Any:
        style, m = self.style, self.style.m
        cylinder = m.CylinderPrimitive(
            pose=style.pose(x, y),
            size=style.target_size,
            bottom_scale=1.0,
            top_scale=1.0,
            color=style.target_colour(coverer),
        )
        return m.SceneEntity(
            frame_id=topics.FRAME_ID, id=self.target_ids[j], metadata=self.metadata, cylinders=[cylinder]
        )

    def update(self, step: int) -> bytes:
        """``SceneUpdate(...).encode()`` of frame ``step`` (0: the layout, which deletes every earlier entity)."""
        coverers = self.covered_by[step - 1] if step > 0 else [-1] * len(self.target_ids)
        entities = [self._uav(i, x, y) for i, (x, y) in enumerate(self.agents[step])]
        entities += [self._target(j, x, y, coverers[j]) for j, (x, y) in enumerate(self.targets[step])]
        entities += self.threats
        deletions = self.deletions if step == 0 else []
        return self.style.m.SceneUpdate(deletions=deletions, entities=entities).encode()


def time_policy(policy: Policy, layouts: list, env_config: dict, repeats: int, folder: Path) -> dict[str, float]:
    plain, recorded, writes, steps = [], [], [], 0
    for repeat in range(repeats):
        started = time.perf_counter()
        evaluate(policy, layouts, env_config)
        plain.append(time.perf_counter() - started)

        started = time.perf_counter()
        result = evaluate(policy, layouts, env_config)
        evaluated = time.perf_counter()
        write_mcap(
            folder / f"{policy.name}-{repeat}.mcap",
            result.records,
            {"env_config": result.env_config, "policy": policy.name, "seed": 0, "scenarios": None},
        )
        finished = time.perf_counter()
        recorded.append(finished - started)
        writes.append(finished - evaluated)
        steps = sum(record.steps + 1 for record in result.records)
    write_median = statistics.median(writes)
    return {
        "frames": steps,
        "eval_s": statistics.median(plain),
        "eval_mcap_s": statistics.median(recorded),
        "write_s": write_median,
        "frames_per_s": steps / write_median,
        "slowdown": statistics.median(recorded) / statistics.median(plain),
    }


def time_framing(policy: Policy, layouts: list, env_config: dict, repeats: int, folder: Path) -> dict[str, Any]:
    """``write_mcap`` of the same episodes with the hand-framed scene and with ``PlainScene``, alternately."""
    result = evaluate(policy, layouts, env_config)
    metadata = {"env_config": result.env_config, "policy": policy.name, "seed": 0, "scenarios": None}
    hand_path, plain_path = folder / f"{policy.name}-hand.mcap", folder / f"{policy.name}-plain.mcap"

    def write_hand() -> float:
        started = time.perf_counter()
        write_mcap(hand_path, result.records, metadata)
        return time.perf_counter() - started

    def write_plain() -> float:
        with mock.patch.object(writer, "_EpisodeScene", PlainScene):
            started = time.perf_counter()
            write_mcap(plain_path, result.records, metadata)
            return time.perf_counter() - started

    write_hand()  # warm-up, unmeasured
    write_plain()
    if hand_path.read_bytes() != plain_path.read_bytes():
        raise AssertionError("the hand-framed and the plain SDK recordings differ")
    hand, plain = [], []
    for repeat in range(repeats):
        if repeat % 2:
            plain.append(write_plain())
            hand.append(write_hand())
        else:
            hand.append(write_hand())
            plain.append(write_plain())
    ratios = [p / h for p, h in zip(plain, hand, strict=True)]
    return {
        "frames": sum(record.steps + 1 for record in result.records),
        "hand_s": statistics.median(hand),
        "plain_s": statistics.median(plain),
        "ratio": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="public-n3d2", help="a scenario file or shipped set")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    scenarios = load_scenarios(args.scenarios)
    layouts = scenarios.layouts[: args.episodes]
    env_config = scenario_env_config(scenarios)
    policies: list[Policy] = [
        RandomPolicy(0),
        TowardsOwnTarget(ObservationLayout(scenarios.n_uavs, scenarios.n_targets, scenarios.n_threats)),
    ]
    print(f"{len(layouts)} episodes of {Path(args.scenarios).name}, {args.repeats} interleaved repeats, medians")
    print("| policy | frames | evaluate (s) | evaluate + write_mcap (s) | write (s) | frames/s written | slowdown |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for policy in policies:
            row = time_policy(policy, layouts, env_config, args.repeats, Path(folder))
            worst = max(worst, row["slowdown"])
            print(
                f"| {policy.name} | {row['frames']} | {row['eval_s']:.3f} | {row['eval_mcap_s']:.3f} | "
                f"{row['write_s']:.3f} | {row['frames_per_s']:.0f} | {row['slowdown']:.2f}x |"
            )
        verdict = "ok" if worst <= MAX_SLOWDOWN else "FAIL"
        print(f"worst slowdown {worst:.2f}x (limit {MAX_SLOWDOWN:.0f}x): {verdict}")
        print()
        print("write_mcap of the same episodes, alternately; the files are byte for byte the same")
        print("| policy | frames | hand-framed write (s) | plain SDK write (s) | plain / hand, median (range) |")
        print("|---|---:|---:|---:|---:|")
        least = math.inf
        for policy in policies:
            framing = time_framing(policy, layouts, env_config, args.repeats, Path(folder))
            least = min(least, framing["ratio"])
            print(
                f"| {policy.name} | {framing['frames']} | {framing['hand_s']:.3f} | {framing['plain_s']:.3f} | "
                f"{framing['ratio']:.2f}x ({framing['ratio_min']:.2f}-{framing['ratio_max']:.2f}) |"
            )
    keep = "keep the hand framing" if least >= MIN_FRAMING_SPEEDUP else "use the plain SDK path"
    print(f"least median speed-up of the hand framing {least:.2f}x (rule: {MIN_FRAMING_SPEEDUP}x): {keep}")
    return 0 if worst <= MAX_SLOWDOWN else 1


if __name__ == "__main__":
    sys.exit(main())
