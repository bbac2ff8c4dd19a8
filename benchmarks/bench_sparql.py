"""SPARQL on a 1,000-object x 200-action KB: rdflib vs Oxigraph, and write speed.

Builds a synthetic KB from a random :class:`semkg.CountTable`, then prints

- write speed (triples/s) of ``kb_ntriples`` (formatting only), ``write_kb``
  to N-Triples (streamed) and to Turtle (through Oxigraph);
- load times of the N-Triples file into rdflib and into Oxigraph;
- medians of 20 runs of ``objects_for_action`` and ``actions_for_objects``
  (open and closed world) on each engine through :func:`semkg.sparql.run`
  (binding, evaluation, conversion to Python values), and their ratio.

Run: ``python benchmarks/bench_sparql.py [--objects 1000] [--actions 200] [--runs 20]``.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

from rdflib import Graph
from synthetic import synthetic_counts

from semkg import sparql
from semkg.kb import KnowledgeBase
from semkg.rdf import kb_ntriples, write_kb


def _median_ms(fn: Callable[[], object], runs: int) -> float:
    fn()  # warm up (query parsing caches, first-touch)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1000)
    parser.add_argument("--actions", type=int, default=200)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--skip-rdflib", action="store_true", help="only Oxigraph (fast)")
    args = parser.parse_args()

    start = time.perf_counter()
    kb = KnowledgeBase().fit(synthetic_counts(args.actions, args.objects))
    print(
        f"fit {args.actions} actions x {args.objects} objects: {time.perf_counter() - start:.2f} s"
    )

    start = time.perf_counter()
    triples = sum(1 for _ in kb_ntriples(kb))
    seconds = time.perf_counter() - start
    print(
        f"kb_ntriples: {triples:,} triples in {seconds:.2f} s = {triples / seconds:,.0f} triples/s"
    )

    with tempfile.TemporaryDirectory() as folder:
        nt = Path(folder) / "kb.nt"
        for path in (nt, Path(folder) / "kb.ttl"):
            start = time.perf_counter()
            write_kb(kb, path)
            seconds = time.perf_counter() - start
            print(
                f"write_kb {path.suffix}: {seconds:.2f} s = {triples / seconds:,.0f} triples/s "
                f"({path.stat().st_size / 1e6:.0f} MB)"
            )

        start = time.perf_counter()
        oxigraph = sparql.load_store(nt)
        oxigraph_load = time.perf_counter() - start
        print(f"load into Oxigraph (in memory): {oxigraph_load:.2f} s ({len(oxigraph):,} quads)")
        backends: dict[str, sparql.Backend] = {"oxigraph": sparql.OxigraphBackend(oxigraph)}
        if not args.skip_rdflib:
            start = time.perf_counter()
            graph = Graph(bind_namespaces="none")
            graph.parse(nt, format="nt")
            rdflib_load = time.perf_counter() - start
            print(
                f"load into rdflib: {rdflib_load:.2f} s ({len(graph):,} triples); "
                f"ratio {rdflib_load / oxigraph_load:.1f}x"
            )
            backends["rdflib"] = sparql.RdflibBackend(graph)

    # rdflib's graph is millions of Python objects: keep the cyclic garbage
    # collector from walking them during every timed run of either engine.
    gc.collect()
    gc.freeze()
    given = ["object 1", f"object {args.objects // 50}", f"object {args.objects * 3 // 10}"]
    cases: dict[str, tuple[str, dict[str, object], Callable[[], object]]] = {
        f"objects_for_action ({args.objects:,} rows)": (
            "objects_for_action",
            {"actionLabel": "action 7"},
            partial(kb.objects_for, "action 7"),
        ),
        "required_objects_for_action": (
            "required_objects_for_action",
            {"actionLabel": "action 7"},
            partial(kb.objects_for, "action 7"),
        ),
        "actions_for_objects (3 objects)": (
            "actions_for_objects",
            {"objectLabel": given},
            partial(kb.actions_for, given),
        ),
        "actions_for_objects closed world": (
            "actions_for_objects",
            {"objectLabel": given, "closedWorld": True},
            partial(kb.actions_for, given, closed_world=True),
        ),
    }
    print(f"\nmedian of {args.runs} runs (ms), through semkg.sparql.run:")
    print(
        f"{'query':36} {'python API':>10} {'oxigraph':>10} {'rdflib':>10} {'rdflib/oxigraph':>16}"
    )
    for label, (name, params, api) in cases.items():
        medians = {
            engine: _median_ms(partial(sparql.run, backend, name, **params), args.runs)
            for engine, backend in backends.items()
        }
        python = _median_ms(api, args.runs)
        rdflib_ms = medians.get("rdflib")
        ratio = f"{rdflib_ms / medians['oxigraph']:.0f}x" if rdflib_ms else "-"
        rdflib_text = f"{rdflib_ms:10.1f}" if rdflib_ms is not None else f"{'-':>10}"
        print(f"{label:36} {python:10.2f} {medians['oxigraph']:10.2f} {rdflib_text} {ratio:>16}")


if __name__ == "__main__":
    main()
