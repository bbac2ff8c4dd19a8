"""HermiT and Pellet on DUL, the alignment and the OWL export (with SOMA).

Usage::

    python benchmarks/bench_reasoners.py [--refs ../shared/ontology-refs/soma]
        [--timeout 60] [--soma-timeout 300] [--java JAVA]
        [--owlready2-java JAVA25] [--quick]

Times each reasoner on DUL alone, DUL + the alignment (``semkg.owl`` and
``align-dul.owl``), DUL + the thesis KB's ``semkg export --to owl --align``,
and that with SOMA.owl: through the reasoners' command lines
(:mod:`semkg.reasoners`, one task each) and through owlready2's
``sync_reasoner_hermit`` / ``sync_reasoner_pellet`` (with and without
``infer_property_values``; ``debug`` only changes what owlready2 prints).
owlready2's Pellet reads through Jena, and owlready2 0.51 ships a Jena class
built for Java 25: pass ``--owlready2-java`` a Java 25 to measure it. Two
rows run Pellet on nine axioms of DUL (below), with and without one
symmetric property, which is what stops Pellet on DUL. Without ``--quick``
also the export variants that add back what earlier exports had
(``Involvement ⊑ dul:Situation``, role hints as ``dul:Role``, an existential
on every node). A run past its timeout is stopped and shown as "> N s".
Prints a Markdown table with the date and machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import shutil
import signal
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
from semkg.owl import SOMA_FILES, write_owl
from semkg.rdf import PREFIXES
from semkg.reasoners import ReasonerRun, run_reasoner
from semkg.resources import ontology_file

_SUB_CLASS = pyoxigraph.NamedNode("http://www.w3.org/2000/01/rdf-schema#subClassOf")
_ALL = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#allValuesFrom")
_SOME = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#someValuesFrom")
_IMPORTS = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#imports")

#: Nine axioms of DUL 3.34 (SOMA's copy): events have participating objects
#: and objects participate in events, parts of events are events and parts
#: of objects objects, hasPart is transitive. With the symmetric property
#: (any inverse would do; DUL has dozens) Pellet 2.3.1 never blocks the
#: Event/Object chain it builds for Concept; without it, it classifies in
#: well under a second.
_EXCERPT = """\
@prefix : <http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
<urn:semkg:bench:dul-excerpt> a owl:Ontology .
:Concept a owl:Class ; rdfs:subClassOf :SocialObject .
:SocialObject a owl:Class ; rdfs:subClassOf :Object .
:Event a owl:Class ;
    rdfs:subClassOf [ a owl:Restriction ; owl:onProperty :hasPart ; owl:allValuesFrom :Event ] ,
        [ a owl:Restriction ; owl:onProperty :hasParticipant ; owl:someValuesFrom :Object ] .
:Object a owl:Class ;
    rdfs:subClassOf [ a owl:Restriction ; owl:onProperty :hasPart ; owl:allValuesFrom :Object ] ,
        [ a owl:Restriction ; owl:onProperty :isParticipantIn ; owl:someValuesFrom :Event ] .
