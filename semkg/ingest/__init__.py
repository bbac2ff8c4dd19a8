"""Raw recordings to episodes: read ROS bags / pose tables, detect involvement flags.

``ingest(manifest_or_folder)`` is the entry point; see
:mod:`semkg.ingest.pipeline` for the map-reduce, :mod:`semkg.ingest.detect`
for the rules and their thresholds, :mod:`semkg.ingest.config` for topic and
frame names, :mod:`semkg.ingest.names` for how hands are told by name.
"""

from semkg.ingest.config import THESIS_ACTIONS, IngestConfig, load_config
from semkg.ingest.detect import DetectionParams, Flags, ObjectReport, detect_flags, detect_report
from semkg.ingest.names import is_hand_name
from semkg.ingest.pipeline import (
    EPISODE_COLUMNS,
    EpisodeRow,
    IngestResult,
    Job,
    discover_recordings,
    ingest,
    load_manifest,
    write_episodes,
)
from semkg.ingest.readers import read_recording
from semkg.ingest.streams import PoseStream, Recording, StateStream
from semkg.ingest.writers import BagFormat, PoseLayout, write_recording

__all__ = [
    "EPISODE_COLUMNS",
    "THESIS_ACTIONS",
    "BagFormat",
    "DetectionParams",
    "EpisodeRow",
    "Flags",
    "IngestConfig",
    "IngestResult",
    "Job",
    "ObjectReport",
    "PoseLayout",
    "PoseStream",
    "Recording",
    "StateStream",
    "detect_flags",
    "detect_report",
    "discover_recordings",
    "ingest",
    "is_hand_name",
    "load_config",
    "load_manifest",
    "read_recording",
    "write_episodes",
    "write_recording",
]
