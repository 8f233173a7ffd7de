"""Write episodes to an MCAP file with foxglove-sdk: ``/scene`` (SceneUpdate), ``/metrics`` and ``/episode`` (JSON).

See ``topics.py`` for the time layout and ``docs/mcap.md`` for the file as a whole.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from stapp_sb3.atomic_write import atomic_path
from stapp_sb3.envs.mutapp import DEFAULTS, raw_env
from stapp_sb3.envs.rendering import UAV_COLOURS
from stapp_sb3.envs.scenario import Layout, generate_scenarios, load_scenarios
from stapp_sb3.evaluation import scenario_env_config
from stapp_sb3.policy import Policy, load_policy
from stapp_sb3.recording import topics
from stapp_sb3.rollout import EpisodeRecord, run_episode

_DISC_HEIGHT = 0.01
_TARGET_HEIGHT = 0.02
# Compact, and refusing NaN (which would make invalid JSON); no circularity check for these flat messages.
_JSON = json.JSONEncoder(separators=(",", ":"), check_circular=False, allow_nan=False)
_LABEL_FONT_PX = 12.0
_PATH_WIDTH_PX = 2.0


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError as error:
        raise ImportError("MCAP recording needs foxglove-sdk: pip install foxglove-sdk") from error
    return foxglove


def full_env_config(env_config: dict[str, Any]) -> dict[str, Any]:
    """The env's keyword arguments with the constructor's defaults filled in for any left out."""
    unknown = set(env_config) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"metadata['env_config']: unknown env argument {min(unknown)!r}")
    return {**DEFAULTS, **env_config}


def _check_metadata(metadata: dict[str, Any]) -> dict[str, Any]:
    for key in ("env_config", "policy", "seed", "scenarios"):
        if key not in metadata:
            raise ValueError(f"metadata: missing key {key!r} (expected env_config, policy, seed, scenarios)")
    if not isinstance(metadata["env_config"], dict):
        raise ValueError("metadata['env_config']: expected a dict of env keyword arguments")
    seed = metadata["seed"]
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"metadata['seed']: expected an int or None, got {seed!r}")
    env_config = full_env_config(metadata["env_config"])
    dt = env_config["dt"]
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"metadata['env_config']['dt']: expected a positive number, got {dt!r}")
    scenarios = metadata["scenarios"]
    return {
        "env_config": env_config,
        "policy": str(metadata["policy"]),
        "seed": None if seed is None else int(seed),
        "scenarios": None if scenarios is None else str(scenarios),
    }


# The scene's bytes are assembled from foxglove-sdk's own encode() of message parts, framed as protobuf
# length-delimited fields (tag byte: field number << 3 | 2). They are the bytes SceneUpdate.encode() gives for the
# whole message, since prost writes fields in field-number order and a repeated message field is its elements
# framed one after the other; parts that do not change between frames are encoded once, and each UAV's path is
# kept as framed points that grow by one a frame instead of a list of Point3 that the SDK converts and encodes
# whole every frame. The plain way, a whole SceneUpdate of SDK messages encoded every frame, is PlainScene in
# benchmarks/mcap_write.py: tests/test_recording.py holds every shape of frame to its bytes, and the benchmark
# times the two; the framing stays only while it writes at least 1.3x faster (docs/benchmarks.md).
_UPDATE_DELETIONS, _UPDATE_ENTITIES = b"\x0a", b"\x12"  # SceneUpdate fields 1 and 2
_ENTITY_SPHERES, _ENTITY_LINES, _ENTITY_TEXTS = b"\x4a", b"\x5a", b"\x6a"  # SceneEntity fields 9, 11 and 13
_POSE = b"\x0a"  # field 1: SpherePrimitive.pose, TextPrimitive.pose and Pose.position
_LINE_POINTS = b"\x2a"  # LinePrimitive field 5


@functools.lru_cache(maxsize=1 << 16)  # the same few thousand lengths, every frame
def _varint(value: int) -> bytes:
    """A protobuf varint: 7 bits a byte, low bits first."""
    encoded = bytearray()
    while value >= 0x80:
        encoded.append(value & 0x7F | 0x80)
        value >>= 7
    encoded.append(value)
    return bytes(encoded)


def _field(tag: bytes, payload: bytes) -> bytes:
    """A length-delimited protobuf field: tag, the payload's length as a varint, payload."""
    return tag + _varint(len(payload)) + payload


