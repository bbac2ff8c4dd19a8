"""The Starlette application: SPARQL 1.1 Protocol and the JSON questions.

A KB is served with both; any other RDF dataset (``any_rdf``) with SPARQL
only, the JSON routes then answering 404 with the reason.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import gc
import json
import logging
import os
import re
import threading
import weakref
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pyoxigraph

from semkg._extras import raise_missing

try:
    import anyio.to_thread
    from starlette.applications import Starlette
    from starlette.exceptions import HTTPException
    from starlette.middleware import Middleware
    from starlette.middleware.cors import CORSMiddleware
    from starlette.requests import Request
    from starlette.responses import JSONResponse, Response
    from starlette.routing import Route
except ImportError as err:  # anyio comes with starlette
    raise_missing(err, "semkg.serve", "serve")

from semkg.errors import ParameterError, SemkgError, UnknownNameError
from semkg.graph import relation
from semkg.involvement_types import parse_observed
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE
from semkg.rdf import PREFIXES
from semkg.serve._load import Snapshot, file_stamp, load_dataset, load_snapshot
from semkg.serve._openapi import MAX_PAGE, openapi_document
from semkg.serve._protocol import (
    QueryForm,
    QueryRequest,
    Refusal,
    negotiate,
    negotiate_kinds,
    read_request,
)
from semkg.serve._store_cache import StoreCache, default_cache_dir
from semkg.serve._workers import (
    Answer,
    NotAcceptable,
    PoolBusy,
    QueryFailed,
    QueryPool,
    QuerySyntaxError,
    QueryTimeout,
    ResultTooLarge,
    WorkerLost,
)
from semkg.sparql.cache import ByteBoundedCache
from semkg.sparql.guard import DEFAULT_MAX_QUERY_BYTES, QueryRefused

__all__ = ["create_app"]

logger = logging.getLogger(__name__)

GENERATION_HEADER = "X-Semkg-Generation"
#: Bytes of serialised answers kept per loaded KB (SPARQL results, JSON bodies).
DEFAULT_ANSWER_CACHE_BYTES = 64 * 1024 * 1024
#: Built-ins whose value differs from one evaluation to the next: an answer
#: that calls one is never kept (matched loosely: a false match only costs a
#: recomputation).
_VOLATILE = re.compile(r"\b(NOW|RAND|UUID|STRUUID|BNODE)\s*\(", re.IGNORECASE)

_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no", ""}


@dataclass(eq=False)
class _Generation:
    """One loaded KB with its SPARQL workers; retired after a reload once idle."""

    number: int
    snapshot: Snapshot
    pool: QueryPool
    loaded_at: str
    users: int = 0
    retired: bool = False
    #: Answers of this KB by request; a reload starts a new, empty cache, so
    #: an answer never outlives the KB it was computed from.
    answers: ByteBoundedCache[Any] | None = None

    def dispose(self) -> None:
        self.pool.close()
        self.snapshot.discard()


@dataclass(eq=False)
class _State:
    """The served KB: one reference, swapped whole on reload."""

    path: Path
    workers: int
    max_result_bytes: int
    max_query_bytes: int = DEFAULT_MAX_QUERY_BYTES
    current: _Generation | None = None
    failed_stamp: tuple[int, int] | None = None
    trust: bool = False
    any_rdf: bool = False
    answer_cache_bytes: int = DEFAULT_ANSWER_CACHE_BYTES
    store_cache: StoreCache | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _count: int = 0
    #: Generations swapped out and not freed yet (see _settle_heap).
    _retired: list[weakref.ref[_Generation]] = field(default_factory=list)
    _settling: threading.Lock = field(default_factory=threading.Lock)

    def load(self) -> Snapshot:
        """Read the served file (blocking): a KB, or any RDF with ``any_rdf``."""
        if self.any_rdf:
            return load_dataset(self.path)
        return load_snapshot(self.path, trust=self.trust, cache=self.store_cache)

    def open(self, snapshot: Snapshot) -> _Generation:
        """Start workers on *snapshot* (blocking)."""
        pool = QueryPool(
            snapshot.store_dir,
            workers=self.workers,
            max_result_bytes=self.max_result_bytes,
            prefixes={**PREFIXES, "kb": DEFAULT_KB_BASE},
            max_query_bytes=self.max_query_bytes,
        )
        try:
            pool.start()
        except BaseException:
            pool.close()
            raise
        self._count += 1
        stamp = datetime.now(timezone.utc).replace(microsecond=0).isoformat()
        answers = (
            ByteBoundedCache[Any](self.answer_cache_bytes) if self.answer_cache_bytes else None
        )
        return _Generation(self._count, snapshot, pool, stamp, answers=answers)

    def swap(self, new: _Generation | None) -> None:
        """Make *new* current in one assignment; retire the old generation."""
        with self._lock:
            old, self.current = self.current, new
            if old is None:
                idle = False
            else:
                old.retired = True
                idle = old.users == 0
                self._retired.append(weakref.ref(old))
        if idle:
            assert old is not None
            old.dispose()
        del old  # this frame must not keep the old KB from being freed
        self._settle_heap()

    @contextlib.contextmanager
    def using(self) -> Any:
        """The current generation, kept alive until the block ends."""
        if self._retired:
            self._settle_heap()
        with self._lock:
            generation = self.current
            if generation is None:
                raise Refusal(503, "the knowledge base is not loaded yet")
            generation.users += 1
        try:
            yield generation
        finally:
            with self._lock:
                generation.users -= 1
                done = generation.retired and generation.users == 0
            if done:
                generation.dispose()

    def _settle_heap(self) -> None:
        """While a KB is served, keep it out of the garbage collector's passes.

        A computed answer makes thousands of short-lived dicts and lists, so
        the collector runs often, and now and then it scans every object the
        process holds (the KB, Starlette, the store): that took tens of
        milliseconds, the slowest answers. What a load made is frozen
        (:func:`gc.freeze`: never scanned again, nor collected). A retired KB
        refers to itself (its scorer's closure), so only the collector frees
        it: the heap is frozen again only once no request holds the retired
        generation any more, after a collection has freed it; nothing is
        frozen while nothing is served.
        """
        if not self._settling.acquire(blocking=False):
            return  # another thread is at it
        try:
            if self.current is None:
                gc.unfreeze()
                return
            self._retired = [ref for ref in self._retired if ref() is not None]
            if self._retired:
                return  # a request still holds a retired generation: next time
            gc.unfreeze()
            gc.collect()
            gc.freeze()
        finally:
            self._settling.release()


def json_bytes(answer: dict[str, Any]) -> bytes:
    """The compact UTF-8 JSON of an answer.

    orjson (the ``serve`` extra) encodes the answers of large KBs an order
    of magnitude faster than the standard library (0.4 ms instead of 7 ms
    for the objects of an action among 1,000); without it, :mod:`json`
    gives the same values (numbers may be spelled differently, ``1e-7`` for
    ``1e-07``). NumPy numbers are encoded as numbers. semkg's answers hold
    no NaN or infinity; orjson would write one as ``null``.
    """
    try:
        import orjson
    except ImportError:  # pragma: no cover - orjson comes with the serve extra
        return json.dumps(
            answer, ensure_ascii=False, allow_nan=False, separators=(",", ":"), default=_number
        ).encode("utf-8")
    return orjson.dumps(answer, option=orjson.OPT_SERIALIZE_NUMPY)


def _number(value: object) -> object:
    """A NumPy scalar as the Python number :mod:`json` can encode."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message, "status": status}, status_code=status)


def _names(request: Request, key: str) -> list[str]:
    raw = request.query_params.get(key)
    if raw is None:
        raise Refusal(400, f"missing query parameter {key!r}")
    names = [name.strip() for name in raw.split(",") if name.strip()]
    if not names:
        raise Refusal(400, f"query parameter {key!r} names no object")
    return names


def _flag(request: Request, key: str) -> bool:
    value = request.query_params.get(key, "").strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise Refusal(400, f"query parameter {key!r} must be true or false, found {value!r}")


def _answers(state: _State, ask: Callable[[Request, KnowledgeBase], dict[str, Any]]) -> Any:
    """A JSON endpoint running *ask* on the current KB (in the thread pool)."""

    def endpoint(request: Request) -> Response:
        # The same request on the same KB has the same answer: the encoded
        # body is kept, errors are not.
        try:
            with state.using() as generation:
                headers = {GENERATION_HEADER: str(generation.number)}
                kept = generation.answers
                key = f"{request.url.path}?{request.query_params}" if kept is not None else ""
                body = kept.get(key) if kept is not None else None
                if body is not None:
                    return Response(body, media_type="application/json", headers=headers)
                kb = generation.snapshot.kb
                if kb is None:
                    raise Refusal(
                        404,
                        f"{request.url.path} needs a semkg KB; this server serves an RDF "
                        "dataset for SPARQL only (--any-rdf)",
                    )
                body = json_bytes(ask(request, kb))
                response = Response(body, media_type="application/json", headers=headers)
                if kept is not None:
                    kept.put(key, body)
        except Refusal as refusal:
            return _error(refusal.status, refusal.message)
        except UnknownNameError as err:
            return _error(404, str(err))
        except SemkgError as err:
            return _error(400, str(err))
        return response

    return endpoint


def _count(request: Request, key: str, minimum: int) -> int | None:
    """The integer query parameter *key* (None when absent), at least *minimum*."""
    raw = request.query_params.get(key)
    if raw is None:
        return None
    text = raw.strip()
    # Digits only, and few enough of them that any page is a plain slice.
    if not text.isascii() or not text.isdigit() or len(text) > len(str(MAX_PAGE)):
        raise Refusal(400, f"query parameter {key!r} must be a whole number, found {raw!r}")
    value = int(text)
    if not minimum <= value <= MAX_PAGE:
        raise Refusal(
            400, f"query parameter {key!r} must be from {minimum} to {MAX_PAGE}, found {value}"
        )
    return value


def _objects(request: Request, kb: KnowledgeBase) -> dict[str, Any]:
    action = request.query_params.get("action", "").strip()
    if not action:
        raise Refusal(400, "missing query parameter 'action'")
    limit = _count(request, "limit", 1)
    offset = _count(request, "offset", 0)
    if limit is None and offset is None:
        return kb.objects_for(action).to_dict()
    # Either one asks for a page, which carries the totals: offset alone is
    # every object from there on.
    if limit is None:
        limit = max(len(kb.objects), 1)
    return kb.objects_for(action, limit=limit, offset=offset or 0).to_dict()


def _actions(request: Request, kb: KnowledgeBase) -> dict[str, Any]:
    # "knife:110" gives an involvement type, as on the command line.
    observed = parse_observed(_names(request, "objects"))
    limit = _count(request, "limit", 1)
    closed = _flag(request, "closed_world")
    return kb.actions_for(observed, closed_world=closed, limit=limit).to_dict()


def _relation(request: Request, kb: KnowledgeBase) -> dict[str, Any]:
    names = _names(request, "objects")
    if len(names) != 2:
        raise ParameterError(f"'objects' must name exactly two objects, found {len(names)}")
    return relation(kb, names[0], names[1]).to_dict()


def _check_length(text: str, limit: int) -> None:
    """413 for a query over *limit* bytes, before any worker sees it."""
    size = len(text) if text.isascii() else len(text.encode("utf-8", "surrogatepass"))
    if size > limit:
        raise Refusal(413, f"the query is {size} bytes long, more than the limit of {limit} bytes")


async def _body(request: Request, limit: int) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise Refusal(413, f"the request body is larger than the limit of {limit} bytes")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise Refusal(413, f"the request body is larger than the limit of {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def _query_request(request: Request, max_body: int) -> QueryRequest:
    """The query and dataset of a SPARQL 1.1 Protocol request; Refusal for updates."""
    body = await _body(request, max_body) if request.method == "POST" else b""
    return read_request(
        request.method,
        request.query_params.multi_items(),
        request.headers.get("content-type"),
        body,
    )


def _base_iri(request: Request) -> str | None:
    """The endpoint's own URL, the base of relative IRIs in a query.

    None (relative IRIs stay an error) when the Host header makes it no IRI.
    """
    url = str(request.url.replace(query="", fragment=""))
    try:
        pyoxigraph.NamedNode(url)
    except ValueError:
        return None
    return url


def _sparql(state: _State, *, timeout: float, max_body: int) -> Any:
    async def endpoint(request: Request) -> Response:
        # The query is judged and run inside a worker, under the time limit:
        # this process only reads the request and checks the length.
        try:
            asked = await _query_request(request, max_body)
            text = asked.text
            _check_length(text, state.max_query_bytes)
            dataset = (
                None
                if asked.dataset is None
                else (asked.dataset.default_graphs, asked.dataset.named_graphs)
            )
            solutions, triples = negotiate_kinds(request.headers.get("accept"))
            formats = (
                solutions.oxigraph if solutions else None,
                triples.oxigraph if triples else None,
            )
            base_iri = _base_iri(request)
            # Answers are kept per KB generation, keyed on everything a worker
            # is given; only answers a worker produced (so the guard accepted
            # that very text) are kept, refusals and errors never, and never
            # those of a query that calls NOW(), RAND(), UUID() or BNODE().
            key = repr((text, formats, dataset, base_iri))
            with state.using() as generation:
                cache = None if _VOLATILE.search(text) else generation.answers
                kept: Answer | None = cache.get(key) if cache is not None else None
                if kept is not None:
                    answer = kept
                else:
                    answer = await anyio.to_thread.run_sync(
                        functools.partial(
                            generation.pool.run,
                            text,
                            formats,
                            timeout=timeout,
                            dataset=dataset,
                            base_iri=base_iri,
                        )
                    )
                    if cache is not None:
                        cache.put(key, answer)
        except Refusal as refusal:
            return _error(refusal.status, refusal.message)
        except QueryRefused as refusal:
            return _error(refusal.status, refusal.message)
        except NotAcceptable as err:
            form = QueryForm.CONSTRUCT if err.graph else QueryForm.SELECT
            try:
                negotiate(form, request.headers.get("accept"))
            except Refusal as refusal:
                return _error(refusal.status, refusal.message)
            return _error(406, "no acceptable format for the answer")
        except (QueryTimeout, PoolBusy) as err:
            return _error(503, str(err))
        except ResultTooLarge as err:
            return _error(422, str(err))
        except WorkerLost as err:
            return _error(500, str(err))
        except QuerySyntaxError as err:
            return _error(400, f"cannot parse the SPARQL query: {err}")
        except QueryFailed as err:
            return _error(400, f"the query failed: {err}")
        media = triples if answer.graph else solutions
        if media is None:  # the worker answers not_acceptable first; this keeps types exact
            return _error(406, "no acceptable format for the answer")
        return Response(
            answer.content,
            media_type=media.media_type,
            headers={GENERATION_HEADER: str(generation.number)},
        )

    return endpoint


async def _watch(state: _State, interval: float) -> None:
    """Reload the KB file whenever its (mtime, size) changes."""
    while True:
        await asyncio.sleep(interval)
        try:
            stamp = file_stamp(state.path)
        except OSError:
            continue
        current = state.current
        if current is None or stamp in (current.snapshot.stamp, state.failed_stamp):
            continue
        try:
            snapshot = await anyio.to_thread.run_sync(state.load)
            generation = await anyio.to_thread.run_sync(state.open, snapshot)
        except (SemkgError, QueryFailed, OSError) as err:
            logger.warning("keeping the loaded KB; cannot reload %s: %s", state.path, err)
            state.failed_stamp = stamp
            continue
        state.swap(generation)
        logger.info("reloaded %s (generation %d)", state.path, generation.number)


def create_app(
    kb_path: str | os.PathLike[str],
    *,
    query_timeout: float = 10.0,
    max_result_bytes: int = 32 * 1024 * 1024,
    max_body: int = 1024 * 1024,
    max_query_bytes: int = DEFAULT_MAX_QUERY_BYTES,
    cors_origins: Sequence[str] = (),
    reload_kb: bool = False,
    reload_interval: float = 1.0,
    workers: int = 2,
    trust: bool = False,
    any_rdf: bool = False,
    answer_cache_bytes: int = DEFAULT_ANSWER_CACHE_BYTES,
    store_cache: bool | str | os.PathLike[str] = False,
) -> Starlette:
    """The semkg HTTP application (ASGI) serving the KB file at *kb_path*.

    The file is read (and refused with :class:`~semkg.errors.RDFFormatError`
    if it is not a semkg KB) when the app is created; the SPARQL worker
    processes start with the app's lifespan and stop with it.

    Parameters
    ----------
    kb_path
        A KB in any RDF serialisation :func:`semkg.write_kb` writes (any
        RDF file with *any_rdf*).
    query_timeout
        Seconds a SPARQL query may run (or wait for a worker) before the
        answer is 503; the worker running it is killed.
    max_result_bytes
        Largest serialised SPARQL result; larger ones are answered 422.
    max_body
        Largest request body in bytes; larger ones are answered 413.
    max_query_bytes
        Longest SPARQL query in UTF-8 bytes (however it arrives); longer
        ones are answered 413.
    cors_origins
        Origins allowed by CORS (``"*"`` for any); none by default.
    reload_kb
        Watch the file and swap in the new KB when it changes; a request
        sees the old KB or the new one, never a mix.
    reload_interval
        Seconds between two looks at the file.
    workers
        SPARQL worker processes (queries answered in parallel).
    trust
        Serve the KB (and every reload) without the consistency check of
        :func:`semkg.read_kb`.
    any_rdf
        Serve *kb_path* as an RDF dataset for SPARQL only: N-Quads, TriG
        (named graphs kept), N-Triples, Turtle, RDF/XML or JSON-LD, not read
        as a KB and not checked; ``/objects``, ``/actions`` and
        ``/relation`` answer 404.
    answer_cache_bytes
        Budget of the answers kept for repeated requests, per loaded KB (the
        serialised SPARQL results and JSON bodies; an answer larger than a
        quarter of it is not kept); 0 keeps none.
    store_cache
        Where loaded KBs are kept for the next start (their Oxigraph store
        and KB, under the SHA-256 of the file's bytes, see
        :mod:`semkg.serve._store_cache`): True for
        :func:`~semkg.serve._store_cache.default_cache_dir`, a directory, or
        False (the default here; ``semkg serve`` keeps them unless
        ``--no-store-cache``) to load every time, writing nothing outside a
        temporary directory. Datasets served with *any_rdf* are not kept.
    """
    for name, value in (("query_timeout", query_timeout), ("reload_interval", reload_interval)):
        if not value > 0:
            raise ParameterError(f"{name} must be positive, found {value!r}")
    for name, number in (
        ("max_result_bytes", max_result_bytes),
        ("max_body", max_body),
        ("max_query_bytes", max_query_bytes),
        ("workers", workers),
    ):
        if number < 1:
            raise ParameterError(f"{name} must be at least 1, found {number!r}")
    if answer_cache_bytes < 0:
        raise ParameterError(f"answer_cache_bytes must be 0 or more, found {answer_cache_bytes!r}")
    state = _State(
        Path(kb_path),
        workers=workers,
        max_result_bytes=max_result_bytes,
        max_query_bytes=max_query_bytes,
    )
    state.trust = trust
    state.any_rdf = any_rdf
    state.answer_cache_bytes = answer_cache_bytes
    if store_cache is not False and not any_rdf:
        root = default_cache_dir() if store_cache is True else Path(store_cache)
        state.store_cache = StoreCache(root)
    first = state.load()

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        state.swap(await anyio.to_thread.run_sync(state.open, first))
        watcher = asyncio.create_task(_watch(state, reload_interval)) if reload_kb else None
        try:
            yield
        finally:
            if watcher is not None:
                watcher.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await watcher
            state.swap(None)

    def health(request: Request) -> Response:
        try:
            with state.using() as generation:
                kb = generation.snapshot.kb
                payload: dict[str, Any] = {"status": "ok"}
                if kb is None:
                    payload["dataset"] = str(state.path)
                    payload["named_graphs"] = generation.snapshot.named_graphs
                else:
                    payload["kb"] = str(state.path)
                    payload["store_reused"] = generation.snapshot.reused
                    payload["actions"] = len(kb.actions)
                    payload["objects"] = len(kb.objects)
                payload.update(
                    triples=generation.snapshot.triples,
                    sparql_workers=generation.pool.ready,
                    generation=generation.number,
                    loaded_at=generation.loaded_at,
                )
                cache = generation.answers
                payload["answer_cache"] = {
                    "entries": len(cache) if cache is not None else 0,
                    "bytes": cache.nbytes if cache is not None else 0,
                    "limit": cache.max_bytes if cache is not None else 0,
                }
        except Refusal as refusal:
            return _error(refusal.status, refusal.message)
        return JSONResponse(payload, headers={GENERATION_HEADER: str(generation.number)})

    document = openapi_document()

    def openapi(request: Request) -> Response:
        return JSONResponse(document)

    async def http_error(request: Request, exc: Exception) -> Response:
        status = exc.status_code if isinstance(exc, HTTPException) else 500
        detail = exc.detail if isinstance(exc, HTTPException) else "internal error"
        return _error(status, str(detail))

    sparql = _sparql(state, timeout=query_timeout, max_body=max_body)
    routes = [
        Route("/sparql", sparql, methods=["GET", "POST"]),
        Route("/objects", _answers(state, _objects), methods=["GET"]),
        Route("/actions", _answers(state, _actions), methods=["GET"]),
        Route("/relation", _answers(state, _relation), methods=["GET"]),
        Route("/health", health, methods=["GET"]),
        Route("/openapi.json", openapi, methods=["GET"]),
    ]
    middleware = []
    if cors_origins:
        middleware.append(
            Middleware(
                CORSMiddleware,
                allow_origins=list(cors_origins),
                allow_methods=["GET", "POST"],
                allow_headers=["Accept", "Content-Type"],
                expose_headers=[GENERATION_HEADER],
            )
        )
    return Starlette(
        routes=routes,
        middleware=middleware,
        lifespan=lifespan,
        exception_handlers={HTTPException: http_error},
    )
