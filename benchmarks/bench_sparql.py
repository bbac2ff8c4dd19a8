"""SPARQL on a 1,000-object x 200-action KB: rdflib vs Oxigraph, and write speed.

Builds a synthetic KB from a random :class:`semkg.CountTable`, then prints

- write speed (triples/s) of ``kb_ntriples`` (formatting only), ``write_kb``
  to N-Triples (streamed) and to Turtle (through Oxigraph);
- load times of the N-Triples file into rdflib and into Oxigraph;
- medians of 20 runs of ``objects_for_action`` (at its default, the relevant
  objects, and with ``all=true``, every object), ``relevant_objects_for_action``
  and ``actions_for_objects`` (open and closed world) on each engine through
  :func:`semkg.sparql.run` (binding, evaluation, conversion to Python values),
  and their ratio;
- the shape study behind the named queries: on Oxigraph, a bare scan of one
  action's involvement nodes (the lower bound of any answer about them), then
  the same scan with 1..10 properties read per node, the cost of each, the
  relevant-first filter, and the scan of the relevant nodes through
  ``semkg:relevantFor`` (the lower bound of the default answer); and what one
  lookup costs by the size of its subject (an action class, an involvement
  node) against one scan of the property joined on the subject;
- the goals of each query, the value now and its ratio to the lower bounds
  (the bare scan, and the Python API on the KB's numpy arrays);
- with ``--baseline DIR`` (the ``.rq`` files of another version, e.g. from
  ``git show``), the same dense cases with those files: same rows, and the
  time of each against the shipped file;
- a sparse KB (``--sparse-objects`` objects, ``--sparse-evidence`` of the
  pairs with episodes, the rest answered from the prior inside the query):
  the named queries on Oxigraph against the Python API on the same KB.

Run: ``python benchmarks/bench_sparql.py [--objects 1000] [--actions 200] [--runs 20]
[--baseline DIR] [--sparse-objects 10000] [--sparse-evidence 0.05] [--sparse-runs 5]``.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pyoxigraph
from rdflib import Graph
from synthetic import synthetic_counts

from semkg import sparql
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.pairs import PairCounts
from semkg.rdf import kb_ntriples, write_kb

#: The clock of every timed run: wall time, or with ``--clock cpu`` the CPU
#: time of this process (Oxigraph answers on the calling thread), which leaves
#: out the time spent waiting for a core on a shared host.
_CLOCK = time.perf_counter


def _times_ms(fn: Callable[[], object], runs: int) -> list[float]:
    fn()  # warm up (query parsing caches, first-touch)
    times = []
    for _ in range(runs):
        start = _CLOCK()
        fn()
        times.append(1000 * (_CLOCK() - start))
    return times


def _median_ms(fn: Callable[[], object], runs: int) -> float:
    return statistics.median(_times_ms(fn, runs))


_PREFIXES = (
    "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
    "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"
)
#: The properties objects_for_action reads per involvement node, in its order.
_PROPERTIES = (
    "level",
    "confidence",
    "posteriorMean",
    "credibleLower",
    "credibleUpper",
    "episodes",
    "involvedEpisodes",
    "undecided",
    "object",
    "alpha",
)


def _scan(action: str, properties: Sequence[str], tail: str = "") -> str:
    reads = "".join(f" ; semkg:{p} ?v{k}" for k, p in enumerate(properties))
    return (
        f'{_PREFIXES}SELECT * WHERE {{ ?action rdfs:label "{action}"@en . '
        f"?involvement semkg:action ?action{reads} . {tail}}}"
    )


def _evaluate(store: pyoxigraph.Store, query: str) -> Callable[[], int]:
    """Evaluation alone: every solution produced, no term converted."""

    def evaluate() -> int:
        solutions = store.query(query)
        assert isinstance(solutions, pyoxigraph.QuerySolutions)
        return sum(1 for _ in solutions)

    return evaluate


def shape_study(store: pyoxigraph.Store, action: str, runs: int) -> dict[str, float]:
    """Print what each property read per node costs; return the lower bound."""
    print(f"\nshape study on Oxigraph, one action's nodes ({action!r}), median of {runs} (ms):")
    print(f"{'pattern':44} {'rows':>6} {'evaluate':>9} {'run':>9} {'+ per property':>15}")
    backend = sparql.OxigraphBackend(store)
    previous = None
    bound = {}
    for count in range(len(_PROPERTIES) + 1):
        query = _scan(action, _PROPERTIES[:count])
        rows = len(backend.select(query).rows)
        evaluate = _median_ms(_evaluate(store, query), runs)
        run = _median_ms(partial(backend.select, query), runs)
        step = "" if previous is None else f"{evaluate - previous:15.2f}"
        name = "bare scan of the nodes" if count == 0 else f"+ {count}: {_PROPERTIES[count - 1]}"
        print(f"{name:44} {rows:6} {evaluate:9.2f} {run:9.2f} {step:>15}")
        if count == 0:
            bound = {"evaluate": evaluate, "run": run}
        previous = evaluate
    relevant = _scan(
        action,
        ("level", "undecided"),
        "FILTER (?v0 != semkg:NotRequired || ?v1) ",
    )
    indexed = (
        f'{_PREFIXES}SELECT * WHERE {{ ?action rdfs:label "{action}"@en . '
        "?involvement semkg:relevantFor ?action }"
    )
    for name, query in (
        ("level, undecided, relevant filter", relevant),
        ("scan of the relevant nodes (relevantFor)", indexed),
    ):
        rows = len(backend.select(query).rows)
        print(
            f"{name:44} {rows:6} {_median_ms(_evaluate(store, query), runs):9.2f} "
            f"{_median_ms(partial(backend.select, query), runs):9.2f}"
        )
    return bound


def lookup_study(store: pyoxigraph.Store, runs: int) -> None:
    """Print what one lookup costs by the size of its subject, and a scan.

    Oxigraph's in-memory store walks every triple of a subject for a lookup
    of one of its properties, so the cost grows with the subject: an action
    class (its OWL restrictions among its triples) costs more than an
    involvement node. One scan of the property joined on the subject does
    not depend on it; ``actions_for_objects`` reads the actions that way on
    Oxigraph.
    """
    backend = sparql.OxigraphBackend(store)

    def subjects(pattern: str) -> str:
        rows = backend.select(f"{_PREFIXES}SELECT ?s WHERE {{ {pattern} }} LIMIT 200").rows
        return " ".join(f"<{row['s']}>" for row in rows)

    actions = subjects("?s rdfs:subClassOf semkg:Action")
    nodes = subjects('?object rdfs:label "object 20"@en . ?s semkg:object ?object')
    cases = {
        "200 action classes: logActionPrior, lookup": (
            actions,
            "?s semkg:logActionPrior ?o",
        ),
        "200 action classes: logActionPrior, scan": (
            actions,
            "{ SELECT ?s ?o WHERE { ?s semkg:logActionPrior ?o } }",
        ),
        "200 involvement nodes: action, lookup": (nodes, "?s semkg:action ?o"),
    }
    print(f"\nlookups on Oxigraph by the size of the subject, median of {runs} (ms):")
    print(f"{'read':44} {'triples/subject':>15} {'evaluate':>9} {'per row (us)':>13}")
    for name, (values, pattern) in cases.items():
        first = values.split(" ", 1)[0]
        size = backend.select(f"SELECT (COUNT(*) AS ?n) WHERE {{ {first} ?p ?v }}").rows[0]["n"]
        alone = _median_ms(
            _evaluate(store, f"{_PREFIXES}SELECT * WHERE {{ VALUES ?s {{ {values} }} }}"), runs
        )
        query = f"{_PREFIXES}SELECT * WHERE {{ VALUES ?s {{ {values} }} {pattern} }}"
        evaluate = _median_ms(_evaluate(store, query), runs)
        per_row = (evaluate - alone) * 1e3 / len(values.split(" "))
        print(f"{name:44} {size:15} {evaluate:9.2f} {per_row:13.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1000)
    parser.add_argument("--actions", type=int, default=200)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--skip-rdflib", action="store_true", help="only Oxigraph (fast)")
    parser.add_argument(
        "--baseline",
        type=Path,
        metavar="DIR",
        help="also time the dense cases with the .rq files of DIR (another version)",
    )
    parser.add_argument("--sparse-objects", type=int, default=10_000)
    parser.add_argument("--sparse-evidence", type=float, default=0.05)
    parser.add_argument("--sparse-runs", type=int, default=5)
    parser.add_argument("--skip-sparse", action="store_true", help="no sparse KB rows")
    parser.add_argument(
        "--clock",
        choices=["wall", "cpu"],
        default="wall",
        help="time queries by wall clock (default) or by this process's CPU time",
    )
    args = parser.parse_args()
    global _CLOCK
    _CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    print(
        f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.1f}; queries timed by {args.clock} clock"
    )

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
    cases = query_cases(kb, args.objects)
    print(f"\nmedian of {args.runs} runs (ms), through semkg.sparql.run:")
    print(
        f"{'query':44} {'python API':>10} {'oxigraph':>10} {'rdflib':>10} {'rdflib/oxigraph':>16}"
    )
    measured: dict[str, dict[str, float]] = {}
    for label, (name, params, api) in cases.items():
        medians = {
            engine: _median_ms(partial(sparql.run, backend, name, **params), args.runs)
            for engine, backend in backends.items()
        }
        python = _median_ms(api, args.runs)
        measured[label] = {**medians, "python": python}
        rdflib_ms = medians.get("rdflib")
        ratio = f"{rdflib_ms / medians['oxigraph']:.0f}x" if rdflib_ms else "-"
        rdflib_text = f"{rdflib_ms:10.1f}" if rdflib_ms is not None else f"{'-':>10}"
        print(f"{label:44} {python:10.2f} {medians['oxigraph']:10.2f} {rdflib_text} {ratio:>16}")

    if args.baseline is not None:
        baseline(args.baseline, backends["oxigraph"], cases, measured, args.runs)

    bound = shape_study(oxigraph, "action 7", args.runs)
    lookup_study(oxigraph, args.runs)

    print("\nnow versus goal (Oxigraph, median ms; lower bounds: the bare scan of the")
    print(
        f"action's nodes {bound['run']:.2f} ms through run, {bound['evaluate']:.2f} ms evaluated; "
        "the Python API on numpy arrays):"
    )
    print(
        f"{'query':44} {'now':>8} {'goal':>8} {'met':>4} {'x scan':>7} {'x API':>6} "
        f"{'rdflib/ox':>9} {'goal':>6}"
    )
    goals = {
        "objects_for_action": 5.0,
        f"objects_for_action all=true ({args.objects:,} rows)": 5.0,
        "relevant_objects_for_action": 5.0,
        "actions_for_objects (3 objects)": 5.0,
        "actions_for_objects closed world": 5.0,
    }
    for label, goal in goals.items():
        row = measured[label]
        now = row["oxigraph"]
        speedup = f"{row['rdflib'] / now:8.0f}x" if "rdflib" in row else f"{'-':>9}"
        rdflib_goal = ">= 20x" if label.startswith(("objects_for", "relevant")) else "-"
        print(
            f"{label:44} {now:8.2f} {'< ' + str(goal):>8} {'yes' if now < goal else 'no':>4} "
            f"{now / bound['run']:7.1f} {now / row['python']:6.1f} {speedup} {rdflib_goal:>6}"
        )
    if not args.skip_sparse:
        sparse_rows(args.actions, args.sparse_objects, args.sparse_evidence, args.sparse_runs)


Case = tuple[str, dict[str, Any], Callable[[], object]]


def baseline(
    folder: Path,
    backend: sparql.Backend,
    cases: dict[str, Case],
    measured: dict[str, dict[str, float]],
    runs: int,
) -> None:
    """The dense cases with another version's query files: rows and time."""
    print(f"\nbaseline query files {folder} on the dense KB (Oxigraph, median of {runs}, ms):")
    print(f"{'query':44} {'same rows':>9} {'baseline':>9} {'shipped':>9} {'ratio':>6}")
    for label, (name, params, _) in cases.items():
        old = sparql.QueryFile.load(folder / f"{name}.rq")
        # A file from before a parameter existed runs without it (limit and
        # offset are not query parameters): objects_for_action answered
        # every object before ?all, so its rows are compared filtered.
        declared = {p.name for p in old.parameters}
        old_params = {
            key: value for key, value in params.items() if key in declared | {"limit", "offset"}
        }
        old_rows = sparql.run(backend, old, **old_params).rows
        shipped = {p.name for p in sparql.find_query(name).parameters}
        if "all" in shipped - declared and not params.get("all"):
            old_rows = tuple(r for r in old_rows if _relevant_row(r))
        same = sparql.rows_equal(old_rows, sparql.run(backend, name, **params).rows, rel=0.0)
        before = _median_ms(partial(sparql.run, backend, old, **old_params), runs)
        now = _median_ms(partial(sparql.run, backend, name, **params), runs)
        measured[label]["baseline"] = before
        print(
            f"{label:44} {'yes' if same else 'NO':>9} {before:9.2f} {now:9.2f} {now / before:6.2f}"
        )


