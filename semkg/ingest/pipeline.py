"""Ingest many recordings: manifest or folder -> map (recording -> flags) -> reduce.

The map step reads one recording and detects the flags of every object
present; it is a plain module-level function, so it runs the same in this
process, in local worker processes (``workers > 1``) or on a
``dask.distributed`` cluster (``scheduler``). The reduce step concatenates
the rows in manifest order, so every way of running gives the same table.

Recordings are listed by a manifest (``path,action[,participant,scene]``,
paths relative to the manifest) or, for a folder without ``manifest.csv``,
by file names of the form ``<participant>_<scene>_<action with
underscores>`` plus the recording's suffix, e.g.
``p01_s2_cut_the_apple.bag`` or the ROS2 bag folder ``p01_s2_cut_the_apple``.
"""

from __future__ import annotations

import csv
import logging
import multiprocessing
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from semkg._extras import raise_missing
from semkg.episodes import CRITERIA, EPISODE_COLUMNS, Criterion, EpisodeSet, write_episodes_csv
from semkg.errors import IngestError
from semkg.ingest.config import IngestConfig
from semkg.ingest.detect import ObjectReport, detect_report
from semkg.ingest.names import nearest
from semkg.ingest.readers import RECORDING_SUFFIXES, is_recording, read_recording
from semkg.ingest.streams import Recording

__all__ = [
    "EPISODE_COLUMNS",
    "EpisodeRow",
    "IngestResult",
    "Job",
    "MapResult",
    "check_names",
    "discover_recordings",
    "episodes_from_rows",
    "ingest",
    "load_manifest",
    "process_recording",
    "write_episodes",
]

logger = logging.getLogger(__name__)

_MANIFEST_REQUIRED = ("path", "action")
_MANIFEST_OPTIONAL = ("participant", "scene")

Progress = Callable[[int, int], None]
# How long to wait for a dask scheduler before giving up on it.
_CONNECT_TIMEOUT = "10s"


@dataclass(frozen=True)
class Job:
    """One recording to ingest, with its labels and where it was listed."""

    path: Path
    action: str
    participant: str = ""
    scene: str = ""
    source: str = ""

    @property
    def episode(self) -> str:
        """Episode id: the recording's name without suffix (a ROS2 bag folder's name)."""
        return self.path.stem if self.path.suffix in RECORDING_SUFFIXES else self.path.name


@dataclass(frozen=True)
class EpisodeRow:
    """One row of the episodes table: one object in one episode."""

    episode: str
    action: str
    object: str
    in_hand: bool
    moved: bool
    state_changed: bool
    participant: str
    scene: str

    def as_csv(self) -> tuple[str, ...]:
        """The row as written: flags as ``0``/``1``."""
        return (
            self.episode, self.action, self.object, str(int(self.in_hand)), str(int(self.moved)),
            str(int(self.state_changed)), self.participant, self.scene,
        )  # fmt: skip


@dataclass(frozen=True)
class MapResult:
    """What the map step sends back for one recording.

    Attributes
    ----------
    rows
        Its rows of the episodes table (empty on error).
    error
        Why it could not be ingested, or ``None``.
    warnings
        Lines to warn about (zero stamps, masked positions, missing names).
    messages
        Messages (or CSV rows) read.
    hands, objects
        Stream names taken as hands and as objects.
    names, topics, frames
        Every stream name, topic and TF/CSV frame the recording has, for
        checking the configuration's names against all recordings.
    summary
        What was detected, for ``-v``.
    """

    rows: tuple[EpisodeRow, ...]
    error: str | None
    warnings: tuple[str, ...]
    messages: int
    hands: tuple[str, ...] = ()
    objects: tuple[str, ...] = ()
    names: tuple[str, ...] = ()
    topics: tuple[str, ...] = ()
    frames: tuple[str, ...] = ()
    summary: str = ""


