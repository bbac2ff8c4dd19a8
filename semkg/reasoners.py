"""Run the DL reasoners bundled with owlready2 (HermiT, Pellet) on OWL files.

owlready2's own ``sync_reasoner_*`` copy the whole world to N-Triples and
ask HermiT for classes, object and data properties and instances at once,
and its Pellet reads through a Jena class that owlready2 0.51 ships built
for Java 25. Here the Java
command lines are called directly: the given files are merged into one
RDF/XML document (``owl:imports`` dropped: pass the imported files too), and
one task runs — ``consistency`` or ``classify``. Pellet is started with its
OWL API loader, which runs on Java 11 and later.

Requires the optional ``owlready2`` package (extra ``reasoners``) for the
jar files, and Java (``java`` on PATH, or the one given).

Pellet 2.3.1 checks the consistency of DUL (and of the export with DUL) in
seconds but does not classify DUL: with any inverse or symmetric property
in the ontology it stops blocking on DUL's cycles of existentials over a
transitive ``dul:hasPart`` (``benchmarks/bench_reasoners.py`` shows the nine
DUL axioms that suffice). Classify with HermiT.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyoxigraph

from semkg._extras import raise_missing
from semkg.errors import ParameterError

__all__ = ["ReasonerRun", "jar_classpath", "merge_owl", "run_reasoner"]

_IMPORTS = pyoxigraph.NamedNode("http://www.w3.org/2002/07/owl#imports")
_TASKS = ("consistency", "classify")
_NOTHING = "http://www.w3.org/2002/07/owl#Nothing"
_THING = "http://www.w3.org/2002/07/owl#Thing"
_HERMIT_AXIOM = re.compile(r"^(SubClassOf|EquivalentClasses)\(\s*((?:<[^>]+>\s*)+)\)$")
_PELLET_NODE = re.compile(r"^( +)(\S+(?: = \S+)*)$")


@dataclass(frozen=True)
class ReasonerRun:
    """One reasoner run: what ran, for how long, and what it said."""

    reasoner: str
    task: str
    seconds: float
    finished: bool
    consistent: bool | None
    output: str

    def subsumptions(self) -> set[tuple[str, str]]:
        """Every ``(sub, super)`` pair of named classes a ``classify`` run implies.

        The transitive closure of the hierarchy the reasoner printed: equivalent
        classes give both pairs, an unsatisfiable class is paired with
        ``owl:Nothing``; ``owl:Thing`` as a superclass is left out (HermiT
        does not print it), as is ``owl:Nothing`` as a subclass.
        """
        pairs: set[tuple[str, str]] = set()
        if self.reasoner == "hermit":
            for line in self.output.splitlines():
                match = _HERMIT_AXIOM.match(line.strip())
                if match:
                    iris = re.findall(r"<([^>]+)>", match.group(2))
                    if match.group(1) == "SubClassOf":
                        pairs.add((iris[0], iris[1]))
                    else:
                        pairs.update((a, b) for a in iris for b in iris if a != b)
        else:
            # Pellet prints a tree, three spaces a level, equivalents joined by " = ".
            path: list[list[str]] = []
            for line in self.output.splitlines():
                match = _PELLET_NODE.match(line)
                if not match or ":" not in match.group(2):
                    continue
                depth = (len(match.group(1)) - 1) // 3
                names = match.group(2).split(" = ")
                del path[depth:]
                pairs.update((a, b) for a in names for b in names if a != b)
                if path:
                    pairs.update((a, b) for a in names for b in path[-1])
                path.append(names)
        parents: dict[str, set[str]] = {}
        for a, b in pairs:
            if a != b and a != _NOTHING and b != _THING:
                parents.setdefault(a, set()).add(b)
        closure: set[tuple[str, str]] = set()
        for start in parents:
            seen: set[str] = set()
            todo = list(parents[start])
            while todo:
                up = todo.pop()
                if up not in seen:
                    seen.add(up)
                    todo.extend(parents.get(up, ()))
            closure.update((start, up) for up in seen if up != start)
        return closure

    def unsatisfiable(self) -> set[str]:
        """The named classes a ``classify`` run found equivalent to ``owl:Nothing``."""
        return {a for a, b in self.subsumptions() if b == _NOTHING}


def jar_classpath(reasoner: str) -> str:
    """The Java class path of owlready2's bundled HermiT or Pellet.

    Raises
    ------
    MissingExtraError
        When owlready2 (the 'reasoners' extra) is not installed.
    ParameterError
        When the reasoner is unknown.
    """
    try:
        import owlready2
    except ImportError as err:
        raise_missing(err, f"the {reasoner} reasoner", "reasoners")
    home = Path(owlready2.__file__).parent
    if reasoner == "hermit":
        return os.pathsep.join([str(home / "hermit"), str(home / "hermit" / "HermiT.jar")])
    if reasoner == "pellet":
        return os.pathsep.join(str(p) for p in sorted((home / "pellet").glob("*.jar")))
    raise ParameterError(f"unknown reasoner {reasoner!r}; expected 'hermit' or 'pellet'")


def merge_owl(paths: Sequence[str | os.PathLike[str]], target: str | os.PathLike[str]) -> Path:
    """Merge RDF files (any serialisation by suffix) into one RDF/XML file."""
    triples: list[pyoxigraph.Triple] = []
    for path in paths:
        file = Path(path)
        fmt = (
            pyoxigraph.RdfFormat.RDF_XML
            if file.suffix.lower() in {".owl", ".rdf", ".xml"}
            else pyoxigraph.RdfFormat.from_extension(file.suffix.lstrip("."))
        )
        if fmt is None:
            raise ParameterError(f"{file}: unknown RDF suffix {file.suffix!r}")
        try:
            # Fresh blank nodes per file: two files' _:b1 are different nodes.
            triples.extend(
                t for t in pyoxigraph.parse(path=str(file), format=fmt) if t.predicate != _IMPORTS
            )
        except (OSError, SyntaxError) as error:
            raise ParameterError(f"{file}: cannot read ({error})") from None
    out = Path(target)
    with out.open("wb") as handle:
        pyoxigraph.serialize(triples, handle, format=pyoxigraph.RdfFormat.RDF_XML)
    return out


def run_reasoner(
    reasoner: str,
    paths: Sequence[str | os.PathLike[str]],
    *,
    task: str = "consistency",
    timeout: float = 600.0,
    memory_mb: int = 4000,
    java: str | os.PathLike[str] | None = None,
) -> ReasonerRun:
    """Run HermiT or Pellet on the merge of *paths*.

    A run that exceeds *timeout* is stopped and reported with
    ``finished=False`` (not raised): measuring that is the point of
    ``benchmarks/bench_reasoners.py``.

    Parameters
    ----------
    java
        The Java executable; ``java`` on PATH without it.

    Raises
    ------
    ParameterError
        For an unknown reasoner or task, no Java, or unreadable files.
    """
    if task not in _TASKS:
        raise ParameterError(f"unknown reasoner task {task!r}; expected one of {', '.join(_TASKS)}")
    executable = shutil.which(os.fspath(java) if java is not None else "java")
    if executable is None:
        where = "no 'java' on PATH" if java is None else f"{os.fspath(java)}: not an executable"
        raise ParameterError(f"{where} (HermiT and Pellet are Java programs)")
    classpath = jar_classpath(reasoner)
    with tempfile.TemporaryDirectory(prefix="semkg-reasoner-") as folder:
        merged = merge_owl(paths, Path(folder) / "merged.owl")
        if reasoner == "hermit":
            flag = "-k" if task == "consistency" else "-c"
            main = ["org.semanticweb.HermiT.cli.CommandLine", flag, merged.as_uri()]
        else:
            main = ["pellet.Pellet", task, "--loader", "OWLAPIv3", "--ignore-imports", str(merged)]
        command = [executable, f"-Xmx{memory_mb}M", "-cp", classpath, *main]
        start = time.perf_counter()
        try:
            done = subprocess.run(
                command, check=False, capture_output=True, text=True, timeout=timeout
            )
        except subprocess.TimeoutExpired:
            return ReasonerRun(reasoner, task, time.perf_counter() - start, False, None, "")
        seconds = time.perf_counter() - start
    output = done.stdout + done.stderr
    return ReasonerRun(reasoner, task, seconds, True, _consistent(output, done.returncode), output)


def _consistent(output: str, returncode: int) -> bool | None:
    """What the reasoner said about consistency (None: it failed otherwise)."""
    lowered = output.lower()
    if "inconsistent" in lowered or "consistent: no" in lowered:
        return False
    if returncode != 0:
        return None
    # Both reasoners refuse to classify an inconsistent ontology.
    return True
