"""semkg over HTTP: a read-only SPARQL 1.1 endpoint and the three questions as JSON.

:func:`create_app` builds the ASGI application; :func:`serve` runs it with
uvicorn (what ``semkg serve`` does). Routes:

``/sparql``
    SPARQL 1.1 Protocol (GET or HEAD ``?query=``, POST form, POST
    ``application/sparql-query``; ``default-graph-uri`` and
    ``named-graph-uri`` choose among the graphs held, never fetched),
    answered by Oxigraph in worker processes with a time limit; results by
    ``Accept``. SPARQL Update, ``LOAD`` and ``SERVICE`` are refused (403).
``/objects?action=``, ``/actions?objects=a,b[&closed_world=true]``, ``/relation?objects=a,b``
    the same JSON as ``semkg query ... --format json``.
``/health``, ``/openapi.json``
    liveness and the OpenAPI 3.1 description.

``create_app(path, any_rdf=True)`` serves any RDF file (N-Quads and TriG
with their named graphs) for SPARQL only, without reading it as a KB.

Examples
--------
>>> import semkg, tempfile, pathlib
>>> from starlette.testclient import TestClient
>>> path = pathlib.Path(tempfile.mkdtemp()) / "kb.ttl"
>>> _ = semkg.write_kb(semkg.KnowledgeBase().fit(semkg.thesis_episodes()), path)
>>> with TestClient(create_app(path)) as client:
...     client.get("/objects", params={"action": "cut the apple"}).json()["objects"][0]["object"]
'knife'
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from semkg.serve._app import GENERATION_HEADER, create_app

__all__ = ["GENERATION_HEADER", "create_app", "serve"]


def __getattr__(name: str) -> Any:
    # The application (Starlette and the KB) is imported on first use: the
    # SPARQL worker processes import this package and need neither.
    if name in ("GENERATION_HEADER", "create_app"):
        from semkg.serve import _app

        value = getattr(_app, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'semkg.serve' has no attribute {name!r}")


def serve(
    kb_path: str | os.PathLike[str],
    *,
    host: str = "127.0.0.1",
    port: int = 8000,
    log_level: str = "info",
    **options: Any,
) -> None:
    """Serve the KB at *kb_path* with uvicorn until interrupted.

    Parameters
    ----------
    host
        Interface to bind: loopback unless told otherwise.
    port
        TCP port (0 picks a free one).
    options
        Passed to :func:`create_app` (``query_timeout``, ``reload_kb``,
        ``cors_origins``, ...).
    """
    from semkg._extras import require

    uvicorn = require("uvicorn", "semkg.serve", "serve")
    from semkg.serve._app import create_app

    app = create_app(kb_path, **options)
    uvicorn.run(app, host=host, port=port, log_level=log_level, lifespan="on")