def _relevant_row(row: dict[str, Any]) -> bool:
    """A row of objects_for_action that its default answer keeps."""
    return row.get("level") != SEMKG_IRI + "NotRequired" or bool(row.get("undecided"))


def query_cases(kb: KnowledgeBase, objects: int, *, page: bool = False) -> dict[str, Case]:
    """The named queries timed, each with its parameters and the Python call
    that answers the same question (*page*: also a page of 50 objects)."""
    given = ["object 1", f"object {objects // 50}", f"object {objects * 3 // 10}"]
    cases: dict[str, Case] = {
        "objects_for_action": (
            "objects_for_action",
            {"actionLabel": "action 7"},
            partial(_relevant, kb, "action 7"),
        ),
        f"objects_for_action all=true ({objects:,} rows)": (
            "objects_for_action",
            {"actionLabel": "action 7", "all": True},
            partial(kb.objects_for, "action 7"),
        ),
    }
    if page:
        cases["objects_for_action all=true, a page of 50"] = (
            "objects_for_action",
            {"actionLabel": "action 7", "all": True, "limit": 50, "offset": 50},
            partial(kb.objects_for, "action 7", limit=50, offset=50),
        )
    cases.update(
        {
            "relevant_objects_for_action": (
                "relevant_objects_for_action",
                {"actionLabel": "action 7"},
                partial(_relevant, kb, "action 7"),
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
    )
    return cases


def sparse_rows(actions: int, objects: int, evidence: float, runs: int) -> None:
    """The named queries on a sparse KB file, where most pairs have no node."""
    table = synthetic_counts(actions, objects, seed=1)
    every = PairCounts.from_table(table)
    keep = np.random.default_rng(1).random(len(every)) < evidence
    start = time.perf_counter()
    kb = KnowledgeBase(layout="sparse").fit(every.take(np.flatnonzero(keep)))
    fitted = time.perf_counter() - start
    start = time.perf_counter()
    backend = sparql.OxigraphBackend(sparql.kb_store(kb))
    loaded = time.perf_counter() - start
    print(
        f"\nsparse KB {actions} actions x {objects:,} objects, {len(kb.pair_counts_):,} pairs "
        f"with evidence ({evidence:.0%}): fit {fitted:.1f} s, into Oxigraph {loaded:.1f} s "
        f"({len(backend.store):,} quads)"
    )
    cases = query_cases(kb, objects, page=True)
    print(f"median of {runs} runs (ms), Oxigraph through semkg.sparql.run:")
    print(f"{'query':44} {'rows':>6} {'python API':>10} {'oxigraph':>10} {'x API':>6}")
    for label, (name, params, api) in cases.items():
        rows = len(sparql.run(backend, name, **params).rows)
        now = _median_ms(partial(sparql.run, backend, name, **params), runs)
        python = _median_ms(api, runs)
        print(f"{label:44} {rows:6} {python:10.2f} {now:10.2f} {now / python:6.1f}")


def _relevant(kb: KnowledgeBase, action: str) -> list[object]:
    """The Python API's answer to relevant_objects_for_action."""
    return [
        o for o in kb.objects_for(action).objects if o.label.value != "not_required" or o.undecided
    ]


if __name__ == "__main__":
    main()
