"""Which topics and frames of a recording hold which objects, hands and states.

A recording names its streams by ROS topic (``/knife`` with
``geometry_msgs/PoseStamped``), by TF child frame (``knife`` on ``/tf``) or by
the ``frame`` column of a CSV pose table. Each stream gets a *name*: the
topic without its leading ``/`` (single-level topics only), the TF or CSV
frame, or the key under which ``[topics]`` / ``[frames]`` renames it. Without
a configuration:

* hands: every stream whose name says hand or wrist
  (:func:`semkg.ingest.names.is_hand_name`: ``HandLeft``, ``r_hand``,
  ``l_wrist``, ...); a hand is never an object;
* objects: every other pose or state stream;
* state of object ``NAME``: topic ``/NAME/state`` (``std_msgs/Bool`` or
  ``std_msgs/String``).

A TOML file overrides any of this (every key optional)::

    actions = ["cut the apple"]           # actions file names may name (default: thesis's 5)
    objects = ["knife", "apple"]          # default: every stream that is not a hand
    hands = ["HandLeft", "HandRight"]     # stream names; default: found by name
    tf_topics = ["/tf"]

    [topics]                              # name -> pose topic
    knife = "/vicon/knife/pose"

    [frames]                              # name -> TF child frame / CSV frame
    knife = "knife_marker"

    [states]                              # name -> state topic
    TV = "/tv_power"

    [detection]                           # fields of DetectionParams
    grasp_distance = 0.4

Every name a configuration gives must exist in at least one recording (see
:func:`semkg.ingest.pipeline.ingest`).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from semkg.errors import IngestError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, released as tomli
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]
from semkg.ingest.detect import DetectionParams
from semkg.ingest.names import is_hand_name

__all__ = ["THESIS_ACTIONS", "IngestConfig", "load_config"]

THESIS_ACTIONS = (
    "cut the apple",
    "light the candle",
    "refill the glass",
    "turn on the TV",
    "write something down",
)

_TOP_KEYS = frozenset(
    {"actions", "objects", "hands", "tf_topics", "topics", "frames", "states", "detection"}
)


@dataclass(frozen=True)
class IngestConfig:
    """Names of the streams to read and the detection parameters.

    Parameters
    ----------
    actions
        Actions a file name may name when a folder is ingested without a
        manifest (default: the thesis's five).
    objects
        Object names to report; empty (the default) means every pose or state
        stream of the recording that is not a hand.
    hands
        Stream names of the hands (controllers, gloves, hand rigid bodies):
        the name a stream has after ``[topics]`` / ``[frames]``, which is the
        frame or topic name itself unless renamed there. Empty (the default):
        every stream whose name says hand or wrist.
    measure_hands
        ``False`` (``--no-hands``): the recordings have no hand stream, so
        *in_hand* is not measured (written as 0) and no hand is looked for.
    tf_topics
        Topics carrying ``tf2_msgs/TFMessage``.
    topics
        Overrides of the pose topic per name (default ``/NAME``).
    frames
        Overrides of the TF child frame or CSV frame per name (default ``NAME``).
    states
        Overrides of the state topic per object (default ``/NAME/state``).
    detection
        Thresholds of the involvement rules.
    source
        Where the configuration came from (its file), for error messages.
    """

    actions: tuple[str, ...] = THESIS_ACTIONS
    objects: tuple[str, ...] = ()
    hands: tuple[str, ...] = ()
    measure_hands: bool = True
    tf_topics: tuple[str, ...] = ("/tf",)
    # Plain dicts rather than read-only proxies: the configuration travels to
    # worker processes and dask workers, and mapping proxies do not pickle.
    topics: Mapping[str, str] = field(default_factory=dict)
    frames: Mapping[str, str] = field(default_factory=dict)
    states: Mapping[str, str] = field(default_factory=dict)
    detection: DetectionParams = field(default_factory=DetectionParams)
    source: str = "the configuration"

    def pose_topic(self, name: str) -> str:
        """The pose topic of object or hand *name*."""
        return self.topics.get(name, f"/{name}")

    def frame(self, name: str) -> str:
        """The TF child frame (or CSV frame) of object or hand *name*."""
        return self.frames.get(name, name)

    def state_topic(self, name: str) -> str:
        """The state topic of object *name*."""
        return self.states.get(name, f"/{name}/state")

    def name_of_topic(self, topic: str) -> str | None:
        """The stream name of a pose topic, or ``None`` if another topic is renamed to it."""
        for name, mapped in self.topics.items():
            if mapped == topic:
                return name
        # /knife -> knife; a deeper topic keeps its path: /hand/right/pose -> hand/right/pose.
        name = topic.strip("/")
        return name if name and name not in self.topics else None

    def name_of_frame(self, frame: str) -> str | None:
        """The object or hand a TF child frame belongs to, or ``None``.

        A leading ``/`` (ROS1 style ``/knife``) is ignored.
        """
        frame = frame.lstrip("/")
        for name, mapped in self.frames.items():
            if mapped.lstrip("/") == frame:
                return name
        return frame if frame and frame not in self.frames else None

    def name_of_state_topic(self, topic: str) -> str | None:
        """The object a state topic belongs to, or ``None``."""
        for name, mapped in self.states.items():
            if mapped == topic:
                return name
        parts = topic.split("/")
        if len(parts) == 3 and parts[0] == "" and parts[2] == "state" and parts[1]:
            return parts[1] if parts[1] not in self.states else None
        return None

    def role(self, name: str) -> str | None:
        """``"hand"``, ``"object"`` or ``None`` (ignored) for stream *name*.

        A listed hand or object is that; a stream named like a hand is a hand
        when no hand is listed and hands are measured, and otherwise ignored
        (never an object unless listed in ``objects``); any other stream is an
        object unless ``objects`` lists others.
        """
        if name in self.hands:
            return "hand" if self.measure_hands else None
        if name in self.objects:
            return "object"
        if is_hand_name(name):
            return "hand" if self.measure_hands and not self.hands else None
        return None if self.objects else "object"

    def wants(self, name: str) -> bool:
        """Whether stream *name* is read (as a hand or an object)."""
        return self.role(name) is not None


def _strings(path: Path, key: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise IngestError(f"{path}: '{key}' must be a list of non-empty strings, got {value!r}")
    return tuple(value)


def _table(path: Path, key: str, value: Any) -> Mapping[str, str]:
    stray = sorted(set(value) & _TOP_KEYS) if isinstance(value, dict) else []
    if stray:
        raise IngestError(
            f"{path}: [{key}] holds {stray[0]!r}: in TOML, top-level keys must come before "
            "the first [table]"
        )
    if not isinstance(value, dict) or not all(isinstance(v, str) and v for v in value.values()):
        raise IngestError(f"{path}: [{key}] must map names to non-empty strings, got {value!r}")
    return dict(value)


def _detection(path: Path, value: Any) -> DetectionParams:
    if not isinstance(value, dict):
        raise IngestError(f"{path}: [detection] must be a table, got {value!r}")
    known = {f.name: f for f in fields(DetectionParams)}
    for key, item in value.items():
        if key not in known:
            raise IngestError(
                f"{path}: unknown [detection] key {key!r}; known: {', '.join(sorted(known))}"
            )
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise IngestError(f"{path}: [detection] {key} must be a number, got {item!r}")
    try:
        return replace(DetectionParams(), **{k: float(v) for k, v in value.items()})
    except ValueError as err:
        raise IngestError(f"{path}: [detection] {err}") from err


def load_config(path: str | Path | None = None) -> IngestConfig:
    """Read an :class:`IngestConfig` from a TOML file (``None``: the defaults).

    Raises
    ------
    IngestError
        If the file is missing, is not TOML, or has an unknown key or a value
        of the wrong type (the message names the file and the key).
    """
    if path is None:
        return IngestConfig()
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except FileNotFoundError as err:
        raise IngestError(f"{path}: configuration file not found") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise IngestError(f"{path}: not valid TOML: {err}") from err
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise IngestError(
            f"{path}: unknown key {unknown[0]!r}; known: {', '.join(sorted(_TOP_KEYS))}"
        )
    kwargs: dict[str, Any] = {}
    for key in ("actions", "objects", "hands", "tf_topics"):
        if key in data:
            kwargs[key] = _strings(path, key, data[key])
    for key in ("topics", "frames", "states"):
        if key in data:
            kwargs[key] = _table(path, key, data[key])
    if "detection" in data:
        kwargs["detection"] = _detection(path, data["detection"])
    return IngestConfig(**kwargs, source=str(path))