@dataclass(frozen=True)
class IngestResult:
    """Outcome of :func:`ingest`.

    Attributes
    ----------
    rows
        The episodes table, in manifest order, objects sorted by name.
    failures
        ``(path, message)`` of every recording skipped (``keep_going``).
    recordings
        Number of recordings ingested.
    messages
        Number of messages (or CSV rows) read.
    hands, objects
        Stream names taken as hands and as objects in some recording.
    unmeasured
        The criteria no recording could observe (``in_hand`` without hand streams).
    """

    rows: tuple[EpisodeRow, ...]
    failures: tuple[tuple[str, str], ...]
    recordings: int
    messages: int
    hands: tuple[str, ...] = ()
    objects: tuple[str, ...] = ()
    unmeasured: tuple[str, ...] = ()

    @cached_property
    def episodes(self) -> EpisodeSet:
        """The episodes table as an :class:`~semkg.episodes.EpisodeSet` (what
        ``fit`` takes, and what :func:`~semkg.episodes.write_episodes_csv` writes)."""
        return episodes_from_rows(self.rows, unmeasured=self.unmeasured)


def load_manifest(path: str | Path) -> list[Job]:
    """Read a manifest ``path,action[,participant,scene]``.

    Raises
    ------
    IngestError
        For a missing file, a missing or unknown column, or an empty path or
        action (naming file and line).
    """
    path = Path(path)
    try:
        # utf-8-sig: spreadsheet programs start their CSV with a byte-order mark.
        with path.open(newline="", encoding="utf-8-sig") as handle:
            table = list(csv.reader(handle))
    except FileNotFoundError as err:
        raise IngestError(f"{path}: manifest not found") from err
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise IngestError(f"{path}: cannot read manifest: {err}") from err
    if not table:
        raise IngestError(f"{path}: empty manifest")
    header = [h.strip() for h in table[0]]
    for column in header:
        if column not in _MANIFEST_REQUIRED + _MANIFEST_OPTIONAL:
            raise IngestError(
                f"{path}: line 1: unknown column {column!r}; "
                "expected path,action[,participant,scene]"
            )
    for column in _MANIFEST_REQUIRED:
        if column not in header:
            raise IngestError(f"{path}: line 1: missing column {column!r}")
    jobs = []
    for number, row in enumerate(table[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise IngestError(
                f"{path}: line {number}: expected {len(header)} fields, got {len(row)}"
            )
        cells = dict(zip(header, (c.strip() for c in row), strict=False))
        for column in _MANIFEST_REQUIRED:
            if not cells[column]:
                raise IngestError(f"{path}: line {number}: empty {column}")
        jobs.append(
            Job(
                path=path.parent / cells["path"],
                action=cells["action"],
                participant=cells.get("participant", ""),
                scene=cells.get("scene", ""),
                source=f"{path}: line {number}",
            )
        )
    return jobs


def discover_recordings(folder: str | Path, config: IngestConfig | None = None) -> list[Job]:
    """List the recordings of *folder* by the file-name pattern (see module doc).

    CSV files whose name does not follow the pattern (such as a
    ``ground_truth.csv``) are not recordings and are skipped.

    Raises
    ------
    IngestError
        If a bag's name does not follow the pattern or names an action that
        is not in ``config.actions``, or the folder holds no recording.
    """
    folder = Path(folder)
    config = config or IngestConfig()
    by_name = {a.replace(" ", "_"): a for a in config.actions}
    jobs = []
    for child in sorted(folder.iterdir()):
        if not is_recording(child):
            continue
        stem = child.name if child.is_dir() else child.stem
        parts = stem.split("_", 2)
        if len(parts) < 3 or not all(parts):
            if child.suffix == ".csv":
                continue
            raise IngestError(
                f"{child}: file name does not follow "
                "<participant>_<scene>_<action_with_underscores>"
            )
        action = by_name.get(parts[2])
        if action is None:
            if child.suffix == ".csv":
                continue
            raise IngestError(
                f"{child}: unknown action {parts[2]!r} in file name; known: {', '.join(by_name)}"
            )
        jobs.append(Job(child, action, parts[0], parts[1], source=str(child)))
    if not jobs:
        raise IngestError(f"{folder}: no recording found")
    return jobs


def _jobs(source: Path, config: IngestConfig) -> list[Job]:
    if source.is_dir() and not (source / "metadata.yaml").exists():
        manifest = source / "manifest.csv"
        return load_manifest(manifest) if manifest.exists() else discover_recordings(source, config)
    if source.suffix == ".csv" and source.exists():
        return load_manifest(source)
    raise IngestError(f"{source}: not a manifest (.csv) or a folder of recordings")


def _suggest(name: str, present: Sequence[str]) -> str:
    close = nearest(name, present)
    if close:
        return f"did you mean {', '.join(close)}?"
    return f"present: {', '.join(present) or 'none'}"


def _check_hands(job: Job, recording: Recording, config: IngestConfig) -> None:
    if not config.measure_hands or recording.hands:
        return
    present = sorted(set(recording.names) | set(recording.frames))
    if config.hands:
        wanted = "; ".join(f"{h!r}: {_suggest(h, present)}" for h in config.hands)
        raise IngestError(f"{job.path}: no configured hand in this recording ({wanted})")
    raise IngestError(
        f"{job.path}: no hand stream (no frame or topic name says hand or wrist; present: "
        f"{', '.join(present) or 'none'}); name the hands in the configuration "
        "(hands = [...]) or pass --no-hands"
    )


def _check_max_gap(job: Job, recording: Recording, config: IngestConfig) -> None:
    """Refuse a ``max_gap`` that would cut a stream between every two samples."""
    max_gap = config.detection.max_gap
    for name, stream in sorted({**recording.objects, **recording.hands}.items()):
        if len(stream) < 2:
            continue
        interval = float(np.median(np.diff(stream.t)))
        if max_gap < interval:
            raise IngestError(
                f"{job.path}: [detection] max_gap {max_gap:g} s is below the median sample "
                f"interval {interval:.4g} s of {name}; set it to at least {interval:.4g} s"
            )


def _summary(job: Job, recording: Recording, reports: dict[str, ObjectReport]) -> str:
    hands = ", ".join(sorted(recording.hands)) or "none"
    objects = ", ".join(sorted(reports)) or "none"
    ignored = sorted(set(recording.names) - set(recording.hands) - set(reports))
    left_out = f"; not read: {', '.join(ignored)}" if ignored else ""
    lines = [f"{job.path.name}: hands {hands}; objects {objects}{left_out}"]
    for name, report in sorted(reports.items()):
        f = report.flags
        said = [flag for flag, on in (("in_hand", f.in_hand), ("moved", f.moved),
                                      ("state_changed", f.state_changed)) if on]  # fmt: skip
        zero = recording_start(recording)
        held = ", ".join(
            f"{h.how} by {h.hand} {h.start - zero:.2f}-{h.stop - zero:.2f} s" for h in report.held
        )
        extra = [held] if held else []
        if report.carried_on:
            extra.append(f"carried on {', '.join(report.carried_on)}")
        if report.gaps_bridged:
            extra.append(f"{report.gaps_bridged} gaps bridged")
        if said or extra:
            lines.append(f"  {name}: {' '.join(said) or 'not involved'}"
                         + (f" ({'; '.join(extra)})" if extra else ""))  # fmt: skip
    return "\n".join(lines)


def recording_start(recording: Recording) -> float:
    """Earliest time of any pose stream (0 if none): summaries count seconds from it."""
    starts = [float(s.t[0]) for s in (*recording.objects.values(), *recording.hands.values())
              if len(s)]  # fmt: skip
    return min(starts) if starts else 0.0


def process_recording(job: Job, config: IngestConfig) -> MapResult:
    """The map step: read one recording and detect its flags (never raises IngestError)."""
    try:
        recording = read_recording(job.path, config)
        _check_hands(job, recording, config)
        _check_max_gap(job, recording, config)
    except IngestError as err:
        return MapResult((), str(err), (), 0)
    # Whatever numpy meets in a stream is handled above; none of its warnings is the user's.
    with np.errstate(all="ignore"):
        reports = dict(detect_report(recording, config.detection))
    warnings = list(recording.warnings)
    missing = [name for name in config.objects if name not in reports]
    if missing:
        warnings.append(f"{job.path}: configured objects missing: {', '.join(missing)}")
    lost = [h for h in config.hands if h not in recording.hands]
    if config.measure_hands and lost:
        warnings.append(f"{job.path}: configured hands missing: {', '.join(lost)}")
    rows = tuple(
        EpisodeRow(
            job.episode,
            job.action,
            name,
            r.flags.in_hand,
            r.flags.moved,
            r.flags.state_changed,
            job.participant,
            job.scene,
        )
        for name, r in sorted(reports.items())
        if not config.objects or name in config.objects
    )
    return MapResult(
        rows, None, tuple(warnings), recording.messages,
        hands=tuple(sorted(recording.hands)), objects=tuple(sorted(reports)),
        names=recording.names, topics=recording.topics, frames=recording.frames,
        summary=_summary(job, recording, reports),
    )  # fmt: skip


def _report(result: MapResult) -> None:
    """Log one finished recording: its warnings, and with ``-v`` what was detected."""
    for warning in result.warnings:
        logger.warning("%s", warning)
    if result.summary:
        logger.info("%s", result.summary)


def check_names(config: IngestConfig, results: Iterable[MapResult]) -> None:
    """Refuse a configured name that no ingested recording has.

    Raises
    ------
    IngestError
        Naming the configuration, the name and the nearest names present.
    """
    names: set[str] = set()
    topics: set[str] = set()
    frames: set[str] = set()
    for result in results:
        names.update(result.names)
        topics.update(result.topics)
        frames.update(result.frames)
    checks: list[tuple[str, str, set[str]]] = []
    if config.measure_hands:
        checks += [("hand", h, names) for h in config.hands]
    checks += [("object", o, names) for o in config.objects]
    checks += [(f"[topics] {k} =", v, topics) for k, v in config.topics.items()]
    checks += [(f"[frames] {k} =", v.lstrip("/"), frames) for k, v in config.frames.items()]
    checks += [(f"[states] {k} =", v, topics) for k, v in config.states.items()]
    if tuple(config.tf_topics) != ("/tf",):
        checks += [("tf_topics", v, topics) for v in config.tf_topics]
    for what, name, present in checks:
        if name not in present:
            raise IngestError(
                f"{config.source}: {what} {name!r} is in no recording; "
                f"{_suggest(name, sorted(present))}"
            )


def _run_local(
    jobs: Sequence[Job], config: IngestConfig, workers: int, progress: Progress | None
) -> list[MapResult]:
    results: list[MapResult | None] = [None] * len(jobs)
    if workers <= 1:
        for done, job in enumerate(jobs, start=1):
            results[done - 1] = result = process_recording(job, config)
            _report(result)
            if progress is not None:
                progress(done, len(jobs))
    else:
        # spawn, not fork: forking a process that runs threads (rich's
        # progress refresh, dask) can deadlock the children.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(process_recording, job, config): i for i, job in enumerate(jobs)}
            for done, future in enumerate(as_completed(futures), start=1):
                results[futures[future]] = result = future.result()
                _report(result)
                if progress is not None:
                    progress(done, len(jobs))
    return [r for r in results if r is not None]


def _run_dask(
    jobs: Sequence[Job], config: IngestConfig, scheduler: str, progress: Progress | None
) -> list[MapResult]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as err:
        raise_missing(err, "ingest --scheduler", "dask")
    try:
        client = Client(scheduler, timeout=_CONNECT_TIMEOUT)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as err:
        raise IngestError(f"{scheduler}: cannot connect to the dask scheduler: {err}") from err
    with client:
        futures = client.map(process_recording, list(jobs), config=config, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[MapResult | None] = [None] * len(jobs)
        finished = dask_completed(futures)  # type: ignore[no-untyped-call]
        for done, future in enumerate(finished, start=1):
            results[index[future.key]] = result = future.result()
            _report(result)
            if progress is not None:
                progress(done, len(jobs))
    return [r for r in results if r is not None]


def ingest(
    source: str | Path | Iterable[Job],
    *,
    config: IngestConfig | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    keep_going: bool = False,
    progress: Progress | None = None,
) -> IngestResult:
    """Detect the involvement flags of every recording of a study.

    Parameters
    ----------
    source
        A manifest CSV, a folder (with a ``manifest.csv``, or named by the
        file-name pattern), or :class:`Job` objects.
    config
        Topics, frames and detection thresholds (default: the defaults).
    workers
        Local worker processes (1: in this process).
    scheduler
        Address of a ``dask.distributed`` scheduler (``tcp://HOST:PORT``);
        overrides *workers*.
    keep_going
        Skip a recording that cannot be read, with a warning naming it,
        instead of failing.
    progress
        Called as ``progress(done, total)`` as recordings finish.

    Raises
    ------
    IngestError
        For a bad manifest or folder, a missing recording, or (without
        *keep_going*) the first recording that cannot be ingested.
    """
    config = config or IngestConfig()
    if workers < 1:
        raise IngestError(f"workers must be at least 1, got {workers}")
    jobs = _jobs(Path(source), config) if isinstance(source, (str, Path)) else list(source)
    names: dict[str, str] = {}
    usable: list[Job] = []
    failures: list[tuple[str, str]] = []
    for job in jobs:
        if job.episode in names:
            raise IngestError(
                f"{job.source}: episode {job.episode!r} listed twice ({names[job.episode]})"
            )
        names[job.episode] = job.source
        if not job.path.exists():
            message = f"{job.source}: recording {job.path} not found"
            if not keep_going:
                raise IngestError(message)
            logger.warning("skipped: %s", message)
            failures.append((str(job.path), message))
            continue
        usable.append(job)
    if scheduler is not None:
        mapped = _run_dask(usable, config, scheduler, progress)
    else:
        mapped = _run_local(usable, config, workers, progress)
    rows: list[EpisodeRow] = []
    messages = 0
    done: list[MapResult] = []
    for job, result in zip(usable, mapped, strict=False):
        if result.error is not None:
            if not keep_going:
                raise IngestError(result.error)
            logger.warning("skipped: %s", result.error)
            failures.append((str(job.path), result.error))
            continue
        rows.extend(result.rows)
        messages += result.messages
        done.append(result)
    check_names(config, done)
    if not config.measure_hands and done:
        logger.warning("in_hand not measured (no hand streams): written as 0 for every object")
    hands = tuple(sorted({h for r in done for h in r.hands}))
    objects = tuple(sorted({o for r in done for o in r.objects}))
    unmeasured = () if config.measure_hands else (Criterion.IN_HAND.value,)
    return IngestResult(
        tuple(rows), tuple(failures), len(done), messages, hands, objects, unmeasured
    )


def episodes_from_rows(rows: Sequence[EpisodeRow], *, unmeasured: Sequence[str] = ()) -> EpisodeSet:
    """The episodes of ingested rows: episodes in row order, objects sorted by
    name, every object of an episode's rows present in it (the others absent).

    Raises
    ------
    IngestError
        For an episode whose rows disagree on its action, participant or scene.
    """
    episode_ids = tuple(dict.fromkeys(r.episode for r in rows))
    actions = tuple(dict.fromkeys(r.action for r in rows))
    objects = tuple(sorted({r.object for r in rows}))
    e_index = {e: i for i, e in enumerate(episode_ids)}
    a_index = {a: i for i, a in enumerate(actions)}
    o_index = {o: j for j, o in enumerate(objects)}
    labels: list[tuple[str, str, str] | None] = [None] * len(episode_ids)
    present = np.zeros((len(episode_ids), len(objects)), bool)
    flags = np.zeros((len(episode_ids), len(objects), len(CRITERIA)), bool)
    for row in rows:
        e, j = e_index[row.episode], o_index[row.object]
        label = (row.action, row.participant, row.scene)
        if labels[e] not in (None, label):
            raise IngestError(f"episode {row.episode!r}: rows disagree on {labels[e]} and {label}")
        labels[e] = label
        present[e, j] = True
        flags[e, j] = (row.in_hand, row.moved, row.state_changed)
    known = [label for label in labels if label is not None]
    return EpisodeSet(
        episode_ids=episode_ids,
        actions=actions,
        objects=objects,
        action_index=np.array([a_index[a] for a, _, _ in known], np.intp),
        participants=tuple(p for _, p, _ in known),
        scenes=tuple(s for _, _, s in known),
        present=present,
        flags=flags,
        unmeasured=tuple(unmeasured),
    )


def write_episodes(
    path: str | Path, rows: Iterable[EpisodeRow], *, unmeasured: Sequence[str] = ()
) -> Path:
    """Write the episodes table atomically, with the one episodes writer
    (:func:`semkg.episodes.write_episodes_csv`).

    *unmeasured* names the criteria the recordings could not observe (``in_hand``
    under ``--no-hands``): every row then says so in an ``unmeasured`` column,
    which ``build`` carries into the KB.
    """
    return write_episodes_csv(episodes_from_rows(tuple(rows), unmeasured=unmeasured), path)
