"""What a ``stapp-mcap/1`` file holds: topic names, the JSON schemas of ``/metrics`` and ``/episode``, the time base.

Time layout: every message's ``log_time`` is simulation time in nanoseconds, never wall-clock time. Frame t of an
episode (t = 0 the layout, t = 1..steps after each step) is logged at ``(start_step + t) * dt_ns``; the first episode
has ``start_step = 0`` and each next one starts one step after the previous one's last frame, so episodes follow
each other without overlap. A frame's step is therefore ``(log_time - start_time_ns) / dt_ns``, with both numbers
from the episode's ``/episode`` header; every ``/scene`` entity carries its episode in its metadata (key ``episode``).
"""

from __future__ import annotations

FORMAT = "stapp-mcap/1"
SCENE_TOPIC = "/scene"
METRICS_TOPIC = "/metrics"
EPISODE_TOPIC = "/episode"
FRAME_ID = "world"
RECORDING_METADATA = "stapp.recording"

_NUMBER = {"type": "number"}
_INTEGER = {"type": "integer"}
_PER_UAV = {"type": "array", "items": _NUMBER}

METRICS_SCHEMA = {
    "title": "stapp.StepMetrics",
    "description": "What the env reported at one step (after the move), for Foxglove's Plot panel",
    "type": "object",
    "properties": {
        "episode": _INTEGER,
        "step": _INTEGER,
        "reward": {**_PER_UAV, "description": "each UAV's reward"},
        "r1": {**_NUMBER, "description": "coverage term, shared by all UAVs"},
        "r2": {**_PER_UAV, "description": "each UAV's UAV-UAV avoidance term"},
        "r3": {**_PER_UAV, "description": "each UAV's threat avoidance term"},
        "agent_agent_collisions": {**_INTEGER, "description": "UAV-UAV pairs in real collision this step"},
        "agent_threat_collisions": {**_INTEGER, "description": "UAV-threat pairs in real collision this step"},
        "targets_covered": _INTEGER,
        "covered_by": {"type": "array", "items": _INTEGER, "description": "covering UAV per target, -1 if none"},
    },
}

EPISODE_SCHEMA = {
    "title": "stapp.Episode",
    "description": "One episode's header, logged at its first frame",
    "type": "object",
    "properties": {
        "format": {"type": "string"},
        "episode": _INTEGER,
        "scenario_id": {"type": "string"},
        "steps": _INTEGER,
        "completed": {"type": "boolean"},
        "start_time_ns": _INTEGER,
        "dt_ns": _INTEGER,
        "path_lengths": {"type": "array", "items": _NUMBER},
        "policy": {"type": "string"},
        "seed": {"type": ["integer", "null"]},
        "scenarios": {"type": ["string", "null"]},
        "env_config": {"type": "object"},
    },
}
