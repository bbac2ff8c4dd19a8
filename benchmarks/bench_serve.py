"""Load test of ``semkg serve``: requests/s and latency from a local client.

Starts the real server (``python -m semkg serve``) on a free 127.0.0.1 port
for two KBs: the thesis study (5 actions x 11 objects) and a synthetic
200 actions x 1,000 objects KB (200,000 pairs, about 4.2 million triples).
For each, it sends a fixed number of requests to

* ``/objects?action=...`` (the robot's JSON question), and
* ``/sparql`` with the shipped ``objects_for_action`` query (SPARQL JSON),

with 1 and 8 concurrent clients (threads, one keep-alive connection each),
and prints requests/s, p50 and p99 latency, errors (any status but 200),
and the ratio of each p50 to that of ``/health`` measured in the same run
(the cost of one HTTP round trip through the server: the baseline).

Run: ``python benchmarks/bench_serve.py [--requests 400] [--skip-large]``.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
from synthetic import synthetic_counts

import semkg
from semkg import sparql


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextmanager
def _server(kb: Path) -> Iterator[str]:
    port = _free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "semkg", "serve", str(kb), "--port", str(port)],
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
        yield url
    finally:
        process.terminate()
        process.wait(timeout=30)


def _large_kb(path: Path, actions: int = 200, objects: int = 1000) -> Path:
    counts = synthetic_counts(actions, objects)
    return semkg.write_kb(semkg.KnowledgeBase().fit(counts), path)


def _load(
    url: str,
    path: str,
    params: dict[str, str],
    headers: dict[str, str],
    requests: int,
    clients: int,
) -> dict[str, float]:
    latencies: list[float] = []
    errors = [0]
    lock = threading.Lock()
    per_client = [requests // clients + (k < requests % clients) for k in range(clients)]
    start_gate = threading.Barrier(clients + 1)

    def client(count: int) -> None:
        mine = []
        failed = 0
        with httpx.Client(base_url=url, timeout=60, headers=headers) as http:
            http.get("/health")  # open the connection before timing
            start_gate.wait()
            for _ in range(count):
                t0 = time.perf_counter()
                response = http.get(path, params=params)
                mine.append(time.perf_counter() - t0)
                failed += response.status_code != 200
        with lock:
            latencies.extend(mine)
            errors[0] += failed

    threads = [threading.Thread(target=client, args=(n,)) for n in per_client]
    for thread in threads:
        thread.start()
    start_gate.wait()
    t0 = time.perf_counter()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - t0
    ms = np.array(latencies) * 1000
    return {
        "rps": requests / wall,
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "errors": errors[0],
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--requests", type=int, default=400, help="requests per measurement")
    parser.add_argument("--skip-large", action="store_true", help="only the thesis KB")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="semkg-bench-serve-"))
    thesis = semkg.write_kb(
        semkg.KnowledgeBase().fit(semkg.thesis_episodes()), folder / "thesis.ttl"
    )
    kbs = [("thesis 5 x 11", thesis, "cut the apple")]
    if not args.skip_large:
        t0 = time.perf_counter()
        kbs.append(("200 x 1,000", _large_kb(folder / "large.nt"), "action 7"))
        print(
            f"# wrote the 200 x 1,000 KB in {time.perf_counter() - t0:.1f} s "
            f"({kbs[-1][1].stat().st_size / 1e6:.0f} MB N-Triples)",
            flush=True,
        )
    print(f"# {args.requests} requests per row, {os.cpu_count()} cores, server: 2 SPARQL workers")
    print("| KB | endpoint | clients | req/s | p50 ms | p99 ms | p50 / health p50 | errors |")
    print("|---|---|---|---|---|---|---|---|")
    failures = 0
    for name, path, action in kbs:
        t0 = time.perf_counter()
        with _server(path) as url:
            print(f"# {name}: server up in {time.perf_counter() - t0:.1f} s", flush=True)
            query = sparql.find_query("objects_for_action").bind(actionLabel=action)
            cases = [
                ("/health", "/health", {}, {}),
                ("/objects", "/objects", {"action": action}, {}),
                (
                    "/sparql objects_for_action",
                    "/sparql",
                    {"query": query},
                    {"Accept": "application/sparql-results+json"},
                ),
            ]
            for clients in (1, 8):
                baseline = None
                for label, route, params, headers in cases:
                    r = _load(url, route, params, headers, args.requests, clients)
                    baseline = baseline or r["p50"]
                    failures += int(r["errors"])
                    print(
                        f"| {name} | {label} | {clients} | {r['rps']:.0f} | {r['p50']:.2f} | "
                        f"{r['p99']:.2f} | {r['p50'] / baseline:.1f} | {r['errors']:.0f} |",
                        flush=True,
                    )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