def _nested_prefix(size: int, layers: Sequence[tuple[bytes, int]]) -> bytes:
    """The tags and lengths that open length-delimited fields nested around a payload of ``size`` bytes.

    :param layers: from the innermost field out, each field's tag and how many bytes follow, inside it, the payload
        or the field it holds; the outermost field is then this prefix, the payload and those bytes in order
    """
    prefix = b""
    for tag, after in layers:
        head = tag + _varint(size)
        prefix = head + prefix
        size += len(head) + after
    return prefix


class _Style:
    """Sizes and colours of the scene, and the foxglove objects and encoded parts that never change (shared by all
    messages)."""

    def __init__(self, env_config: dict[str, Any]) -> None:
        from matplotlib.colors import to_rgb

        messages = _foxglove().messages
        self.m = messages
        self.identity = messages.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)  # the default w is 0, not the identity
        self.sigma = float(env_config["sigma"])
        self.radius = {key: float(env_config[f"{key}_radius"]) for key in ("uav", "target", "threat")}
        self.uav_colours = [messages.Color(r=r, g=g, b=b, a=1.0) for r, g, b in map(to_rgb, UAV_COLOURS)]
        self.covered_colours = [messages.Color(r=r, g=g, b=b, a=0.8) for r, g, b in map(to_rgb, UAV_COLOURS)]
        self.uncovered = messages.Color(r=0.75, g=0.75, b=0.75, a=0.6)
        self.threat = messages.Color(r=0.84, g=0.15, b=0.16, a=0.8)
        self.critical = messages.Color(r=0.84, g=0.15, b=0.16, a=0.25)
        self.label = messages.Color(r=1.0, g=1.0, b=1.0, a=1.0)
        self.uav_size = self._vector(2 * self.radius["uav"], 2 * self.radius["uav"], 2 * self.radius["uav"])
        self.target_size = self._vector(2 * self.radius["target"], 2 * self.radius["target"], _TARGET_HEIGHT)
        self.threat_size = self._vector(2 * self.radius["threat"], 2 * self.radius["threat"], _DISC_HEIGHT)
        critical_diameter = 2 * (self.radius["threat"] + self.sigma)
        self.critical_size = self._vector(critical_diameter, critical_diameter, _DISC_HEIGHT / 2)
        self.label_height = 2 * self.radius["uav"]
        self.origin = self.pose(0.0, 0.0)
        # Encoded parts of every UAV entity: a pose's orientation, and all of the path's LinePrimitive up to its
        # points (LineStrip is the default type, 0) and after them (its colour).
        self.orientation = messages.Pose(orientation=self.identity).encode()
        self.line_head = messages.LinePrimitive(
            type=messages.LinePrimitiveLineType.LineStrip,
            pose=self.origin,
            thickness=_PATH_WIDTH_PX,
            scale_invariant=True,
        ).encode()
        # Vector3(x, y, 0) followed by these bytes is Vector3(x, y, label_height): the label's position.
        self.label_z = messages.Vector3(x=0.0, y=0.0, z=self.label_height).encode()
        self.deletion = _field(
            _UPDATE_DELETIONS, messages.SceneEntityDeletion(type=messages.SceneEntityDeletionType.All).encode()
        )

    def _vector(self, x: float, y: float, z: float) -> Any:
        return self.m.Vector3(x=x, y=y, z=z)

    def pose(self, x: float, y: float, z: float = 0.0) -> Any:
        return self.m.Pose(position=self.m.Vector3(x=x, y=y, z=z), orientation=self.identity)

    def uav_colour(self, index: int) -> Any:
        return self.uav_colours[index % len(self.uav_colours)]

    def target_colour(self, coverer: int) -> Any:
        return self.uncovered if coverer < 0 else self.covered_colours[coverer % len(self.covered_colours)]


