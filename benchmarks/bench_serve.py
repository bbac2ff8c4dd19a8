"""Load test of ``semkg serve``: requests/s and latency from a local client.

Starts the real server (``python -m semkg serve``) on a free 127.0.0.1 port
for two KBs: the thesis study (5 actions x 11 objects) and a synthetic
200 actions x 1,000 objects KB (200,000 pairs, about 4.9 million triples).
For each, it sends a fixed number of requests to

* ``/objects?action=...`` (the robot's JSON question), the same action and
  each request another action;
* ``/sparql`` with the shipped ``objects_for_action`` and
  ``relevant_objects_for_action`` queries (SPARQL JSON),

with 1 and 8 concurrent clients (threads, one keep-alive connection each),
first on a server at its defaults (repeated answers kept), then on one that
keeps no answers (``--answer-cache-bytes 0``: every request evaluated), and
prints requests/s, p50 and p99 latency, errors (any status but 200), the
ratio of each p50 to that of ``/health`` in the same run (one HTTP round trip
through the server: the lower bound) and the server process's CPU time per
request (user and system, from ``/proc``, Linux only; its SPARQL workers' not
counted; the clients share the machine's cores). It also times the start of
the server until ``/health`` answers: on a new store cache (load and keep) and
on a restart (the kept store opened), and ends with each goal beside its value.

It also times, in this process, the answer of a computed ``/objects`` on the
large KB as the server computes it (``objects_for``, ``to_dict`` and the JSON
encoding of 1,000 objects).

Run: ``python benchmarks/bench_serve.py [--requests 400] [--skip-large]``;
``--keep DIR`` keeps the KB files and stores in *DIR* for the next run (the
first load of the large KB takes minutes), ``--only /objects`` measures only
the endpoints named so (and ``/health``, the baseline), ``--answers
evaluated`` only the server that keeps no answers.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import httpx
import numpy as np
from synthetic import synthetic_counts

import semkg
from semkg import sparql
from semkg.kb import KnowledgeBase
from semkg.serve._app import json_bytes
from semkg.serve._load import load_snapshot
from semkg.serve._store_cache import StoreCache


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


#: The process id of each running server, by URL (for its CPU time).
_PIDS: dict[str, int] = {}


def _cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of process *pid* so far (NaN off Linux)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@contextmanager
def _server(kb: Path, *options: str) -> Iterator[str]:
    port = _free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "semkg", "serve", str(kb), "--port", str(port), *options],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 600
        while True:
            if process.poll() is not None:
                raise RuntimeError("the server exited")
            try:
                if httpx.get(url + "/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the server did not come up")
            time.sleep(0.5)
        _PIDS[url] = process.pid
        yield url
    finally:
        _PIDS.pop(url, None)
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:  # a hung server must not outlive the benchmark
            process.kill()
            process.wait()


def _large_kb(path: Path, actions: int = 200, objects: int = 1000) -> Path:
    if path.exists():  # kept from an earlier run (--keep)
        return path
    counts = synthetic_counts(actions, objects)
    return semkg.write_kb(semkg.KnowledgeBase().fit(counts), path)


def _best_ms(work: Callable[[], object], repeat: int = 7, number: int = 50) -> float:
    """The fastest of *repeat* rounds of *number* calls, in ms of CPU per call."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(number):
            work()
        best = min(best, (time.process_time() - t0) / number)
    return best * 1000


def _answer_cpu(kb: KnowledgeBase, action: str) -> None:
    """Print the CPU of a computed ``/objects`` answer, piece by piece, in this process."""
    answer = kb.objects_for(action)
    as_dict = answer.to_dict()
    total = _best_ms(lambda: json_bytes(kb.objects_for(action).to_dict()))
    print(
        f"# computed /objects answer in-process ({len(answer.objects):,} objects, CPU per "
        f"answer, fastest of 7 x 50): objects_for {_best_ms(lambda: kb.objects_for(action)):.2f}"
        f" ms, to_dict {_best_ms(lambda: kb.objects_for(action).to_dict()):.2f} ms with it, "
        f"JSON {_best_ms(lambda: json_bytes(as_dict)):.2f} ms alone; all three {total:.2f} ms; "
        f"reading .objects {_best_ms(lambda: kb.objects_for(action).objects):.2f} ms",
        flush=True,
    )


