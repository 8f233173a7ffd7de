"""Episodes as MCAP files for Foxglove: ``write_mcap`` / ``record_episodes`` write them, ``read_mcap`` reads them back.

The file layout (topics, schemas, time base) is in ``topics.py`` and ``docs/mcap.md``.
"""

from stapp_sb3.recording.animation import episode_frames, render_episode
from stapp_sb3.recording.reader import RecordingError, ReplayedEpisode, read_mcap
from stapp_sb3.recording.writer import record_episodes, write_mcap

__all__ = [
    "RecordingError",
    "ReplayedEpisode",
    "episode_frames",
    "read_mcap",
    "record_episodes",
    "render_episode",
    "write_mcap",
]