class _UavParts:
    """UAV i's entity in one episode: its encoded parts that never change, and its path so far (framed points).

    Per frame only the position changes. ``Vector3(x, y, 0).encode()`` serves as the path's new point (``Point3``
    encodes alike: doubles x=1, y=2, z=3), as the sphere's position and, followed by ``style.label_z``, as the
    label's. ``framing(len(position))`` gives what precedes it in each (a zero coordinate takes no bytes, so the
    lengths vary): the sphere field is ``sphere + position + sphere_tail`` and the label's ``text + position +
    text_tail``.
    """

    def __init__(self, style: _Style, i: int, metadata: list[Any]) -> None:
        m = style.m
        colour = style.uav_colour(i)
        uav_id = f"uav_{i}"
        self.head = m.SceneEntity(frame_id=topics.FRAME_ID, id=uav_id, metadata=metadata).encode()
        sphere_rest = m.SpherePrimitive(size=style.uav_size, color=colour).encode()
        text_rest = m.TextPrimitive(
            billboard=True, font_size=_LABEL_FONT_PX, scale_invariant=True, color=style.label, text=uav_id
        ).encode()
        self.sphere_tail = style.orientation + sphere_rest
        self.text_tail = style.label_z + style.orientation + text_rest
        self.line_tail = m.LinePrimitive(color=colour).encode()
        self.line_size = len(style.line_head) + len(self.line_tail)  # the LinePrimitive's bytes but its points
        pose = (_POSE, len(style.orientation))
        self._sphere_layers = [pose, (_POSE, len(sphere_rest)), (_ENTITY_SPHERES, 0)]
        self._text_layers = [pose, (_POSE, len(text_rest)), (_ENTITY_TEXTS, 0)]
        self._label_z_size = len(style.label_z)
        self._framings: dict[int, tuple[bytes, bytes, bytes]] = {}
        self.path = bytearray()

    def framing(self, size: int) -> tuple[bytes, bytes, bytes]:
        """The prefixes of a position of ``size`` bytes as a path point, in the sphere field and in the label's."""
        framing = self._framings.get(size)
        if framing is None:
            framing = (
                _LINE_POINTS + _varint(size),
                _nested_prefix(size, self._sphere_layers),
                _nested_prefix(size + self._label_z_size, self._text_layers),
            )
            self._framings[size] = framing
        return framing


class _EpisodeScene:
    """The ``/scene`` updates of one episode, encoded. Threat entities never change and are encoded once."""

    def __init__(self, style: _Style, index: int, record: EpisodeRecord) -> None:
        self.style = style
        self.agents = record.agents.tolist()
        self.targets = record.targets.tolist()
        self.covered_by = record.covered_by.tolist()
        # Every entity carries its episode; the frame's step is its log time (see topics.py).
        self.metadata = [style.m.KeyValuePair(key="episode", value=str(index))]
        self.uavs = [_UavParts(style, i, self.metadata) for i in range(record.agents.shape[1])]
        self.target_ids = [f"target_{j}" for j in range(record.targets.shape[1])]
        self.previous_targets: list[tuple[Any, bytes]] = [(None, b"") for _ in self.target_ids]
        self.threat_entities = b"".join(
            _field(_UPDATE_ENTITIES, self._threat(k, x, y).encode()) for k, (x, y) in enumerate(record.threats.tolist())
        )

    def _threat(self, k: int, x: float, y: float) -> Any:
        """Threat k: an opaque disc, over a thinner translucent one sigma wider, which shows as the critical-area
        ring of width sigma around it."""
        style, m = self.style, self.style.m
        discs = [
            m.CylinderPrimitive(
                pose=style.pose(x, y), size=style.threat_size, bottom_scale=1.0, top_scale=1.0, color=style.threat
            )
        ]
        if style.sigma > 0:
            discs.append(
                m.CylinderPrimitive(
                    pose=style.pose(x, y),
                    size=style.critical_size,
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=style.critical,
                )
            )
        return m.SceneEntity(frame_id=topics.FRAME_ID, id=f"threat_{k}", metadata=self.metadata, cylinders=discs)

    def _uav(self, i: int, x: float, y: float) -> bytes:
        """UAV i, a framed entity: a sphere, its label above it and its path so far (a LineStrip)."""
        uav = self.uavs[i]
        position = self.style.m.Vector3(x=x, y=y, z=0.0).encode()
        point, sphere, text = uav.framing(len(position))
        uav.path += point + position
        line = _ENTITY_LINES + _varint(len(uav.path) + uav.line_size)
        entity = b"".join(
            (
                uav.head,
                sphere,
                position,
                uav.sphere_tail,
                line,
                self.style.line_head,
                uav.path,
                uav.line_tail,
                text,
                position,
                uav.text_tail,
            )
        )
        return _UPDATE_ENTITIES + _varint(len(entity)) + entity

    def _target(self, j: int, x: float, y: float, coverer: int) -> bytes:
        """Target j, a framed entity: a cylinder, grey when uncovered, else in the colour of the UAV covering it.

        Static targets rarely change coverage, so the previous frame's bytes are reused while nothing changed.
        """
        key = (x, y, coverer)
        if self.previous_targets[j][0] == key:
            return self.previous_targets[j][1]
        style, m = self.style, self.style.m
        entity = m.SceneEntity(
            frame_id=topics.FRAME_ID,
            id=self.target_ids[j],
            metadata=self.metadata,
            cylinders=[
                m.CylinderPrimitive(
                    pose=style.pose(x, y),
                    size=style.target_size,
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=style.target_colour(coverer),
                )
            ],
        )
        framed = _field(_UPDATE_ENTITIES, entity.encode())
        self.previous_targets[j] = (key, framed)
        return framed

    def update(self, step: int) -> bytes:
        """The encoded SceneUpdate of frame ``step`` (0: the layout); frames must be asked for in order."""
        # Coverage is what the env reported after each step; frame 0 (the layout) shows none.
        coverers = self.covered_by[step - 1] if step > 0 else [-1] * len(self.target_ids)
        # A new episode starts from an empty scene, whatever the previous one left.
        fields = [self.style.deletion] if step == 0 else []
        fields += [self._uav(i, x, y) for i, (x, y) in enumerate(self.agents[step])]
        fields += [self._target(j, x, y, coverers[j]) for j, (x, y) in enumerate(self.targets[step])]
        fields.append(self.threat_entities)
        return b"".join(fields)