def _load(
    url: str,
    path: str,
    params: list[dict[str, str]],
    headers: dict[str, str],
    requests: int,
    clients: int,
) -> dict[str, float]:
    """Send *requests* requests from *clients* threads, cycling through *params*."""
    latencies: list[float] = []
    errors = [0]
    lock = threading.Lock()
    per_client = [requests // clients + (k < requests % clients) for k in range(clients)]
    start_gate = threading.Barrier(clients + 1)

    def client(first: int, count: int) -> None:
        mine = []
        failed = 0
        with httpx.Client(base_url=url, timeout=60, headers=headers) as http:
            http.get("/health")  # open the connection before timing
            start_gate.wait()
            for k in range(first, first + count):
                t0 = time.perf_counter()
                response = http.get(path, params=params[k % len(params)])
                mine.append(time.perf_counter() - t0)
                failed += response.status_code != 200
        with lock:
            latencies.extend(mine)
            errors[0] += failed

    pid = _PIDS.get(url)
    firsts = [sum(per_client[:k]) for k in range(clients)]
    threads = [
        threading.Thread(target=client, args=(first, n))
        for first, n in zip(firsts, per_client, strict=True)
    ]
    for thread in threads:
        thread.start()
    start_gate.wait()
    t0 = time.perf_counter()
    cpu0 = _cpu_seconds(pid) if pid is not None else float("nan")
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - t0
    cpu = (_cpu_seconds(pid) if pid is not None else float("nan")) - cpu0
    ms = np.array(latencies) * 1000
    return {
        "rps": requests / wall,
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "errors": errors[0],
        "server_cpu_ms": cpu / requests * 1000,
    }


def _started(kb: Path, *options: str) -> float:
    """Seconds from launching the server until /health answers (then stopped)."""
    t0 = time.perf_counter()
    with _server(kb, *options) as url:
        seconds = time.perf_counter() - t0
        # every start timed here is a restart onto a filled cache
        if (
            "--store-cache" in options
            and httpx.get(url + "/health").json()["store_reused"] is not True
        ):
            raise RuntimeError("the restart did not reuse the kept store")
    return seconds


def _rows(
    name: str,
    url: str,
    actions: list[str],
    requests: int,
    cache: str,
    heavy: int,
    only: Sequence[str] = (),
) -> list[dict[str, object]]:
    """Measure every endpoint (those starting with one of *only*, when given, and
    ``/health``) with 1 and 8 clients; print and return the rows."""
    json_accept = {"Accept": "application/sparql-results+json"}
    bind = sparql.find_query
    Case = tuple[str, str, list[dict[str, str]], dict[str, str], int]
    cases: list[Case] = [
        ("/health", "/health", [{}], {}, requests),
        ("/objects", "/objects", [{"action": actions[0]}], {}, requests),
        ("/objects, each request another action", "/objects",
         [{"action": a} for a in actions], {}, requests),
        ("/sparql objects_for_action", "/sparql",
         [{"query": bind("objects_for_action").bind(actionLabel=actions[0])}],
         json_accept, heavy),
        ("/sparql relevant_objects_for_action", "/sparql",
         [{"query": bind("relevant_objects_for_action").bind(actionLabel=actions[0])}],
         json_accept, heavy),
    ]  # fmt: skip
    if only:
        cases = [c for c in cases if c[0] == "/health" or c[0].startswith(tuple(only))]
    rows: list[dict[str, object]] = []
    for clients in (1, 8):
        baseline = None
        for label, route, params, headers, count in cases:
            r = _load(url, route, params, headers, count, clients)
            baseline = baseline or r["p50"]
            row: dict[str, object] = {
                "kb": name,
                "endpoint": label,
                "clients": clients,
                "answers": cache,
                **r,
            }
            rows.append(row)
            print(
                f"| {name} | {label} | {cache} | {clients} | {r['rps']:.0f} | {r['p50']:.2f} | "
                f"{r['p99']:.2f} | {r['p50'] / baseline:.1f} | {r['server_cpu_ms']:.2f} | "
                f"{r['errors']:.0f} |",
                flush=True,
            )
    return rows


def _main(folder: Path, args: argparse.Namespace) -> int:
    thesis_kb = semkg.KnowledgeBase().fit(semkg.thesis_episodes())
    thesis = semkg.write_kb(thesis_kb, folder / "thesis.ttl")
    kbs = [] if args.skip_thesis else [("thesis 5 x 11", thesis, list(thesis_kb.actions))]
    if not args.skip_large:
        t0 = time.perf_counter()
        kbs.append(
            ("200 x 1,000", _large_kb(folder / "large.nt"), [f"action {i}" for i in range(200)])
        )
        print(
            f"# wrote the 200 x 1,000 KB in {time.perf_counter() - t0:.1f} s "
            f"({kbs[-1][1].stat().st_size / 1e6:.0f} MB N-Triples)",
            flush=True,
        )
    print(
        f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.1f}; {args.requests} requests per row "
        f"({args.evaluated_requests} for SPARQL evaluated on the large KB); 2 SPARQL workers"
    )
    starts: dict[str, float] = {}
    rows: list[dict[str, object]] = []
    print(
        "| KB | endpoint | answers | clients | req/s | p50 ms | p99 ms | p50 / health p50 "
        "| server CPU ms/request | errors |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    loads: dict[str, tuple[float, float]] = {}
    for name, path, actions in kbs:
        # The KB load alone, as the server does it: bytes hashed, then the
        # kept store and KB opened, or loaded and kept.
        kept = StoreCache(folder / "stores-direct")
        t0 = time.perf_counter()
        earlier = load_snapshot(path, cache=kept).reused  # kept by an earlier run (--keep)
        cold = float("nan") if earlier else time.perf_counter() - t0
        t0 = time.perf_counter()
        snapshot = load_snapshot(path, cache=kept)
        if not snapshot.reused:
            raise RuntimeError("the kept store was not reused")
        loads[name] = (cold, time.perf_counter() - t0)
        large = name.startswith("200")
        if large and snapshot.kb is not None:
            _answer_cpu(snapshot.kb, actions[0])
        snapshot.discard()
        cache = ("--store-cache", str(folder / "stores-direct"))
        starts[name] = _started(path, *cache)
        if args.answers in ("both", "kept"):
            with _server(path, *cache) as url:
                rows += _rows(name, url, actions, args.requests, "kept", args.requests, args.only)
        if args.answers in ("both", "evaluated"):
            with _server(path, *cache, "--answer-cache-bytes", "0") as url:
                heavy = args.evaluated_requests if large else args.requests
                rows += _rows(name, url, actions, args.requests, "evaluated", heavy, args.only)
    print("\n# KB load (load_snapshot): new store cache (load and keep) / restart (kept store)")
    for name, (cold, warm) in loads.items():
        print(f"#   {name}: {cold:.2f} s / {warm:.2f} s (goal on a restart: < 3 s)")
    print("# server restart until /health answers (imports, kept store, 2 workers started)")
    for name, seconds in starts.items():
        print(f"#   {name}: {seconds:.1f} s")
    _goals(rows, loads)
    failures = sum(int(r["errors"]) for r in rows)  # type: ignore[call-overload]
    return 1 if failures else 0


def _goals(rows: list[dict[str, object]], starts: dict[str, tuple[float, float]]) -> None:
    """The goals of the large KB beside what this run measured."""
    large = [r for r in rows if r["kb"] == "200 x 1,000" and r["clients"] == 8]
    if not large:
        return
    print("\n# goals on the 200 x 1,000 KB, 8 clients | now | goal")
    for r in large:
        if r["endpoint"] == "/sparql objects_for_action":
            print(
                f"#   /sparql objects_for_action, answers {r['answers']}: "
                f"{r['rps']:.0f} req/s, p99 {r['p99']:.0f} ms | >= 150 req/s, p99 < 100 ms"
            )
        if r["endpoint"] == "/objects":
            print(f"#   /objects, answers {r['answers']}: {r['rps']:.0f} req/s | >= 500 req/s")
    if "200 x 1,000" in starts:
        print(f"#   KB load before serving, restart: {starts['200 x 1,000'][1]:.2f} s | < 3 s")


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--requests", type=int, default=400, help="requests per measurement")
    parser.add_argument(
        "--evaluated-requests",
        type=int,
        default=100,
        help="requests per measurement of SPARQL evaluated on the large KB (slow)",
    )
    parser.add_argument("--skip-large", action="store_true", help="only the thesis KB")
    parser.add_argument("--skip-thesis", action="store_true", help="only the large KB")
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="measure only the endpoints starting so, e.g. /objects (repeatable; "
        "/health is always measured)",
    )
    parser.add_argument(
        "--answers",
        choices=("both", "kept", "evaluated"),
        default="both",
        help="the server keeping repeated answers (its default), the one keeping none, or both",
    )
    parser.add_argument(
        "--keep",
        type=Path,
        metavar="DIR",
        help="keep the KB files and stores in DIR and reuse them in the next run "
        "(default: a temporary folder, removed after)",
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark in a temporary folder (KBs and kept stores), removed after,
    or in the folder given with ``--keep``, kept for the next run."""
    args = _arguments(argv)
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        return _main(args.keep, args)
    folder = Path(tempfile.mkdtemp(prefix="semkg-bench-serve-"))
    try:
        return _main(folder, args)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
