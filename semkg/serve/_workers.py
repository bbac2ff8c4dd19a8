"""SPARQL queries in worker processes that can be stopped.

Oxigraph evaluates a query in native code with no cancellation hook, so a
runaway query in a thread could neither be interrupted nor be prevented from
holding a core forever. Each query therefore runs in a separate *process*
that holds the store open read-only; when a query overruns its time limit
the process is killed (SIGKILL) and a fresh one is started in the
background. Killing costs nothing but the worker start-up (the store is on
disk, so opening it is instant): no query can hang the server.

Workers know semkg's SPARQL extension functions (``semkg:betaSF`` and
friends, :mod:`semkg.sparql.functions`), so the shipped queries run here.

Results are serialised inside the worker through a writer that stops at a
byte limit, so an oversized answer is cut off while it is being produced
rather than after it filled the memory.

The query text is judged inside the worker too (:func:`semkg.sparql.guard.
guard_query`), under the same time limit as its evaluation, and the worker
runs the guard's canonical text, never the text it received: what was judged
is what runs. Oxigraph parses and evaluates by recursion, so the worker
answers on a thread with a large stack; the guard's limits on nesting and
operators keep every accepted query well inside it.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import IO, Any, cast

__all__ = [
    "Answer",
    "CachedGuard",
    "NotAcceptable",
    "PoolBusy",
    "QueryFailed",
    "QueryPool",
    "QuerySyntaxError",
    "QueryTimeout",
    "ResultTooLarge",
    "WorkerLost",
]

logger = logging.getLogger(__name__)

_CONTEXT = multiprocessing.get_context("spawn")
_STARTUP_TIMEOUT = 120.0
#: Stack of the thread that runs Oxigraph in a worker (reserved, not used,
#: until a query recurses that deep).
_ENGINE_STACK_BYTES = 256 * 1024 * 1024
#: Guard verdicts each worker keeps, keyed on the query text.
GUARD_CACHE_BYTES = 8 * 1024 * 1024


class QueryTimeout(Exception):
    """The query ran longer than its limit (its worker was killed)."""


class PoolBusy(Exception):
    """No worker became free within the time limit."""


class ResultTooLarge(Exception):
    """The serialised result exceeded the byte limit."""


class QueryFailed(Exception):
    """Oxigraph refused or failed the query; the message says why."""


class WorkerLost(QueryFailed):
    """The worker process died while answering (not the query's fault)."""


class QuerySyntaxError(QueryFailed):
    """Oxigraph cannot parse the (guarded) query."""


class NotAcceptable(Exception):
    """The answer is of a kind (solutions or triples) no offered format suits."""

    def __init__(self, graph: bool) -> None:
        super().__init__("triples" if graph else "solutions")
        self.graph = graph


@dataclass(frozen=True)
class Answer:
    """A serialised answer and whether it is triples (CONSTRUCT/DESCRIBE)."""

    content: bytes
    graph: bool


class _LimitReached(Exception):
    pass


class _BoundedWriter:
    """A binary sink that refuses to grow past *limit* bytes."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.parts: list[bytes] = []
        self.size = 0
        self.overflow = False

    def write(self, data: bytes) -> int:
        self.size += len(data)
        if self.size > self.limit:
            self.overflow = True
            raise _LimitReached
        self.parts.append(bytes(data))
        return len(data)

    def flush(self) -> None:
        """Nothing to flush: the parts are joined by the caller."""


def _answer(
    store: Any,
    query: str,
    formats: tuple[str | None, str | None],
    limit: int,
    prefixes: dict[str, str],
    functions: dict[Any, Any],
    guard: Callable[[str], Any],
    dataset: tuple[tuple[str, ...], tuple[str, ...]] | None = None,
    base_iri: str | None = None,
) -> tuple[Any, ...]:
    """One reply: ``("ok", bytes, graph)`` or a failure tuple for the parent.

    *dataset* is ``(default graphs, named graphs)`` named by the request
    (replacing the query's ``FROM``); *base_iri* resolves relative IRIs.
    """
    import pyoxigraph

    from semkg.sparql.guard import QueryRefused

    try:
        guarded = guard(query)
    except QueryRefused as refusal:
        return ("refused", refusal.status, refusal.message)
    graphs: dict[str, Any] = {}
    if dataset is not None:
        graphs["default_graph"] = [pyoxigraph.NamedNode(iri) for iri in dataset[0]]
        graphs["named_graphs"] = [pyoxigraph.NamedNode(iri) for iri in dataset[1]]
    try:
        result = store.query(guarded.text, custom_functions=functions, base_iri=base_iri, **graphs)
    except SyntaxError as err:
        return ("syntax", _first_line(err))
    except Exception as err:  # noqa: BLE001 - any evaluation error is the client's answer
        return ("error", _first_line(err))
    graph = isinstance(result, pyoxigraph.QueryTriples)
    oxigraph_format = formats[1] if graph else formats[0]
    if oxigraph_format is None:
        return ("not_acceptable", graph)
    writer = _BoundedWriter(limit)
    try:
        sink = cast("IO[bytes]", writer)
        if graph:
            fmt = getattr(pyoxigraph.RdfFormat, oxigraph_format)
            pyoxigraph.serialize(result, sink, fmt, prefixes=prefixes)
        else:
            result.serialize(sink, getattr(pyoxigraph.QueryResultsFormat, oxigraph_format))
    except Exception as err:  # noqa: BLE001 - evaluation runs while serialising
        if writer.overflow:
            return ("too_large", limit)
        return ("error", _first_line(err))
    return ("ok", b"".join(writer.parts), graph)


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class CachedGuard:
    """:func:`~semkg.sparql.guard.guard_query` behind a byte-bounded cache.

    Clients repeat the same queries; the verdicts (canonical texts) are kept
    up to :data:`GUARD_CACHE_BYTES`, however many distinct texts arrive.
    """

    def __init__(self, max_query_bytes: int, cache_bytes: int = GUARD_CACHE_BYTES) -> None:
        from semkg.sparql.cache import ByteBoundedCache

        self.max_query_bytes = max_query_bytes
        self.cache: ByteBoundedCache[Any] = ByteBoundedCache(cache_bytes)

    def __call__(self, text: str) -> Any:
        from semkg.sparql.guard import guard_query

        verdict = self.cache.get(text)
        if verdict is None:
            verdict = guard_query(text, max_bytes=self.max_query_bytes)
            self.cache.put(text, verdict)
        return verdict


def _serve(conn: Connection, store_dir: str, prefixes: dict[str, str], max_query: int) -> None:
    """Worker process body: answer on a thread whose stack deep queries fit in."""
    threading.stack_size(_ENGINE_STACK_BYTES)
    engine = threading.Thread(
        target=_serve_loop, args=(conn, store_dir, prefixes, max_query), name="semkg-engine"
    )
    engine.start()
    # The Beta extension functions need SciPy: import it now, while the
    # worker waits for its first query, not inside that query's time limit.
    with contextlib.suppress(ImportError):
        import scipy.special  # noqa: F401
    engine.join()


def _serve_loop(conn: Connection, store_dir: str, prefixes: dict[str, str], max_query: int) -> None:
    """Open the store, answer queries until EOF."""
    import pyoxigraph

    from semkg.sparql.functions import oxigraph_functions

    functions = oxigraph_functions()
    guard = CachedGuard(max_query)
    try:
        store = pyoxigraph.Store.read_only(store_dir)
    except OSError as err:
        conn.send(("failed", str(err)))
        return
    conn.send(("ready", None))
    while True:
        try:
            query, formats, limit, dataset, base_iri = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(
            _answer(store, query, formats, limit, prefixes, functions, guard, dataset, base_iri)
        )


@dataclass(eq=False)
class _Worker:
    process: BaseProcess
    conn: Connection

    def kill(self) -> None:
        self.process.kill()
        self.process.join(timeout=5)
        self.conn.close()


@dataclass(eq=False)
class QueryPool:
    """A fixed number of query worker processes on one store directory.

    Parameters
    ----------
    store_dir
        An Oxigraph store directory (opened read-only by every worker).
    workers
        Number of worker processes (queries answered in parallel).
    max_result_bytes
        Largest serialised result a query may return.
    prefixes
        Prefixes of Turtle (and other) serialisations of CONSTRUCT results.
    max_query_bytes
        Longest query text the workers' guard accepts.
    """

    store_dir: Path
    workers: int = 2
    max_result_bytes: int = 32 * 1024 * 1024
    prefixes: dict[str, str] = field(default_factory=dict)
    max_query_bytes: int = 256 * 1024
    _idle: queue.Queue[_Worker] = field(default_factory=queue.Queue, init=False)
    _all: set[_Worker] = field(default_factory=set, init=False)
    _ready: set[_Worker] = field(default_factory=set, init=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False)
    _closed: bool = field(default=False, init=False)

    def start(self) -> QueryPool:
        """Start every worker and wait until each has opened the store."""
        started = [self._spawn() for _ in range(self.workers)]
        for worker in started:
            self._await_ready(worker)
            self._idle.put(worker)
        return self

    def _spawn(self) -> _Worker:
        parent, child = _CONTEXT.Pipe()
        process = _CONTEXT.Process(
            target=_serve,
            args=(child, str(self.store_dir), dict(self.prefixes), self.max_query_bytes),
            daemon=True,
            name="semkg-sparql",
        )
        process.start()
        child.close()
        worker = _Worker(process, parent)
        with self._lock:
            self._all.add(worker)
        return worker

    def _await_ready(self, worker: _Worker) -> None:
        if not worker.conn.poll(_STARTUP_TIMEOUT):
            self._discard(worker)
            raise QueryFailed("a SPARQL worker did not start in time")
        status, detail = worker.conn.recv()
        if status != "ready":
            self._discard(worker)
            raise QueryFailed(f"a SPARQL worker cannot open the store: {detail}")
        with self._lock:
            self._ready.add(worker)

    @property
    def ready(self) -> int:
        """Workers started and able to answer (fewer while one is replaced)."""
        with self._lock:
            return len(self._ready)

    def _discard(self, worker: _Worker) -> None:
        with self._lock:
            self._all.discard(worker)
            self._ready.discard(worker)
        worker.kill()

    def _replace(self) -> None:
        """Start a worker in place of a killed one (in a background thread)."""

        def run() -> None:
            if self._closed:
                return
            try:
                worker = self._spawn()
                self._await_ready(worker)
            except (QueryFailed, OSError) as err:
                logger.error("cannot replace a SPARQL worker: %s", err)
                return
            if self._closed:
                self._discard(worker)
            else:
                self._idle.put(worker)

        threading.Thread(target=run, name="semkg-sparql-respawn", daemon=True).start()

    def run(
        self,
        query: str,
        formats: tuple[str | None, str | None],
        *,
        timeout: float,
        dataset: tuple[tuple[str, ...], tuple[str, ...]] | None = None,
        base_iri: str | None = None,
    ) -> Answer:
        """Judge and answer *query* within *timeout* seconds.

        Parameters
        ----------
        query
            The query text as the client sent it (the worker guards it).
        formats
            Names of the ``pyoxigraph.QueryResultsFormat`` for solutions and
            of the ``pyoxigraph.RdfFormat`` for triples; None where the
            client accepts no such format.
        timeout
            Seconds for judging, evaluating and serialising together.
        dataset
            ``(default graphs, named graphs)`` IRIs replacing the query's
            dataset (None: the query's ``FROM`` or the store's graphs).
        base_iri
            Base IRI of the query's relative IRIs.

        Raises
        ------
        QueryRefused
            The guard refused the query (its status says why).
        PoolBusy
            No worker was free within *timeout*.
        QueryTimeout
            The query did not finish within *timeout* (its worker is killed
            and replaced).
        NotAcceptable
            The answer's kind has no format in *formats*.
        ResultTooLarge
            The result exceeded ``max_result_bytes``.
        QuerySyntaxError, QueryFailed
            Oxigraph cannot parse the query or failed evaluating it.
        """
        from semkg.sparql.guard import QueryRefused

        try:
            worker = self._idle.get(timeout=timeout)
        except queue.Empty:
            raise PoolBusy(f"no SPARQL worker became free within {timeout:g} s") from None
        try:
            worker.conn.send((query, formats, self.max_result_bytes, dataset, base_iri))
            finished = worker.conn.poll(timeout)
            reply = worker.conn.recv() if finished else None
        except (EOFError, OSError) as err:
            self._discard(worker)
            self._replace()
            raise WorkerLost("the SPARQL worker died while answering") from err
        if reply is None:
            self._discard(worker)
            self._replace()
            raise QueryTimeout(f"the query ran longer than the time limit of {timeout:g} s")
        self._idle.put(worker)
        status = reply[0]
        if status == "ok":
            return Answer(bytes(reply[1]), bool(reply[2]))
        if status == "refused":
            raise QueryRefused(int(reply[1]), str(reply[2]))
        if status == "not_acceptable":
            raise NotAcceptable(bool(reply[1]))
        if status == "too_large":
            raise ResultTooLarge(
                f"the result is larger than the limit of {reply[1]} bytes; add a LIMIT"
            )
        if status == "syntax":
            raise QuerySyntaxError(str(reply[1]))
        raise QueryFailed(str(reply[1]))

    def close(self) -> None:
        """Stop every worker (queries still running are cut off)."""
        self._closed = True
        with self._lock:
            workers = list(self._all)
            self._all.clear()
            self._ready.clear()
        for worker in workers:
            worker.kill()