def _step_metrics(index: int, record: EpisodeRecord) -> list[dict[str, Any]]:
    """The ``/metrics`` messages of an episode, one per step (steps 1..steps); per-UAV values are lists by UAV."""
    covered_counts = (record.covered_by >= 0).sum(axis=1).tolist()
    columns = zip(
        record.rewards.tolist(),
        record.r1.tolist(),
        record.r2.tolist(),
        record.r3.tolist(),
        record.agent_agent_collisions.tolist(),
        record.agent_threat_collisions.tolist(),
        covered_counts,
        record.covered_by.tolist(),
        strict=True,
    )
    return [
        {
            "episode": index,
            "step": step,
            "reward": reward,
            "r1": r1,
            "r2": r2,
            "r3": r3,
            "agent_agent_collisions": uu,
            "agent_threat_collisions": ud,
            "targets_covered": covered,
            "covered_by": by,
        }
        for step, (reward, r1, r2, r3, uu, ud, covered, by) in enumerate(columns, start=1)
    ]


def _episode_header(index: int, record: EpisodeRecord, start_time_ns: int, dt_ns: int, run: dict[str, Any]) -> dict:
    return {
        "format": topics.FORMAT,
        "episode": index,
        "scenario_id": record.id,
        "steps": record.steps,
        "completed": bool(record.completed),
        "start_time_ns": start_time_ns,
        "dt_ns": dt_ns,
        "path_lengths": record.path_lengths.tolist(),
        **run,
    }


class _Channels:
    """The file's channels, on a private context so that no other open writer receives these messages."""

    def __init__(self) -> None:
        foxglove = _foxglove()
        self.context = foxglove.Context()
        # SceneUpdates go out as the bytes _EpisodeScene assembles, on a channel with SceneUpdate's schema: what
        # SceneUpdateChannel would write for the whole message, without building it.
        scene_update = foxglove.messages.SceneUpdate
        self.scene = foxglove.Channel(
            topics.SCENE_TOPIC, schema=scene_update.get_schema(), message_encoding="protobuf", context=self.context
        )
        self.metrics = foxglove.Channel(topics.METRICS_TOPIC, schema=topics.METRICS_SCHEMA, context=self.context)
        self.episode = foxglove.Channel(topics.EPISODE_TOPIC, schema=topics.EPISODE_SCHEMA, context=self.context)

    def close(self) -> None:
        for channel in (self.scene, self.metrics, self.episode):
            channel.close()

    def log_episode(
        self, style: _Style, index: int, record: EpisodeRecord, start_time_ns: int, dt_ns: int, run: dict[str, Any]
    ) -> None:
        header = _episode_header(index, record, start_time_ns, dt_ns, run)
        self.episode.log(_JSON.encode(header), log_time=start_time_ns)
        scene = _EpisodeScene(style, index, record)
        metrics = _step_metrics(index, record)
        for step in range(record.steps + 1):
            log_time = start_time_ns + step * dt_ns
            self.scene.log(scene.update(step), log_time=log_time)
            if step > 0:
                self.metrics.log(_JSON.encode(metrics[step - 1]), log_time=log_time)


