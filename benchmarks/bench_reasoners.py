"""HermiT and Pellet on the OWL export with the real DUL and SOMA.

Usage::

    python benchmarks/bench_reasoners.py [--refs ../shared/ontology-refs/soma] [--timeout 120]

Builds the thesis KB, writes ``semkg export --to owl --align`` and variants
that add back the axioms earlier exports had (``Involvement ⊑ dul:Situation``,
role hints typed as ``dul:Role``) or an existential on every involvement
node, and times each reasoner task (consistency, classification) on the
export merged with the real DUL (and SOMA.owl), through the reasoners'
command lines (:mod:`semkg.reasoners`) and through owlready2's
``sync_reasoner_hermit``. A run past ``--timeout`` is stopped and shown as
"> N s". Prints a Markdown table with the date and machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path

import pyoxigraph

from semkg.alignment import DUL
from semkg.data import thesis_episodes
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.owl import write_owl
from semkg.rdf import PREFIXES
from semkg.reasoners import ReasonerRun, run_reasoner

_SUB_CLASS = pyoxigraph.NamedNode("http://www.w3.org/2000/01/rdf-schema#subClassOf")
_ALL = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#allValuesFrom")
_SOME = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#someValuesFrom")


def _variant(
    source: Path, target: Path, change: Callable[[list[pyoxigraph.Triple]], list[pyoxigraph.Triple]]
) -> Path:
    triples = list(pyoxigraph.parse(path=str(source), format=pyoxigraph.RdfFormat.RDF_XML))
    with target.open("wb") as handle:
        pyoxigraph.serialize(
            change(triples), handle, format=pyoxigraph.RdfFormat.RDF_XML, prefixes=PREFIXES
        )
    return target


def _plus(*pairs: tuple[str, str]) -> Callable[[list[pyoxigraph.Triple]], list[pyoxigraph.Triple]]:
    extra = [
        pyoxigraph.Triple(pyoxigraph.NamedNode(a), _SUB_CLASS, pyoxigraph.NamedNode(b))
        for a, b in pairs
    ]
    return lambda triples: triples + extra


def _existential(triples: list[pyoxigraph.Triple]) -> list[pyoxigraph.Triple]:
    """Every ``concernsAction only A`` of an involvement node as ``some A``."""
    on = {
        t.subject for t in triples if t.object == pyoxigraph.NamedNode(SEMKG_IRI + "concernsAction")
    }
    return [
        pyoxigraph.Triple(t.subject, _SOME, t.object)
        if t.predicate == _ALL and t.subject in on
        else t
        for t in triples
    ]


def _owlready2_hermit(paths: list[Path], timeout: float) -> ReasonerRun:
    """owlready2's sync_reasoner_hermit in a child process (so it can be stopped)."""
    code = (
        "import sys, time, owlready2\n"
        "w = owlready2.World()\n"
        "for f in sys.argv[1:]: w.get_ontology(f).load()\n"
        "t = time.perf_counter()\n"
        "owlready2.sync_reasoner_hermit(w, infer_property_values=False, debug=0)\n"
        "print(time.perf_counter() - t)\n"
    )
    start = time.perf_counter()
    try:
        done = subprocess.run(
            [sys.executable, "-c", code, *(p.as_uri() for p in paths)],
            capture_output=True, text=True, timeout=timeout, check=True,
        )  # fmt: skip
    except subprocess.CalledProcessError as error:
        tail = (error.stderr or "").strip().splitlines()[-1:] or [""]
        return ReasonerRun(
            "hermit (owlready2)", "sync_reasoner", time.perf_counter() - start, True, None, tail[0]
        )
    except subprocess.TimeoutExpired:
        return ReasonerRun(
            "hermit (owlready2)", "sync_reasoner", time.perf_counter() - start, False, None, ""
        )
    return ReasonerRun(
        "hermit (owlready2)", "sync_reasoner", float(done.stdout.split()[-1]), True, True, ""
    )


def _shown(run: ReasonerRun, timeout: float) -> str:
    if not run.finished:
        return f"> {timeout:.0f} s (stopped)"
    verdict = {True: "consistent", False: "INCONSISTENT", None: "failed"}[run.consistent]
    if run.consistent is None and run.output:
        verdict += f" ({run.output[:80]})"
    return f"{run.seconds:.1f} s, {verdict}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--refs",
        type=Path,
        default=Path(__file__).resolve().parents[2] / "shared" / "ontology-refs" / "soma",
    )
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--quick", action="store_true", help="skip the runs expected to time out")
    args = parser.parse_args(argv)
    dul, soma = args.refs / "DUL.owl", args.refs / "SOMA.owl"
    if not dul.is_file():
        print(
            f"{dul}: not found (pass --refs, the folder of DUL.owl and SOMA.owl)", file=sys.stderr
        )
        return 1
    kb = KnowledgeBase().fit(thesis_episodes())
    with tempfile.TemporaryDirectory(prefix="semkg-bench-") as folder:
        tmp = Path(folder)
        export = write_owl(kb, tmp / "kb.owl", align=True)
        situation = _variant(
            export, tmp / "situation.owl", _plus((SEMKG_IRI + "Involvement", DUL + "Situation"))
        )
        role = _variant(export, tmp / "role.owl", _plus((SEMKG_IRI + "RoleHint", DUL + "Role")))
        some = _variant(export, tmp / "some.owl", _existential)
        runs: list[tuple[str, ReasonerRun]] = []

        def run(label: str, reasoner: str, files: list[Path], task: str) -> None:
            result = run_reasoner(reasoner, files, task=task, timeout=args.timeout)
            runs.append((label, result))
            print(f"  {label}: {reasoner} {task} {_shown(result, args.timeout)}", file=sys.stderr)

        run("DUL alone", "pellet", [dul], "consistency")
        run("export (--align) + DUL", "pellet", [dul, export], "consistency")
        run("export + DUL", "hermit", [dul, export], "consistency")
        run("export + DUL", "hermit", [dul, export], "classify")
        if soma.is_file():
            run("export + SOMA.owl + DUL", "hermit", [dul, soma, export], "classify")
            run("export + SOMA.owl + DUL", "pellet", [dul, soma, export], "consistency")
            run("SOMA.owl + DUL alone", "pellet", [dul, soma], "consistency")
        if not args.quick:
            run(
                "export + DUL, + Involvement ⊑ dul:Situation",
                "pellet",
                [dul, situation],
                "consistency",
            )
            run("export + DUL, + RoleHint ⊑ dul:Role", "pellet", [dul, role], "consistency")
            run(
                "export + DUL, concernsAction some (not only)", "pellet", [dul, some], "consistency"
            )
            run("DUL alone", "pellet", [dul], "classify")
            run("export + DUL", "pellet", [dul, export], "classify")
        owlready = _owlready2_hermit([dul, export], args.timeout)
        runs.append(("export + DUL", owlready))
        if not args.quick:
            runs.append(
                (
                    "export + DUL, + Involvement ⊑ dul:Situation",
                    _owlready2_hermit([dul, situation], args.timeout),
                )
            )
    java = subprocess.run(
        ["java", "-version"], check=False, capture_output=True, text=True
    ).stderr.splitlines()[0]
    print(
        f"Reasoners on the thesis KB's OWL export, {datetime.now(timezone.utc):%Y-%m-%d}, "
        f"{platform.machine()} {os.cpu_count()} cores, {java}, timeout {args.timeout:.0f} s\n"
    )
    print("| ontologies | reasoner | task | time |")
    print("|---|---|---|---|")
    for label, result in runs:
        print(f"| {label} | {result.reasoner} | {result.task} | {_shown(result, args.timeout)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