:hasPart a owl:ObjectProperty , owl:TransitiveProperty .
:hasParticipant a owl:ObjectProperty .
:isParticipantIn a owl:ObjectProperty .
"""
_SYMMETRIC = ":sameSettingAs a owl:ObjectProperty , owl:SymmetricProperty .\n"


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


_OWLREADY2 = """\
import sys, time, owlready2
reasoner, values, java, *files = sys.argv[1:]
owlready2.JAVA_EXE = java
w = owlready2.World()
for f in files: w.get_ontology(f).load()
t = time.perf_counter()
run = owlready2.sync_reasoner_hermit if reasoner == "hermit" else owlready2.sync_reasoner_pellet
run(w, infer_property_values=values == "1", debug=0)
print(time.perf_counter() - t)
"""


def _owlready2(
    reasoner: str, paths: list[Path], timeout: float, *, values: bool, java: str
) -> ReasonerRun:
    """owlready2's sync_reasoner_* in a child process (so it can be stopped).

    The time is the reasoner call's, without loading the files into the world.
    """
    name = f"{'HermiT' if reasoner == 'hermit' else 'Pellet'} through owlready2"
    task = "sync_reasoner" + (", infer_property_values" if values else "")
    argv = [sys.executable, "-c", _OWLREADY2, reasoner, "1" if values else "0", java]
    start = time.perf_counter()
    # A session of its own, so that a timeout also stops owlready2's Java child.
    child = subprocess.Popen(
        [*argv, *(p.as_uri() for p in paths)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        out, err = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.communicate()
        return ReasonerRun(name, task, time.perf_counter() - start, False, None, "")
    if child.returncode != 0:
        lines = err.strip().splitlines() or [""]
        text = lines[-1]
        if any("class file version 69" in line for line in lines):
            text = "owlready2's Jena needs Java 25 (class file version 69)"
        return ReasonerRun(name, task, time.perf_counter() - start, True, None, text)
    return ReasonerRun(name, task, float(out.split()[-1]), True, True, "")


def _import_closure(folder: Path, name: str) -> list[Path]:
    """*name* and every file it imports, by the catalog's mapping (empty if one is missing)."""
    todo, seen = [folder / name], list[Path]()
    while todo:
        file = todo.pop()
        if file in seen:
            continue
        if not file.is_file():
            return []
        seen.append(file)
        for t in pyoxigraph.parse(path=str(file), format=pyoxigraph.RdfFormat.RDF_XML):
            target = t.object.value if isinstance(t.object, pyoxigraph.NamedNode) else ""
            if t.predicate == _IMPORTS and target in SOMA_FILES:
                todo.append(folder / SOMA_FILES[target])
    return sorted(seen)


def _shown(run: ReasonerRun, timeout: float) -> str:
    if not run.finished:
        return f"> {timeout:.0f} s (stopped)"
    verdict = {True: "consistent", False: "INCONSISTENT", None: "failed"}[run.consistent]
    if run.consistent is None and run.output:
        verdict += f" ({run.output.strip().splitlines()[-1][:90]})"
    return f"{run.seconds:.1f} s, {verdict}"