def _write(path: str, records: Sequence[EpisodeRecord], run: dict[str, Any]) -> None:
    foxglove = _foxglove()
    style = _Style(run["env_config"])
    dt_ns = round(run["env_config"]["dt"] * 1e9)
    channels = _Channels()
    # zstd level 1: every frame repeats the paths of the one before, which the fastest level already finds
    # (sizes and times in docs/benchmarks.md, benchmarks/mcap_write.py).
    options = foxglove.mcap.MCAPWriteOptions(compression_level=1)
    try:  # path is atomic_path's temporary file, created empty for this write
        with foxglove.open_mcap(path, allow_overwrite=True, context=channels.context, writer_options=options) as writer:
            start_step = 0
            for index, record in enumerate(records):
                channels.log_episode(style, index, record, start_step * dt_ns, dt_ns, run)
                writer.flush()  # one chunk per episode: a damaged chunk costs only its own episode
                start_step += record.steps + 1
            writer.write_metadata(
                topics.RECORDING_METADATA,
                {
                    "format": topics.FORMAT,
                    "episodes": str(len(records)),
                    "policy": run["policy"],
                    "seed": json.dumps(run["seed"]),
                    "scenarios": json.dumps(run["scenarios"]),
                    "env_config": json.dumps(run["env_config"]),
                },
            )
    finally:
        channels.close()


def write_mcap(path: str | os.PathLike[str], records: Sequence[EpisodeRecord], metadata: dict[str, Any]) -> None:
    """Write episodes to a ``stapp-mcap/1`` file, atomically: a failure never leaves a partial file at ``path``.

    :param records: the episodes, in the order they follow each other in time
    :param metadata: ``env_config`` (the env's keyword arguments; defaults fill any left out), ``policy`` (str),
        ``seed`` (int or None), ``scenarios`` (the scenario file, str or None)
    """
    run = _check_metadata(metadata)
    with atomic_path(path) as temporary:
        _write(str(temporary), records, run)


def record_episodes(
    path: str | os.PathLike[str],
    env: raw_env,
    policy: Policy,
    layouts: Sequence[Layout],
    metadata: dict[str, Any] | None = None,
    seed: int | None = None,
) -> list[EpisodeRecord]:
    """Fly ``policy`` from each layout and write the episodes to ``path``; returns what the env reported.

    :param metadata: as ``write_mcap``'s; ``env_config`` defaults to ``env.config``, ``policy`` to ``policy.name``,
        ``seed`` to ``seed`` and ``scenarios`` to None
    :param seed: seeds the env's generator at the first episode (action noise)
    """
    records = [run_episode(env, policy, layout, seed=seed if i == 0 else None) for i, layout in enumerate(layouts)]
    defaults = {"env_config": env.config, "policy": policy.name, "seed": seed, "scenarios": None}
    write_mcap(path, records, {**defaults, **(metadata or {})})
    return records


def record_scenarios(
    path: str | os.PathLike[str],
    policy_spec: str,
    scenarios_path: str | os.PathLike[str] | None,
    first: int | None = None,
    seed: int | None = 0,
    device: str = "cpu",
    sigma: float = DEFAULTS["sigma"],
    max_steps: int = DEFAULTS["max_steps"],
    random_layouts: int | None = None,
    counts: dict[str, Any] | None = None,
) -> list[EpisodeRecord]:
    """What ``stapp record`` does: fly a policy (a ``load_policy`` spec) on the ``first`` layouts of a scenario set
    (all if None), or on ``random_layouts`` layouts drawn from ``seed`` with ``counts`` (``n_uavs``, ``n_targets``,
    ``n_threats``, ``target_speed``; as ``stapp evaluate --episodes`` draws them), in the env ``stapp evaluate``
    builds, and write them to ``path``."""
    if (scenarios_path is None) == (random_layouts is None):
        raise ValueError("give exactly one of --scenarios FILE|NAME and --episodes N")
    if scenarios_path is not None:
        scenarios = load_scenarios(scenarios_path)
        if first is not None and not 1 <= first <= len(scenarios):
            raise ValueError(f"--first {first}: {scenarios_path} holds {len(scenarios)} scenarios")
        env_config = scenario_env_config(scenarios, sigma, max_steps)
        layouts, source = scenarios.layouts[:first], os.fspath(scenarios_path)
    else:
        if first is not None:
            raise ValueError("--first: takes the first scenarios of a --scenarios set; --episodes draws its own")
        if random_layouts is None or random_layouts < 1:
            raise ValueError(f"--episodes: expected a positive integer, got {random_layouts}")
        env_config = {**(counts or {}), "sigma": sigma, "max_steps": max_steps}
        drawn = raw_env(**env_config)
        layouts = generate_scenarios(
            random_layouts, seed or 0, drawn.n_uavs, drawn.n_targets, drawn.n_threats, drawn.target_speed, prefix="eval"
        ).layouts
        source = None
    env = raw_env(**env_config)
    policy = load_policy(policy_spec, env, seed=seed, device=device)
    metadata = {"env_config": env.config, "policy": policy_spec, "seed": seed, "scenarios": source}
    return record_episodes(path, env, policy, layouts, metadata, seed=seed)