def _java_version(java: str) -> str:
    done = subprocess.run([java, "-version"], check=False, capture_output=True, text=True)
    return done.stderr.splitlines()[0] if done.stderr else "unknown Java"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--refs",
        type=Path,
        default=Path(__file__).resolve().parents[2] / "shared" / "ontology-refs" / "soma",
    )
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--soma-timeout", type=float, default=300.0, help="for runs with SOMA")
    parser.add_argument("--java", default="java", help="Java executable (default: java on PATH)")
    parser.add_argument("--owlready2-java", help="Java for owlready2's reasoners (default: --java)")
    parser.add_argument("--quick", action="store_true", help="skip the earlier-export variants")
    args = parser.parse_args(argv)
    dul, soma = args.refs / "DUL.owl", args.refs / "SOMA.owl"
    if not dul.is_file():
        print(
            f"{dul}: not found (pass --refs, the folder of DUL.owl and SOMA.owl)", file=sys.stderr
        )
        return 1
    java = shutil.which(args.java)
    if java is None:
        print(f"{args.java}: no such Java executable (pass --java)", file=sys.stderr)
        return 1
    java_o2 = shutil.which(args.owlready2_java or java)
    if java_o2 is None:
        print(f"{args.owlready2_java}: no such Java executable", file=sys.stderr)
        return 1
    kb = KnowledgeBase().fit(thesis_episodes())
    runs: list[tuple[str, ReasonerRun, float]] = []

    def note(label: str, result: ReasonerRun, limit: float) -> None:
        runs.append((label, result, limit))
        shown = _shown(result, limit)
        print(f"  {label}: {result.reasoner} {result.task} {shown}", file=sys.stderr, flush=True)

    def run(
        label: str, reasoner: str, files: list[Path], task: str, limit: float, memory: int = 4000
    ) -> None:
        result = run_reasoner(
            reasoner, files, task=task, timeout=limit, memory_mb=memory, java=java
        )
        if memory != 4000:
            result = dataclasses.replace(result, task=f"{task}, -Xmx{memory}M")
        note(label, result, limit)

    with tempfile.TemporaryDirectory(prefix="semkg-bench-") as folder:
        tmp = Path(folder)
        export = write_owl(kb, tmp / "kb.owl", align=True)
        alignment = [ontology_file("semkg.owl"), ontology_file("align-dul.owl")]
        excerpt = tmp / "dul-excerpt.ttl"
        excerpt.write_text(_EXCERPT + _SYMMETRIC, encoding="utf-8")
        excerpt_plain = tmp / "dul-excerpt-plain.ttl"
        excerpt_plain.write_text(_EXCERPT, encoding="utf-8")
        t = args.timeout

        run("DUL alone", "pellet", [dul], "consistency", t)
        run("DUL alone", "pellet", [dul], "classify", t)
        run("DUL alone", "pellet", [dul], "classify", t, memory=12000)
        note("DUL alone", _owlready2("pellet", [dul], t, values=False, java=java_o2), t)
        note("DUL alone", _owlready2("pellet", [dul], t, values=True, java=java_o2), t)
        run("DUL alone", "hermit", [dul], "classify", t)
        run("9 DUL axioms with a symmetric property", "pellet", [excerpt], "classify", t)
        run("the same 9 without it", "pellet", [excerpt_plain], "classify", t)
        run("DUL + alignment", "pellet", [dul, *alignment], "consistency", t)
        run("DUL + alignment", "pellet", [dul, *alignment], "classify", t)
        run("DUL + alignment", "hermit", [dul, *alignment], "classify", t)
        run("DUL + export", "pellet", [dul, export], "consistency", t)
        run("DUL + export", "pellet", [dul, export], "classify", t)
        run("DUL + export", "hermit", [dul, export], "consistency", t)
        run("DUL + export", "hermit", [dul, export], "classify", t)
        note("DUL + export", _owlready2("hermit", [dul, export], t, values=False, java=java_o2), t)
        note("DUL + export", _owlready2("hermit", [dul, export], t, values=True, java=java_o2), t)
        note("DUL + export", _owlready2("pellet", [dul, export], t, values=False, java=java_o2), t)
        run("local DUL excerpt + export", "pellet", [export], "classify", t)
        if soma.is_file():
            s = args.soma_timeout
            run("SOMA.owl + DUL + export", "hermit", [dul, soma, export], "classify", s)
            run("SOMA.owl + DUL + export", "pellet", [dul, soma, export], "consistency", t)
            home = _import_closure(args.refs, "SOMA-HOME.owl")
            if home:
                label = f"SOMA-HOME and its imports ({len(home)} files, DUL too) + export"
                run(label, "hermit", [*home, export], "classify", s)
        if not args.quick:
            variants = {
                "DUL + export, + Involvement ⊑ dul:Situation": _plus(
                    (SEMKG_IRI + "Involvement", DUL + "Situation")
                ),
                "DUL + export, + RoleHint ⊑ dul:Role": _plus(
                    (SEMKG_IRI + "RoleHint", DUL + "Role")
                ),
                "DUL + export, ∃concernsAction (not ∀)": _existential,
            }
            for number, (label, change) in enumerate(variants.items()):
                changed = _variant(export, tmp / f"variant{number}.owl", change)
                run(label, "pellet", [dul, changed], "consistency", t)
                run(label, "hermit", [dul, changed], "classify", t)
    print(
        f"Reasoners on the thesis KB's OWL export, {datetime.now(timezone.utc):%Y-%m-%d}, "
        f"{platform.machine()} {os.cpu_count()} cores, {_java_version(java)}"
        + (f" (owlready2: {_java_version(java_o2)})" if java_o2 != java else "")
        + "\n"
    )
    print("| ontologies | reasoner | task | time |")
    print("|---|---|---|---|")
    for label, result, limit in runs:
        print(f"| {label} | {result.reasoner} | {result.task} | {_shown(result, limit)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
